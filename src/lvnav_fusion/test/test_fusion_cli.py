"""``lvnav fuse`` over a simulator bag: the bag's own configuration, the node's topics
and types in the output bag, GPS withheld for dead reckoning."""

import json

import numpy as np
import pytest

from lvnav_fusion.cli.fuse import fuse_bag
from lvnav_sim import bagio
from lvnav_sim.cli import main as lvnav
from lvnav_sim.config import Config, load_config
from lvnav_sim.sim_cli import simulate_to_bag


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('fuse') / 'sim'
    cfg = load_config('sa-off', overrides={'run.duration_s': 120.0, 'gps.outages': []})
    simulate_to_bag(cfg, path)
    return path


def test_lvnav_fuse_writes_the_node_topics_with_the_bags_configuration(sim_bag, tmp_path):
    out = tmp_path / 'fused'
    report = tmp_path / 'report.json'
    assert lvnav(['fuse', '--bag', str(sim_bag), '--out', str(out), '--report',
                  str(report), '--quiet']) == 0
    with bagio.BagReader(out) as bag:
        assert bag.topics['/lvnav/fusion/odometry'].msgtype == 'nav_msgs/msg/Odometry'
        assert bag.topics['/lvnav/fusion/sensor_errors'].count > 100
        assert bag.topics['/diagnostics'].count > 50
        odo = [bag.deserialize(m.data, m.msgtype)
               for m in bag.messages(topics=['/lvnav/fusion/odometry'])]
    assert Config.from_yaml(bagio.read_config(out))['gps.mode'] == 'sa_off'
    assert odo[-1].header.frame_id == 'map' and odo[-1].child_frame_id == 'base_link'
    assert odo[-1].pose.pose.position.y == pytest.approx(1200.0, abs=30.0)   # 10 m/s North
    stats = json.loads(report.read_text())
    assert stats['counts']['gps']['accepted'] > 200
    # the filter separates part of the fixes' 8 m SA-off bias from the position, so its
    # track is not the fixes: a sanity bound of 3 bias RMS
    assert stats['rms_distance_to_fixes_m'] < 24.0


def test_withholding_gps_reports_the_dead_reckoning_drift(sim_bag, tmp_path):
    cfg = Config.from_yaml(bagio.read_config(sim_bag))
    stats = fuse_bag(sim_bag, tmp_path / 'dr', cfg, gps_until_s=60.0)
    assert stats['counts']['gps']['accepted'] < 130
    drift = stats['dead_reckoning_drift_at_end_m']
    assert np.isfinite(drift) and drift < 3 * stats['final_sigma_position_m'] + 10.0


def test_inputs_option_keeps_only_the_named_kinds(sim_bag, tmp_path):
    cfg = Config.from_yaml(bagio.read_config(sim_bag))
    stats = fuse_bag(sim_bag, tmp_path / 'gps_only', cfg, inputs=['gps'])
    assert 'odometer' not in stats['counts'] and 'gyro' not in stats['counts']


def test_a_bag_without_the_inputs_is_a_clear_error(sim_bag, tmp_path):
    cfg = load_config(overrides={'fusion.gps.topic': '/nope', 'gyro.enabled': False,
                                 'odometer.enabled': False})
    with pytest.raises(ValueError, match='none of the input topics'):
        fuse_bag(sim_bag, tmp_path / 'x', cfg)


def test_offline_at_equal_stamps_the_input_rate_is_applied_first_as_in_the_node():
    """``lvnav fuse``'s stamp ordering puts a gyro sample before a compass and a fix of
    its stamp recorded ahead of it (ekf_node's merge does the same), then keeps the
    recorded order."""
    from lvnav_fusion.cli.fuse import _stamp_ordered
    from lvnav_fusion.estimator.fusion import Measurement

    recorded = [Measurement.of('compass', 1.0, [0.1], np.eye(1)),
                Measurement.of('gps', 1.0, [1.0, 2.0], np.eye(2)),
                Measurement.of('gyro', 1.0, [0.01], None),
                Measurement.of('gyro', 0.9, [0.02], None)]
    out = [m for m, _ in _stamp_ordered([(m, None) for m in recorded], window_s=2.0)]
    assert [(m.kind, m.stamp) for m in out] == [('gyro', 0.9), ('gyro', 1.0),
                                                ('compass', 1.0), ('gps', 1.0)]
