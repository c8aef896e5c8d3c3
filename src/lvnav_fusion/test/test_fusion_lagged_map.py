"""A lagging input fused at its stamp (issue 13): ``fusion.mapmatch.max_lag_s``.

The map-matched pose is computed from the filter's own output, so it reaches the filter
after the filter has moved past its stamp. With ``make demo``'s lag (seconds of sim time)
every pose was ``stale`` behind ``filter.reorder_window_s``, and poses more than
``fusion.reset_jump_s`` late, spanning ``fusion.restart_confirm_s``, were taken for a
restart of the source: the filter reset itself in the middle of the drive. With the lag
window the core rewinds to each pose's stamp and replays what came after: the result is
the stamp-ordered one.
"""

import numpy as np
import pytest
from drives import straight_drive

from lvnav_fusion.estimator.fusion import FusionCore, Measurement
from lvnav_fusion.sensors.map_matching import cross_track_covariance
from lvnav_sim.config import load_config

V = 10.0
LAG_S = 4.0      # more than fusion.reset_jump_s (3 s): a stale pose was a restart candidate
MAX_LAG_S = 7.0  # LAG_S plus the 2 s bursts, with a margin


def _map_poses(duration_s, period_s=1.0):
    """Map-matched poses on the road (due North, x = 0), tight across, loose along."""
    cov = cross_track_covariance(0.0, 0.5, 20.0)
    return [Measurement.of('map', t, [0.0, V * t], cov)
            for t in np.arange(5.0, duration_s, period_s)]


def _arrival_order(recs, poses, lag_s, burst_s=2.0):
    """The sensors in stamp order; the poses arrive ``lag_s`` behind them, in bursts
    every ``burst_s`` of sensor time (a matcher working off its backlog, as
    mapmatch_node at 10x real time)."""
    out, pending, next_burst = [], list(poses), burst_s
    for r in recs:
        if r.stamp >= next_burst:
            next_burst += burst_s
            while pending and pending[0].stamp + lag_s <= r.stamp:
                out.append(pending.pop(0))
        out.append(r)
    return out


def _run(records, **overrides):
    cfg = load_config('sa-off', overrides={'compass.enabled': True,
                                           'filter.reorder_window_s': 0.5, **overrides})
    core = FusionCore(cfg)
    for r in records:
        core.push(r)
    return core


@pytest.fixture(scope='module')
def drive():
    recs = straight_drive(duration=60.0, V=V)
    return recs, _map_poses(60.0, period_s=0.1)


def test_without_a_lag_window_late_poses_are_stale_and_restart_the_filter(drive):
    recs, poses = drive
    core = _run(_arrival_order(recs, poses, LAG_S), **{'fusion.mapmatch.max_lag_s': 0.0})
    assert core.counts['map'].get('rejected_stale', 0) > 0
    assert core.resets >= 1          # the failure seen live: late poses "confirm a restart"


def test_with_the_lag_window_every_pose_is_fused_at_its_stamp(drive):
    recs, poses = drive
    arrived = _arrival_order(recs, poses, LAG_S)
    late = _run(arrived, **{'fusion.mapmatch.max_lag_s': MAX_LAG_S})
    ordered = _run(sorted(arrived, key=lambda r: r.stamp),
                   **{'fusion.mapmatch.max_lag_s': MAX_LAG_S})
    assert late.counts == ordered.counts
    assert late.counts['map'] == {'accepted': len(arrived) - len(recs), 'rejected': 0}
    assert late.resets == 0
    assert late.window_s == pytest.approx(MAX_LAG_S)
    a, b = late.estimate(), ordered.estimate()
    assert a.stamp == b.stamp
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.P, b.P, rtol=0, atol=1e-12)


def test_a_pose_later_than_its_window_is_stale_and_restarts_nothing(drive):
    recs, poses = drive
    core = _run(_arrival_order(recs, poses, 8.0), **{'fusion.mapmatch.max_lag_s': 5.0})
    assert core.counts['map']['accepted'] == 0
    assert core.counts['map']['rejected_stale'] == core.counts['map']['rejected']
    assert core.resets == 0
    for kind in ('gyro', 'odometer', 'compass'):
        assert core.counts[kind]['rejected'] == 0
    assert core.counts['gps']['accepted'] == 120


def test_the_other_inputs_keep_the_reorder_window():
    cfg = load_config('sa-off', overrides={'filter.reorder_window_s': 0.5,
                                           'fusion.mapmatch.max_lag_s': 5.0})
    core = FusionCore(cfg)
    for r in straight_drive(duration=20.0, V=V):
        core.push(r)
    late_fix = Measurement.of('gps', core.estimate().stamp - 2.0, [0.0, 0.0])
    assert core.push(late_fix).reason == 'stale'
