"""What mapmatch_node feeds the filter (issue 13): only locked, confident matches
(``min_confidence``; Section 4.2.3, a wrong road ruins the calibration), and at most one
estimate per ``match_period_s`` of data taken (ekf_node publishes after every input,
20-30 per second; at 10x real time the matcher fell 20-60 s of sim time behind).

The caution on an ambiguous drive: the map of the D13 spur case (test_failure_modes: a
branch leaving a road at 3 degrees), the estimates between the road and the branch
(halfway, with 1.5 m of white noise) for 250 m past the junction, then back on the road.
The matcher stays locked but its confidence falls below ``min_confidence``: those
matches are withheld (counted), the same inputs with ``min_confidence`` 0 are published
(some on the branch: the gate is what keeps the wrong road out), and no pose published
at the default lies on the branch."""

import json
import math

import numpy as np
import pytest

from lvnav_mapmatch.matcher import MatcherParams
from lvnav_mapmatch.synthetic import drive_route
from lvnav_sim.roadmap import random_route
from lvnav_sim.testing import launch, stop, wait_until

from .conftest import OAKLAND_PATH
from .helpers import LAT0, LON0, Probe, write_osm
from .helpers import odometry as _odometry

T0_S = 100.0  # stamp of the first estimate (s)

pytestmark = pytest.mark.ros


def _feed(ros_context, log, map_file, datum, msgs, params) -> Probe:
    """A real mapmatch_node on ``map_file`` (ENU at ``datum = (lat, lon)``) fed ``msgs``
    (Odometry) in order; returns the probe once every message is counted on /diagnostics
    (accepted or skipped) and each pose has its way message."""
    probe = Probe(ros_context, depth=len(msgs))
    proc = launch('lvnav_mapmatch', 'mapmatch_node', log_path=log, ros_args=[
        '-p', f'map_file:={map_file}', '-p', f'datum_lat_deg:={datum[0]!r}',
        '-p', f'datum_lon_deg:={datum[1]!r}', *params])
    text = lambda: log.read_text(errors='replace')  # noqa: E731
    try:
        assert wait_until(lambda: probe.pub.get_subscription_count() > 0, 30.0,
                          spin=probe.spin), text()
        for msg in msgs:
            probe.pub.publish(msg)
            probe.spin()
        assert wait_until(lambda: int(probe.diag.get('accepted', 0))
                          + int(probe.diag.get('skipped', 0)) == len(msgs), 30.0,
                          spin=probe.spin), (probe.diag, text())
        assert wait_until(lambda: len(probe.ways) == len(probe.poses)
                          == int(probe.diag['published_poses']), 10.0, spin=probe.spin)
    finally:
        stop(proc)
        probe.close()
    return probe


def _run(ros_context, tmp_path, oakland_map, params, t0_s=T0_S, keep=lambda k: True,
         heading_off=lambda k: 0.0):
    """Odometry every 0.1 s along a real road from stamp ``t0_s``, each stamp twice (as
    ekf_node publishes after each input), the stamps ``k`` with ``keep(k)`` only, the
    heading ``heading_off(k)`` rad off the road's; returns the probe (poses, ways,
    diagnostics) and the number of stamps sent."""
    rng = np.random.default_rng(11)
    drive = drive_route(random_route(oakland_map, rng, 400.0), 10.0, 0.1)
    sent = [k for k in range(len(drive.t)) if keep(k)]
    msgs = [_odometry(drive.t[k] + t0_s, *(drive.xy[k] + [1.0, -1.0]),
                      drive.heading_rad[k] + heading_off(k), 10.0)
            for k in sent for _ in range(2)]
    d = oakland_map.datum
    probe = _feed(ros_context, tmp_path / 'node.log', OAKLAND_PATH, (d.lat_deg, d.lon_deg),
                  msgs, params)
    return probe, len(sent)


def test_match_period_s_takes_one_estimate_per_period(ros_context, tmp_path, oakland_map):
    probe, n = _run(ros_context, tmp_path, oakland_map, ['-p', 'match_period_s:=0.5'])
    accepted = int(probe.diag['accepted'])
    assert abs(accepted - n / 5) <= 2, (accepted, n)        # one of every 10 messages
    assert int(probe.diag['skipped']) == 2 * n - accepted
    stamps = [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in probe.poses]
    assert len(stamps) > 20 and np.min(np.diff(stamps)) >= 0.5 - 1e-6


