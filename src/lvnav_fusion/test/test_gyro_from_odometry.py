"""The yaw rate of an Odometry's twist (``twist.twist.angular.z``) as the gyro input
(issue 12: robot_localization users feed a wheel odometry's yaw rate on robots without an
IMU): input ``gyro_odometry`` of ``sensors/gyro.py`` (``fusion.gyro.source: odometry``),
its noise the filter's (``fusion.gyro.covariance: model``) or the message's twist
covariance ``[5, 5]`` (``message``), then the input noise of the prediction as the
spectral density ``variance x sample interval`` (the same rule as the model's own
``sigma_T^2 T``). On the real Husky bag with no IMU at all: ``lvnav fuse`` and ``ekf_node``
over topics (``bag_play``). Before the input existed, ``fusion.gyro.source: odometry`` was
not a valid value (ConfigError) and ``gyro_odometry`` an unknown input."""

import math

import numpy as np
import pytest
from drives import straight_drive
from test_fuse_startup import HUSKY, HUSKY_CONFIG

from lvnav_fusion.cli.fuse import fuse_bag
from lvnav_fusion.estimator.fusion import FusionCore, Measurement
from lvnav_fusion.ros.adapters import to_measurement
from lvnav_fusion.ros.inputs import topic_inputs
from lvnav_sim.bagio import jazzy_typestore
from lvnav_sim.config import load_config
from lvnav_sim.testing import stamp_s

ODOM = '/husky_velocity_controller/odom'
#: The Husky without its IMU: speed and yaw rate from the wheel odometry's twist.
WHEELS_ONLY = {'fusion.gyro.source': 'odometry', 'fusion.gyro.topic': ODOM}


def _odometry(yaw_rate, var_yaw_rate=0.03, t=3.0):
    T = jazzy_typestore().types
    cov = np.zeros(36)
    cov[0], cov[35] = 0.001, var_yaw_rate
    V3 = T['geometry_msgs/msg/Vector3']
    return T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=int(t), nanosec=round((t % 1) * 1e9)), frame_id='odom'),
        child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=T['geometry_msgs/msg/Twist'](
            linear=V3(x=1.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=yaw_rate)),
            covariance=cov))


def _cfg(**overrides):
    return load_config(None, file=HUSKY_CONFIG, overrides={**WHEELS_ONLY, **overrides})


def test_one_odometry_topic_feeds_the_speed_and_the_gyro():
    assert topic_inputs(_cfg())[ODOM] == ('nav_msgs/msg/Odometry', ('gyro_odometry', 'speed'))
    assert '/imu/data' not in topic_inputs(_cfg())


def test_the_twist_yaw_rate_is_the_clockwise_gyro_rate_with_the_chosen_noise():
    meas = to_measurement('gyro_odometry', _odometry(0.2), _cfg())
    assert meas.kind == 'gyro'
    assert meas.value[0] == pytest.approx(-0.2)         # REP-103 CCW -> the thesis's CW
    assert meas.cov is None                             # model: filter.gyro_noise_rms_rad_s
    meas = to_measurement('gyro_odometry', _odometry(0.2), _cfg(
        **{'fusion.gyro.covariance': 'message'}))
    assert meas.cov == pytest.approx(np.array([[0.03]]))
    meas = to_measurement('gyro_odometry', _odometry(0.2, var_yaw_rate=0.0), _cfg(
        **{'fusion.gyro.covariance': 'message'}))
    assert meas.cov is None                             # no variance given: the model's


def _heading_variance(gyro_var, seconds=30.0):
    """Heading variance after a straight drive on gyro and odometer only (no heading or
    position aiding: it starts in odom and only propagates), the gyro records (10 Hz)
    carrying ``gyro_var`` (None: the model's noise)."""
    core = FusionCore(load_config(None, overrides={'compass.enabled': False}))
    for rec in straight_drive(duration=seconds):
        if rec.kind in ('compass', 'gps'):
            continue
        if rec.kind == 'gyro' and gyro_var is not None:
            rec = Measurement.of('gyro', rec.stamp, rec.value, [[gyro_var]])
        core.push(rec)
    i = core.ekf.model.index['theta']
    return core.estimate().P[i, i], core.ekf.model


def test_a_message_variance_is_the_gyro_input_noise_as_a_spectral_density():
    p_model, model = _heading_variance(None)
    same = model.gyro_sample_variance(0.1)              # the model's own, at 10 Hz
    p_same, _ = _heading_variance(same)
    p_4x, _ = _heading_variance(4.0 * same)
    assert p_same == pytest.approx(p_model, rel=1e-9)
    # the heading variance grows by psd x time: 3 x (sigma_T^2 T) x 30 s more (less the
    # first sample's, which has no interval yet)
    assert p_4x - p_model == pytest.approx(3.0 * same * 0.1 * 29.9, rel=1e-3)


