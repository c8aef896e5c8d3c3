"""What mapmatch_node feeds the filter (issue 13): only locked, confident matches
(``min_confidence``; Section 4.2.3, a wrong road ruins the calibration), and at most one
estimate per ``match_period_s`` of data taken (ekf_node publishes after every input,
20-30 per second; at 10x real time the matcher fell 20-60 s of sim time behind)."""

import json

import numpy as np
import pytest

from lvnav_mapmatch.synthetic import drive_route
from lvnav_sim.roadmap import random_route
from lvnav_sim.testing import launch, stop, wait_until

from .conftest import OAKLAND_PATH
from .helpers import Probe
from .helpers import odometry as _odometry

pytestmark = pytest.mark.ros


def _run(ros_context, tmp_path, oakland_map, params):
    """Odometry every 0.1 s along a real road, each stamp twice (as ekf_node publishes
    after each input); returns the probe (poses, ways, diagnostics) and the node's log."""
    rng = np.random.default_rng(11)
    drive = drive_route(random_route(oakland_map, rng, 400.0), 10.0, 0.1)
    d = oakland_map.datum
    probe = Probe(ros_context)
    log = tmp_path / 'node.log'
    proc = launch('lvnav_mapmatch', 'mapmatch_node', log_path=log, ros_args=[
        '-p', f'map_file:={OAKLAND_PATH}', '-p', f'datum_lat_deg:={d.lat_deg!r}',
        '-p', f'datum_lon_deg:={d.lon_deg!r}', *params])
    text = lambda: log.read_text(errors='replace')  # noqa: E731
    try:
        assert wait_until(lambda: probe.pub.get_subscription_count() > 0, 30.0,
                          spin=probe.spin), text()
        for k in range(len(drive.t)):
            x, y = drive.xy[k] + [1.0, -1.0]
            for _ in range(2):
                probe.pub.publish(_odometry(drive.t[k] + 100.0, x, y, drive.heading_rad[k],
                                            10.0))
            probe.spin()
        n = 2 * len(drive.t)
        assert wait_until(lambda: int(probe.diag.get('accepted', 0))
                          + int(probe.diag.get('skipped', 0)) == n, 30.0,
                          spin=probe.spin), (probe.diag, text())
        assert wait_until(lambda: len(probe.ways) == len(probe.poses), 10.0, spin=probe.spin)
    finally:
        stop(proc)
        probe.close()
    return probe, len(drive.t)


def test_match_period_s_takes_one_estimate_per_period(ros_context, tmp_path, oakland_map):
    probe, n = _run(ros_context, tmp_path, oakland_map, ['-p', 'match_period_s:=0.5'])
    accepted = int(probe.diag['accepted'])
    assert abs(accepted - n / 5) <= 2, (accepted, n)        # one of every 10 messages
    assert int(probe.diag['skipped']) == 2 * n - accepted
    stamps = [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in probe.poses]
    assert len(stamps) > 20 and np.min(np.diff(stamps)) >= 0.5 - 1e-6


def test_only_matches_at_min_confidence_are_published(ros_context, tmp_path, oakland_map):
    probe, _ = _run(ros_context, tmp_path, oakland_map,
                    ['-p', 'match_period_s:=0.5', '-p', 'min_confidence:=0.999'])
    confidences = [json.loads(w.data)['confidence'] for w in probe.ways]
    assert confidences and min(confidences) >= 0.999
    assert int(probe.diag['published_poses']) == len(probe.poses)
    assert 'withheld_low_confidence' in probe.diag
