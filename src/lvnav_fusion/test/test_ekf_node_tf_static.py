"""An IMU's mount from ``/tf_static`` (issue 12, item 3: "``/tf_static`` when one is
published").

The rotation math without ROS (:class:`lvnav_fusion.ros.mounting.StaticMounts`: a chain
of static transforms composed, bad transforms refused), then ``ekf_node`` in its own
process: an IMU mounted as the Husky's (+90 deg about x, then -90 deg about z) streams
``sensor_msgs/Imu`` in its frame ``imu_link``; without ``/tf_static`` and without the
mount parameters the yaw is about 90 degrees off (105 at the end: the gyro's z reads
the roll rate, 0); with a real transient-local ``/tf_static``
publisher (``base_link -> imu_plate -> imu_link``) it is right, and the bad transforms
published with it (a NaN, a quaternion of norm 2) are counted on ``/diagnostics`` while
the node keeps running. Before the node read ``/tf_static`` the second run was 90
degrees off too."""

import math

import pytest
from test_ekf_node_inputs import (
    HUSKY_MOUNT,
    IMU_PARAMS,
    MOUNT_PARAMS,
    YAW,
    YAW_RATE,
    _yaw,
)
from test_ekf_node_inputs import _run as run_inputs

from lvnav_fusion import sensors
from lvnav_fusion.ros.mounting import TF_MOUNT_KEY, Mount, StaticMounts, TfStaticMounts
from lvnav_sim.testing import stamp_s, wait_until

IMU_FRAME = 'imu_link'
Q_YAW = Mount.from_rpy(0.0, 0.0, math.radians(-90.0)).q       # base_link -> imu_plate
Q_ROLL = Mount.from_rpy(math.radians(90.0), 0.0, 0.0).q       # imu_plate -> imu_link


def _close(q1, q2, tol=1e-9):
    dot = abs(sum(a * b for a, b in zip(q1, q2, strict=True)))    # q and -q: one rotation
    return abs(dot - 1.0) < tol


# --- the math, no ROS ---------------------------------------------------------------------
def test_a_chain_of_static_transforms_composes_to_the_husky_mount():
    tree = StaticMounts()
    assert tree.add('base_link', 'imu_plate', (0.1, 0.0, 0.2), Q_YAW) is None
    assert tree.add('/imu_plate', IMU_FRAME, (0.0, 0.0, 0.0), Q_ROLL) is None
    mount = tree.mount_of('base_link', IMU_FRAME)
    assert _close(mount.q, HUSKY_MOUNT.q)
    assert tree.mount_of('base_link', 'imu_plate').q == pytest.approx(Q_YAW)
    assert tree.mount_of('base_link', 'base_link') is None       # not a sensor below it
    assert tree.mount_of('base_link', 'gps_link') is None        # not in the tree
    assert tree.mount_of('odom', IMU_FRAME) is None              # not below odom


def test_a_later_transform_of_a_child_replaces_it_and_loops_end():
    tree = StaticMounts()
    tree.add('base_link', IMU_FRAME, (0, 0, 0), Q_ROLL)
    tree.add('base_link', IMU_FRAME, (0, 0, 0), Q_YAW)
    assert tree.mount_of('base_link', IMU_FRAME).q == pytest.approx(Q_YAW)
    tree.add('a', 'b', (0, 0, 0), (0, 0, 0, 1))
    tree.add('b', 'a', (0, 0, 0), (0, 0, 0, 1))
    assert tree.mount_of('base_link', 'a') is None


@pytest.mark.parametrize(('parent', 'child', 'translation', 'q', 'reason'), [
    ('base_link', 'imu', (0, 0, 0), (0.0, 0.0, 0.0, 2.0), 'denormalized_quaternion'),
    ('base_link', 'imu', (0, 0, 0), (0.0, 0.0, 0.0, 0.0), 'denormalized_quaternion'),
    ('base_link', 'imu', (0, 0, 0), (math.nan, 0.0, 0.0, 1.0), 'non_finite'),
    ('base_link', 'imu', (math.inf, 0, 0), (0.0, 0.0, 0.0, 1.0), 'non_finite'),
    ('', 'imu', (0, 0, 0), (0.0, 0.0, 0.0, 1.0), 'bad_frame'),
    ('imu', '/imu', (0, 0, 0), (0.0, 0.0, 0.0, 1.0), 'bad_frame'),
])
def test_a_bad_static_transform_is_refused_with_its_reason(parent, child, translation, q,
                                                          reason):
    tree = StaticMounts()
    assert tree.add(parent, child, translation, q) == reason
    assert not tree.parent_of


def test_a_nearly_unit_quaternion_is_normalised_and_the_tf_mount_wins_in_the_config():
    tree = StaticMounts()
    q = tuple(1.004 * v for v in HUSKY_MOUNT.q)
    assert tree.add('base_link', IMU_FRAME, (0, 0, 0), q) is None
    mount = tree.mount_of('base_link', IMU_FRAME)
    assert mount.q == pytest.approx(HUSKY_MOUNT.q)
    cfg = {'fusion.gyro.mount_roll_deg': 0.0, 'fusion.gyro.mount_pitch_deg': 0.0,
           'fusion.gyro.mount_yaw_deg': 0.0}
    assert Mount.from_config(cfg, 'gyro').identity
    assert Mount.from_config({**cfg, TF_MOUNT_KEY.format(name='gyro'): mount}, 'gyro') is mount