def test_the_estimates_taken_are_the_first_of_each_period_of_a_grid_from_stamp_0(
        ros_context, tmp_path, oakland_map):
    """The first estimate stamped in each 0.5 s of a grid from stamp 0 is taken: a stream
    starting 0.2 s into a period, and missing the first stamp of two periods (as when a
    burst loses messages), is taken at the grid's stamps again right after, not 0.2 s or
    one lost message out of phase for the rest of the drive."""
    lost = {13, 38}                           # stamps t0_s + 1.3 s and + 3.8 s: 101.5, 104.0
    probe, _ = _run(ros_context, tmp_path, oakland_map, ['-p', 'match_period_s:=0.5'],
                    t0_s=T0_S + 0.2, keep=lambda k: k not in lost)
    ds = np.array([round((p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec - T0_S) * 10)
                   for p in probe.poses])      # deciseconds from T0_S
    assert len(ds) > 20
    first_sent = {2: 2, 15: 16, 40: 41}       # a period's first stamp when not 5 j
    expected = [first_sent.get(5 * (d // 5), 5 * (d // 5)) for d in ds]
    assert ds.tolist() == expected, ds[:12]
    assert 41 in ds                            # a period missing its first stamp was seen


@pytest.mark.parametrize('limit_rad, withheld', [(math.radians(30.0), True),
                                                  (math.pi / 2, False)])
def test_a_match_across_the_vehicles_heading_is_withheld(ros_context, tmp_path, oakland_map,
                                                         limit_rad, withheld):
    """A locked match whose road runs more than ``max_heading_offset_rad`` (default 30 deg)
    off the moving vehicle's heading, either way along it, cannot be the road it drives on
    (a junction the matcher has not turned at yet): withheld, counted
    ``withheld_heading``. pi/2 turns the test off: the same matches are published."""
    late = 250                                   # from 25 s on, the heading is 50 deg off
    probe, _ = _run(ros_context, tmp_path, oakland_map,
                    ['-p', 'match_period_s:=0.5', '-p', f'max_heading_offset_rad:={limit_rad!r}'],
                    heading_off=lambda k: math.radians(50.0) if k >= late else 0.0)
    stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec - T0_S
                       for p in probe.poses])
    assert (stamps < 25.0).sum() > 20            # published while the heading agrees
    # (off, the lock lasts 3 matches into the heading error, then the heading cost ends it)
    if withheld:
        assert not np.any(stamps >= 25.0)
        assert int(probe.diag['withheld_heading']) >= 2
    else:
        assert (stamps >= 25.0).sum() >= 2
        assert int(probe.diag['withheld_heading']) == 0


def test_only_matches_at_min_confidence_are_published(ros_context, tmp_path, oakland_map):
    probe, _ = _run(ros_context, tmp_path, oakland_map,
                    ['-p', 'match_period_s:=0.5', '-p', 'min_confidence:=0.999'])
    confidences = [json.loads(w.data)['confidence'] for w in probe.ways]
    assert confidences and min(confidences) >= 0.999
    assert int(probe.diag['published_poses']) == len(probe.poses)
    assert 'withheld_low_confidence' in probe.diag


# ---------------------------------------------------------------- an ambiguous drive
ROAD, BRANCH = 10, 30        # OSM way ids of the spur map
BRANCH_RAD = math.radians(3.0)
STEP_M, SPEED_M_S = 5.0, 10.0  # one estimate every 0.5 s
AMBIGUOUS_M = (0.0, 250.0)     # the estimates lie halfway between road and branch here
BACK_M = 50.0                  # ... and come back onto the road over this distance


def _spur_map(tmp_path):
    """test_failure_modes' spur map: road ROAD along y = 0, BRANCH leaving it at (0, 0)
    at 3 degrees to the left of travel (East); ENU m at helpers.DATUM."""
    far = (500.0 * math.cos(BRANCH_RAD), 500.0 * math.sin(BRANCH_RAD))
    res = {'highway': 'residential'}
    return write_osm(tmp_path / 'spur.osm', {1: (-300.0, 0.0), 2: (0.0, 0.0),
                                            3: (600.0, 0.0), 4: far},
                     [(ROAD, [1, 2, 3], res), (BRANCH, [2, 4], res)])


def _ambiguous_estimates(seed: int, noise_m: float = 1.5):
    """The vehicle drives East on ROAD (y = 0) from x = -150 m to 495 m. The estimates:
    on the road, then halfway between road and branch (the branch's y / 2) plus white
    noise over AMBIGUOUS_M, back onto the road over BACK_M, on it to the end.
    Returns (stamps s, x m, y m, heading rad)."""
    rng = np.random.default_rng(seed)
    x = np.arange(-150.0, 500.0, STEP_M)
    a0, a1 = AMBIGUOUS_M
    half = 0.5 * np.clip(x, a0, a1) * math.tan(BRANCH_RAD)
    share = np.clip(1.0 - (x - a1) / BACK_M, 0.0, 1.0) * (x >= a0)
    y = share * half + (share > 0) * rng.normal(0.0, noise_m, len(x))
    heading = math.pi / 2 + rng.normal(0.0, 0.01, len(x))
    return T0_S + np.arange(len(x)) * STEP_M / SPEED_M_S, x, y, heading


def _spur_run(ros_context, tmp_path, name, params, seed=0):
    """The ambiguous drive (noise ``seed``) through a real node; returns (diagnostics,
    {stamp: (pose x, pose y, way id, confidence)}, the estimates)."""
    est = _ambiguous_estimates(seed)
    msgs = [_odometry(t, x, y, h, SPEED_M_S) for t, x, y, h in zip(*est, strict=True)]
    probe = _feed(ros_context, tmp_path / f'{name}.log', _spur_map(tmp_path), (LAT0, LON0),
                  msgs, params)
    ways = {round(w['stamp_s'], 3): w for w in map(json.loads, (m.data for m in probe.ways))}
    out = {}
    for p in probe.poses:
        t = round(p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec, 3)
        out[t] = (p.pose.pose.position.x, p.pose.pose.position.y, ways[t]['way_id'],
                  ways[t]['confidence'])
    assert len(out) == len(probe.poses)
    d = probe.diag
    assert int(d['accepted']) == len(msgs) and int(d['dropped']) == 0, d
    return d, out, est


def test_ambiguous_matches_are_withheld_and_poses_resume(ros_context, tmp_path):
    """Default min_confidence (lock_confidence 0.9) against 0 on the same estimates: the
    only difference is the withheld matches, all in the ambiguous stretch; past it every
    estimate gets its pose again."""
    gated, poses, (t, x, _, _) = _spur_run(ros_context, tmp_path, 'gated', [])
    open_, all_poses, _ = _spur_run(ros_context, tmp_path, 'open',
                                    ['-p', 'min_confidence:=0.0'])
    withheld = int(gated['withheld_low_confidence'])
    assert withheld >= 10, gated                            # the situation is ambiguous
    assert int(open_['withheld_low_confidence']) == 0
    assert int(open_['published_poses']) == int(gated['published_poses']) + withheld
    assert set(poses) <= set(all_poses)
    held = sorted(set(all_poses) - set(poses))
    assert len(held) == withheld                   # no pose for the withheld inputs
    assert all(all_poses[s][3] <= 0.9 for s in held), [all_poses[s] for s in held]
    assert all(c >= 0.9 for *_, c in poses.values())
    x_at = dict(zip(np.round(t, 3), x, strict=True))
    # withheld only in the stretch and up to BACK_M (5 estimates) after the estimates are
    # back on the road; from then on every estimate gets its pose again
    settled_m = AMBIGUOUS_M[1] + 2 * BACK_M
    held_x = [x_at[s] for s in held]
    assert AMBIGUOUS_M[0] <= min(held_x) and max(held_x) < settled_m, held_x
    resumed = [round(s, 3) for s, xs in zip(t, x, strict=True) if xs >= settled_m]
    assert all(s in poses for s in resumed), sorted(set(resumed) - set(poses))
    # not locked (acquiring: the lock takes lock_min_updates): no pose even ungated
    acquiring = [round(s, 3) for s in t[:MatcherParams().lock_min_updates - 1]]
    assert not set(acquiring) & set(all_poses)
    assert int(open_['published_poses']) <= len(t) - len(acquiring)


@pytest.mark.parametrize('seed', [0, 5])
def test_no_pose_on_the_wrong_road_at_min_confidence(ros_context, tmp_path, seed):
    """Ungated, the same drive feeds poses on the branch (the matcher's best guess while
    the estimates lie between the roads); gated, every pose is on the road the estimates
    were generated on, at the vehicle's cross-track position."""
    _, all_poses, _ = _spur_run(ros_context, tmp_path, 'open', ['-p', 'min_confidence:=0.0'],
                                seed)
    on_branch = [s for s, p in all_poses.items() if p[2] == BRANCH]
    assert on_branch, 'no pose on the branch without the gate: the drive is not ambiguous'
    _, poses, _ = _spur_run(ros_context, tmp_path, 'gated', [], seed)
    assert poses
    wrong = {s: p for s, p in poses.items() if p[2] != ROAD or abs(p[1]) > 0.5}
    assert not wrong, wrong