@pytest.fixture(scope='module')
def husky_wheels_only(tmp_path_factory):
    out = tmp_path_factory.mktemp('wheels') / 'fused'
    return fuse_bag(HUSKY, out, _cfg())


@pytest.mark.slow
def test_the_husky_without_its_imu_follows_the_fixes_on_the_wheel_yaw_rate(husky_wheels_only):
    report = husky_wheels_only
    gyro = report['counts']['gyro']
    assert gyro['accepted'] > 3900 and gyro['rejected'] == 0, gyro   # the 10 Hz twist
    assert report['frame'] == 'map'
    assert report['rms_distance_to_fixes_m'] < 3.0, report['rms_distance_to_fixes_m']


@pytest.mark.slow
def test_the_husky_without_imu_or_fixes_dead_reckons_on_the_wheels(tmp_path):
    report = fuse_bag(HUSKY, tmp_path / 'dr', _cfg(), inputs=['gyro', 'speed'])
    x, y = report['final_position_m']
    assert report['frame'] == 'odom'
    assert math.isfinite(x) and math.isfinite(y)


# --- ekf_node over topics: bag_play plays the Husky's wheel odometry and fixes -------------
PLAY_S, RATE = 100.0, 4.0


def _node_run(ros_context, tmp_path):
    """ekf_node (Husky configuration, yaw rate from the odometry) fed by bag_play with the
    first PLAY_S of the wheel odometry and fixes (no IMU); its estimates in map and the
    last /diagnostics counts."""
    from diagnostic_msgs.msg import DiagnosticArray
    from ekf_diagnostics import diagnostic_counts
    from nav_msgs.msg import Odometry

    from lvnav_sim.testing import launch, stop, wait_until
    from lvnav_sim.testing import probe_node as _probe

    node, ex = _probe(ros_context, 'probe_wheels_only')
    estimates, diags = [], []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', estimates.append, 1000)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731
    ekf_log, play_log = tmp_path / 'ekf.log', tmp_path / 'play.log'
    params = [f'config_file:={HUSKY_CONFIG}', *(f'{k}:={v}' for k, v in WHEELS_ONLY.items()),
              'use_tf_static:=false']
    ekf = launch('lvnav_fusion', 'ekf_node', log_path=ekf_log,
                 ros_args=[a for p in params for a in ('-p', p)])
    play = launch('lvnav_sim', 'bag_play', log_path=play_log, args=[
        str(HUSKY), '--topics', ODOM, '/fix', '--rate', str(RATE), '--playback-duration',
        str(PLAY_S), '--wait-for-subscribers', '30'])
    try:
        assert wait_until(lambda: play.poll() is not None, 120.0, spin=spin), \
            play_log.read_text(errors='replace')
        wait_until(lambda: False, 2.5, spin=spin)         # one more /diagnostics
        assert ekf.poll() is None, ekf_log.read_text(errors='replace')
        return estimates, diagnostic_counts(diags[-3:]), ekf_log.read_text(errors='replace')
    finally:
        stop(play)
        stop(ekf)
        ex.shutdown()
        node.destroy_node()


@pytest.mark.ros
@pytest.mark.slow
def test_ekf_node_on_the_husky_topics_without_imu_is_lvnav_fuse(ros_context, tmp_path):
    estimates, counts, log = _node_run(ros_context, tmp_path)
    gyro = counts['gyro']
    assert int(gyro['accepted']) > 0.9 * PLAY_S * 10, (gyro, log)   # the odometry at 10 Hz
    assert int(gyro['rejected']) == 0, gyro
    node = [(stamp_s(m), m.pose.pose.position.x, m.pose.pose.position.y)
            for m in estimates if m.header.frame_id == 'map']
    assert len(node) > 0.5 * PLAY_S * 10, log
    # lvnav fuse over the same part of the bag: the same filter, the same track
    from lvnav_sim import bagio

    out = tmp_path / 'fused'
    fuse_bag(HUSKY, out, _cfg())
    with bagio.BagReader(out) as bag:
        fused = [bag.deserialize(m.data, m.msgtype)
                 for m in bag.messages(topics=['/lvnav/fusion/odometry'])]
    f = np.array([(stamp_s(m), m.pose.pose.position.x, m.pose.pose.position.y)
                  for m in fused if m.header.frame_id == 'map'])
    n = np.array(node)
    n = n[(n[:, 0] >= f[0, 0]) & (n[:, 0] <= f[-1, 0])]
    gap = np.hypot(n[:, 1] - np.interp(n[:, 0], f[:, 0], f[:, 1]),
                   n[:, 2] - np.interp(n[:, 0], f[:, 0], f[:, 2]))
    assert np.median(gap) < 0.1 and gap[-1] < 0.3, (np.median(gap), gap.max(), gap[-1])
