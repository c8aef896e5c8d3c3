"""``lvnav fuse`` takes the sensor mounts from the bag's ``/tf_static`` (issue 12: "mount
rotation of the sensor frame relative to ``base_link`` (parameters; ``/tf_static`` when one
is published)"), by the rule ``ekf_node`` follows (``ros/mounting.TfStaticMounts``: a frame
below ``base_link`` in the static tree takes that rotation over ``fusion.<input>.mount_*_deg``;
the parameters are the fallback).

A real rosbag2 bag: the first 60 s of the Husky's ``/imu/data`` (frame ``imu_link``),
wheel odometry and fixes, plus a latched ``/tf_static`` written first with the IMU's mount as a
chain ``base_link -> imu_plate -> imu_link`` (yaw -90 deg, then roll +90 deg) and two bad
transforms (a NaN, a quaternion of norm 2). Fused with the mount parameters zeroed (or
wrong), it gives what the original bag gives with the mount as parameters; before ``fuse``
read ``/tf_static`` it gave a run 90 degrees off (the gyro's z axis is the roll rate)."""

import math

import numpy as np
import pytest
from test_fuse_startup import HUSKY_CONFIG

from lvnav_fusion.cli.fuse import fuse_bag
from lvnav_fusion.ros.mounting import Mount
from lvnav_sim import bagio
from lvnav_sim.config import load_config
from lvnav_sim.testing import repo_data

HUSKY = repo_data('bags', 'husky_gps_imu_odom')
TOPICS = ('/imu/data', '/husky_velocity_controller/odom', '/fix')
SECONDS = 60.0
Q_YAW = Mount.from_rpy(0.0, 0.0, math.radians(-90.0)).q       # base_link -> imu_plate
Q_ROLL = Mount.from_rpy(math.radians(90.0), 0.0, 0.0).q       # imu_plate -> imu_link
NO_MOUNT = {f'fusion.{name}.mount_{axis}_deg': 0.0 for name in ('gyro', 'compass')
            for axis in ('roll', 'pitch', 'yaw')}


def _tf_message(store, transforms):
    types = store.types
    Header, Time = types['std_msgs/msg/Header'], types['builtin_interfaces/msg/Time']
    V3, Q = types['geometry_msgs/msg/Vector3'], types['geometry_msgs/msg/Quaternion']
    out = [types['geometry_msgs/msg/TransformStamped'](
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id=parent), child_frame_id=child,
        transform=types['geometry_msgs/msg/Transform'](
            translation=V3(x=0.1, y=0.0, z=0.2), rotation=Q(x=q[0], y=q[1], z=q[2], w=q[3])))
        for parent, child, q in transforms]
    return types['tf2_msgs/msg/TFMessage'](transforms=out)


def _husky_cut(path, tf_static=True):
    """The first SECONDS of the Husky bag (same bytes), with a /tf_static first."""
    store = bagio.jazzy_typestore()
    with bagio.BagReader(HUSKY) as bag, bagio.BagWriter(path) as out:
        t0 = None
        for topic in TOPICS:
            out.add_topic(topic, bag.topics[topic].msgtype)
        for m in bag.messages(topics=list(TOPICS)):
            if t0 is None:
                t0 = m.t_ns
                if tf_static:
                    out.add_topic('/tf_static', 'tf2_msgs/msg/TFMessage', qos='latched')
                    out.write('/tf_static', t0, _tf_message(store, [
                        ('base_link', 'imu_plate', Q_YAW), ('imu_plate', 'imu_link', Q_ROLL),
                        ('base_link', 'bad_nan', (math.nan, 0.0, 0.0, 1.0)),
                        ('base_link', 'bad_norm', (0.0, 0.0, 0.0, 2.0))]))
            if m.t_ns - t0 > SECONDS * 1e9:
                break
            out.write(m.topic, m.t_ns, bytes(m.data))
    return path


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp('tf_static')
    return _husky_cut(d / 'with_tf'), _husky_cut(d / 'without_tf', tf_static=False)


def _fuse(bag, out, **overrides):
    cfg = load_config(None, file=HUSKY_CONFIG, overrides=overrides)
    report = fuse_bag(bag, out, cfg)
    with bagio.BagReader(out) as b:
        odo = [b.deserialize(m.data, m.msgtype)
               for m in b.messages(topics=['/lvnav/fusion/odometry'])]
    xy = np.array([(o.pose.pose.position.x, o.pose.pose.position.y) for o in odo])
    return report, xy


def test_the_mount_from_the_bags_tf_static_is_the_mount_given_as_parameters(bags, tmp_path):
    with_tf, without_tf = bags
    ref, xy_ref = _fuse(without_tf, tmp_path / 'params')            # mount as parameters
    rep, xy = _fuse(with_tf, tmp_path / 'tf', **NO_MOUNT)            # mount from /tf_static
    _, xy_off = _fuse(without_tf, tmp_path / 'none', **NO_MOUNT)   # neither
    assert len(xy) == len(xy_ref) > 400
    assert np.abs(xy - xy_ref).max() < 1e-6
    assert rep['rms_distance_to_fixes_m'] == pytest.approx(ref['rms_distance_to_fixes_m'],
                                                           abs=1e-9)
    assert np.abs(xy_off - xy_ref).max() > 0.5      # the mount matters (0.86 m in 60 s)
    assert rep['tf_static_mounts'] == {'gyro': 'imu_link'}
    assert rep['adapter_rejections']['tf_static'] == {'non_finite': 1,
                                                      'denormalized_quaternion': 1}
    assert rep['counts']['tf_static']['rejected'] == 2


def test_tf_static_wins_over_wrong_mount_parameters_as_in_ekf_node(bags, tmp_path):
    with_tf, without_tf = bags
    _, xy_ref = _fuse(without_tf, tmp_path / 'params')
    wrong = {**NO_MOUNT, 'fusion.gyro.mount_yaw_deg': 180.0, 'fusion.gyro.mount_pitch_deg': 45.0}
    _, xy = _fuse(with_tf, tmp_path / 'tf', **wrong)
    assert np.abs(xy - xy_ref).max() < 1e-6


def test_without_tf_static_in_the_bag_the_parameters_are_the_mount(bags, tmp_path):
    _, without_tf = bags
    rep, _ = _fuse(without_tf, tmp_path / 'params')
    assert 'tf_static_mounts' not in rep
    assert 'tf_static' not in rep['adapter_rejections']