def test_the_configuration_an_input_reads_follows_every_transform_stored():
    """``TfStaticMounts.config_for`` keeps its answer per input and frame (read for every
    message) only while the tree and the configuration are the same objects."""
    spec = sensors.INPUTS['compass']
    cfg = {f'fusion.compass.mount_{a}_deg': 0.0 for a in ('roll', 'pitch', 'yaw')}
    mounts = TfStaticMounts()
    assert mounts.config_for(spec, IMU_FRAME, cfg) == (cfg, None)
    mounts.add([('base_link', 'imu_plate', (0.0, 0.0, 0.0), Q_YAW),
                ('imu_plate', IMU_FRAME, (0.0, 0.0, 0.0), Q_ROLL)])
    read, note = mounts.config_for(spec, IMU_FRAME, cfg)
    assert 'compass: mount of' in note
    assert _close(Mount.from_config(read, 'compass').q, HUSKY_MOUNT.q)
    again, note = mounts.config_for(spec, IMU_FRAME, cfg)
    assert note is None and _close(Mount.from_config(again, 'compass').q, HUSKY_MOUNT.q)
    mounts.add([('imu_plate', IMU_FRAME, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))])
    assert _close(Mount.from_config(mounts.config_for(spec, IMU_FRAME, cfg)[0],
                                    'compass').q, Q_YAW)
    mounts.tree.add('base_link', 'imu_plate', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    assert Mount.from_config(mounts.config_for(spec, IMU_FRAME, cfg)[0], 'compass').identity
    other = dict(cfg)
    assert mounts.config_for(spec, 'gps_link', cfg)[0] is cfg      # not below base_link
    assert mounts.config_for(spec, 'gps_link', other)[0] is other
    assert mounts.config_for(spec, IMU_FRAME, other)[0].maps[1] is other


# --- ekf_node over real topics --------------------------------------------------------------
def _transform(TransformStamped, parent, child, q):
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id = parent, child
    r = tf.transform.rotation
    r.x, r.y, r.z, r.w = q
    return tf


def _publish_tf_static(node):
    """What tf2_ros's StaticTransformBroadcaster sends: one TFMessage, transient local."""
    from geometry_msgs.msg import TransformStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(TFMessage, '/tf_static', qos)
    msg = TFMessage()
    msg.transforms = [_transform(TransformStamped, 'base_link', 'imu_plate', Q_YAW),
                      _transform(TransformStamped, 'imu_plate', IMU_FRAME, Q_ROLL),
                      _transform(TransformStamped, 'base_link', 'bad_nan',
                                 (math.nan, 0.0, 0.0, 1.0)),
                      _transform(TransformStamped, 'base_link', 'bad_norm',
                                 (0.0, 0.0, 0.0, 2.0))]
    pub.publish(msg)            # transient local: a late subscriber gets it too


def _with_tf_static(node, spin, log):
    """Publish /tf_static and wait until the node has stored it (before the IMU)."""
    _publish_tf_static(node)              # the node holds the publisher
    assert wait_until(lambda: 'tf_static: stored' in log(), 30.0, spin=spin), log()


def _run(ros_context, tmp_path, params, tf_static):
    estimates, counts, log = run_inputs(ros_context, tmp_path, params, imu_frame=IMU_FRAME,
                                        before=_with_tf_static if tf_static else None)
    assert len(estimates) > 50, log
    return estimates, counts, log


def _yaw_error_deg(estimates):
    last = estimates[-1]
    t_last = stamp_s(last) - 100.0
    return math.degrees(abs(math.remainder(_yaw(last) - (YAW + YAW_RATE * t_last),
                                           2 * math.pi)))


@pytest.mark.ros
def test_without_tf_static_or_mount_parameters_the_yaw_is_90_degrees_off(ros_context,
                                                                          tmp_path):
    estimates, counts, _ = _run(ros_context, tmp_path, IMU_PARAMS, tf_static=False)
    assert int(counts['compass']['accepted']) > 100, counts
    assert _yaw_error_deg(estimates) > 60.0       # the mount's 90 deg (and its rate lost)


@pytest.mark.ros
def test_the_mount_from_tf_static_gives_the_right_yaw_and_bad_transforms_are_counted(
        ros_context, tmp_path):
    estimates, counts, log = _run(ros_context, tmp_path, IMU_PARAMS, tf_static=True)
    assert int(counts['gyro']['accepted']) > 100, counts
    assert int(counts['compass']['accepted']) > 100, counts
    assert _yaw_error_deg(estimates) < 2.0
    assert estimates[-1].twist.twist.angular.z == pytest.approx(YAW_RATE, abs=0.01)
    bad = counts['tf_static']
    assert int(bad['rejected']) == 2, bad
    assert 'mount of \'imu_link\' from /tf_static' in log


@pytest.mark.ros
def test_tf_static_wins_over_wrong_mount_parameters(ros_context, tmp_path):
    wrong = [p.replace(':=90.0', ':=0.0').replace(':=-90.0', ':=0.0') for p in MOUNT_PARAMS]
    wrong = [p.replace('yaw_deg:=0.0', 'yaw_deg:=180.0') for p in wrong]
    params = IMU_PARAMS + [a for p in wrong for a in ('-p', p)]
    estimates, _, log = _run(ros_context, tmp_path, params, tf_static=True)
    assert _yaw_error_deg(estimates) < 2.0
    assert 'it wins over fusion.compass.mount_*_deg' in log
