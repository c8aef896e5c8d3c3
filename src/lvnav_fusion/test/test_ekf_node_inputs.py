"""ekf_node's inputs as robot_localization users set them up (issue 12, items 1-3), in its
own process over real topics, without any fix:

- one ``sensor_msgs/Imu`` topic feeds two inputs: angular velocity -> gyro, orientation
  -> heading (before, the inputs were keyed by topic and the gyro was silently dropped);
- the IMU is mounted as a Husky's (+90 deg about x, then -90 deg about z): with the
  mount given as parameters the yaw is the vehicle's (before: 90 degrees off);
- without a fix the node dead-reckons in ``odom`` from the first speed and yaw rate; while
  it cannot start, ``/diagnostics`` says which input it waits for."""

import math

import pytest
from ekf_diagnostics import diagnostic_counts

from lvnav_fusion.ros.mounting import Mount, quaternion_multiply
from lvnav_sim.frames import quaternion_from_yaw
from lvnav_sim.testing import launch, stamp_s, stop, wait_until
from lvnav_sim.testing import probe_node as _probe
from lvnav_sim.testing import set_stamp as _stamp

pytestmark = pytest.mark.ros

HUSKY_MOUNT = Mount.from_rpy(math.radians(90.0), 0.0, math.radians(-90.0))
YAW = math.radians(30.0)             # the vehicle's true yaw (REP-103, CCW from East)
YAW_RATE = 0.05                      # rad/s, CCW


IMU_PARAMS = ['-p', 'gyro.enabled:=true', '-p', 'fusion.gyro.source:=imu',
              '-p', 'fusion.gyro.topic:=/imu/data', '-p', 'compass.enabled:=true',
              '-p', 'fusion.compass.topic:=/imu/data', '-p', 'compass.rate_hz:=30.0',
              '-p', 'gps.enabled:=true',
              '-p', 'fusion.gps.topic:=/fix', '-p', 'odometer.enabled:=true',
              '-p', 'fusion.odometer.source:=twist',
              '-p', 'fusion.odometer.topic:=/wheel/odom', '-p', 'filter.reorder_window_s:=1.0']
MOUNT_PARAMS = [f'fusion.{name}.mount_{axis}_deg:={value}' for name in ('gyro', 'compass')
                for axis, value in (('roll', 90.0), ('pitch', 0.0), ('yaw', -90.0))]


def _imu_message(Imu, t, yaw):
    """What an IMU mounted as the Husky's reads when base_link has yaw ``yaw`` and turns
    at YAW_RATE: orientation q_base * q_mount, the rate in the sensor frame."""
    m = Imu()
    _stamp(m, t)
    q_base = quaternion_from_yaw(yaw)
    q = quaternion_multiply(q_base, HUSKY_MOUNT.q)
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = q
    m.orientation_covariance = [1e-3, 0, 0, 0, 1e-3, 0, 0, 0, 1e-3]
    rate_sensor = HUSKY_MOUNT.matrix().T @ [0.0, 0.0, YAW_RATE]     # R^-1 = R^T
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = map(float, rate_sensor)
    m.angular_velocity_covariance = [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 4e-4]
    m.linear_acceleration_covariance[0] = -1.0
    return m


def _odom_message(Odometry, t, speed):
    m = Odometry()
    _stamp(m, t)
    m.header.frame_id, m.child_frame_id = 'odom', 'base_link'
    m.twist.twist.linear.x = speed
    m.twist.covariance = [0.001 if i % 7 == 0 else 0.0 for i in range(36)]
    return m


def _run(ros_context, tmp_path, params, send_speed=True, seconds=6.0, imu_frame='',
         before=None):
    """Stream the mounted IMU (frame ``imu_frame``) and wheel speeds into ekf_node (after
    ``before(node, spin, log)``, once the node listens); the estimates, the last
    /diagnostics counts and the log."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    node, ex = _probe(ros_context, 'probe_ekf_inputs')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    imu = node.create_publisher(Imu, '/imu/data', qos)
    wheel = node.create_publisher(Odometry, '/wheel/odom', qos)
    estimates, diags = [], []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', estimates.append, 1000)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                  ros_args=params)
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731
    log = lambda: (tmp_path / 'ekf.log').read_text(errors='replace')  # noqa: E731
    try:
        assert wait_until(lambda: imu.get_subscription_count() >= 1
                          and wheel.get_subscription_count() >= 1, 30.0, spin=spin), log()
        if before is not None:
            before(node, spin, log)
        for k in range(int(seconds * 30)):              # IMU at 30 Hz, wheels at 10 Hz
            t = 100.0 + k / 30
            m = _imu_message(Imu, t, YAW + YAW_RATE * (t - 100.0))
            m.header.frame_id = imu_frame
            imu.publish(m)
            if send_speed and k % 3 == 0:
                wheel.publish(_odom_message(Odometry, t, 1.0))
            wait_until(lambda: False, 0.01, spin=spin)
        done = lambda: 'filter' in diagnostic_counts(diags[-2:]) and (  # noqa: E731
            not send_speed or len(estimates) > 50)
        assert wait_until(done, 30.0, spin=spin), log()
        wait_until(lambda: False, 1.5, spin=spin)        # one more /diagnostics
        assert proc.poll() is None, log()
        return estimates, diagnostic_counts(diags[-2:]), log()
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()


def _yaw(msg):
    q = msg.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def test_one_imu_feeds_gyro_and_heading_and_its_mount_is_a_parameter(ros_context, tmp_path):
    params = IMU_PARAMS + [a for p in MOUNT_PARAMS for a in ('-p', p)]
    estimates, counts, _ = _run(ros_context, tmp_path, params)
    assert int(counts['gyro']['accepted']) > 100, counts
    assert int(counts['compass']['accepted']) > 100, counts
    last = estimates[-1]
    assert last.header.frame_id == 'odom'
    t_last = stamp_s(last) - 100.0
    true_yaw = YAW + YAW_RATE * t_last
    assert abs(math.remainder(_yaw(last) - true_yaw, 2 * math.pi)) < math.radians(2.0)
    assert last.twist.twist.angular.z == pytest.approx(YAW_RATE, abs=0.01)
    assert math.hypot(last.pose.pose.position.x, last.pose.pose.position.y) > 3.0


def test_without_a_speed_the_node_says_what_it_waits_for(ros_context, tmp_path):
    params = IMU_PARAMS + [a for p in MOUNT_PARAMS for a in ('-p', p)]
    estimates, counts, _ = _run(ros_context, tmp_path, params, send_speed=False,
                                seconds=2.0)
    assert not estimates
    assert counts['filter']['initialized'] == 'False'
    assert counts['filter']['waiting_for'] == 'a speed (odometer) or a position fix (gps)'
