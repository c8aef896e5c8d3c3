"""Per-input latency (issue 12, item 5): ``fusion.<input>.delay_s``. A car's logger stamps
its GPS positions ~0.5 s after the instant they describe; applied at their stamps they
pull the estimate 5 m behind the vehicle at 10 m/s. With the delay given, the core
applies each fix at ``stamp - delay_s`` and replays the later records from its history
(the window grows by the largest delay)."""

import numpy as np
import pytest

from lvnav_fusion.estimator.fusion import FusionCore, Measurement
from lvnav_sim.config import load_config

LAG_S = 0.5
V = 10.0


def _lagging_drive(duration=120.0, seed=1):
    """Due North at 10 m/s: gyro, odometer (S_o 0.2 m) at 10 Hz, a compass and fixes at
    2 Hz; each fix stamped LAG_S after the position it reports."""
    rng = np.random.default_rng(seed)
    recs = []
    for k in range(int(duration * 10) + 1):
        t = k / 10
        recs.append(Measurement.of('gyro', t, 0.0))
        recs.append(Measurement.of('odometer', t, float(np.floor(V * t / 0.2))))
        if k % 5 == 0:
            recs.append(Measurement.of('compass', t, 0.0))
            if t >= LAG_S:
                north = V * (t - LAG_S) + rng.normal(0.0, 1.0)
                recs.append(Measurement.of('gps', t, [rng.normal(0.0, 1.0), north],
                                           np.eye(2)))
    return recs


def _along_track_errors(delay_s):
    cfg = load_config('dgps', overrides={'compass.enabled': True,
                                         'fusion.gps.delay_s': delay_s,
                                         # no lag window of its own: the history is
                                         # the reorder window plus the delay alone
                                         'fusion.mapmatch.max_lag_s': 0.0})
    core = FusionCore(cfg)
    errors = []
    for r in _lagging_drive():
        core.push(r)
        est = core.estimate()
        if est is not None and r.kind == 'odometer' and r.stamp > 30.0:
            errors.append(est.get('py') - V * est.stamp)
    core.flush()
    return np.array(errors), core


def test_fixes_applied_at_their_stamps_lag_the_vehicle():
    errors, _ = _along_track_errors(0.0)
    assert np.mean(errors) < -3.0                  # ~ -5 m: half a second at 10 m/s


def test_the_delay_applies_each_fix_where_it_belongs():
    errors, core = _along_track_errors(LAG_S)
    assert abs(np.mean(errors)) < 0.5
    assert core.counts['gps']['accepted'] > 200
    assert 'rejected_stale' not in core.counts['gps']
    assert core.window_s == pytest.approx(0.2 + LAG_S)
