"""Per-input latency in ekf_node (issue 12, item 5: ``fusion.<input>.delay_s``; the core's
test: test_fusion_delay.py), in its own process over real topics.

A drive due North at 10 m/s: ``sensor_msgs/Imu`` (gyro and heading) and wheel
``nav_msgs/Odometry`` at 10 Hz, ``sensor_msgs/NavSatFix`` at 2 Hz stamped 0.5 s after
the instant each reports (a car logger's GPS latency). Applied at their stamps, the fixes
pull the estimate ~5 m behind the vehicle; with ``fusion.gps.delay_s: 0.5`` the node
applies them where they belong (measured: mean northing error -4.90 m without the
delay, +0.14 m with it; RMS 4.90 against 0.19 m). Errors are data-time quantities: each estimate's
northing against the truth at its own header stamp."""

import math

import numpy as np
import pytest
from test_ekf_node_inputs import IMU_PARAMS, _odom_message

from lvnav_sim.frames import geodetic_from_enu, quaternion_from_yaw
from lvnav_sim.testing import launch, probe_node, set_stamp, stamp_s, stop, wait_until

pytestmark = pytest.mark.ros

LAG_S = 0.5
V = 10.0                             # m/s, due North (REP-103 yaw pi/2)
T0 = 100.0                           # s, the first stamp
DURATION_S = 60.0
SETTLED_S = 20.0                     # errors counted after this long (s of data)
DATUM = (37.4275, -122.1697, 30.0)   # datum.* defaults: the map frame's origin


def _imu(Imu, t):
    m = Imu()
    set_stamp(m, t)
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = \
        quaternion_from_yaw(math.pi / 2)
    m.orientation_covariance = [1e-3, 0, 0, 0, 1e-3, 0, 0, 0, 1e-3]
    m.angular_velocity_covariance = [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 4e-4]
    m.linear_acceleration_covariance[0] = -1.0
    return m


def _fix(NavSatFix, t, north_m):
    m = NavSatFix()
    set_stamp(m, t)
    m.header.frame_id = 'gps'
    m.status.status = 0                     # STATUS_FIX (the default is UNKNOWN, -2)
    lat, lon, alt = geodetic_from_enu(0.0, north_m, 0.0, *DATUM)
    m.latitude, m.longitude, m.altitude = float(lat), float(lon), float(alt)
    m.position_covariance_type = 0          # unknown: the filter's own GPS model
    return m


def _northing_errors(ros_context, tmp_path, delay_s):
    """Each map-frame estimate's northing minus the truth at its stamp (after
    SETTLED_S); the node's log."""
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, NavSatFix

    rng = np.random.default_rng(3)
    tmp_path.mkdir()
    node, ex = probe_node(ros_context, f'probe_ekf_delay_{round(delay_s * 10)}')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    imu = node.create_publisher(Imu, '/imu/data', qos)
    wheel = node.create_publisher(Odometry, '/wheel/odom', qos)
    fix = node.create_publisher(NavSatFix, '/fix', qos)
    estimates = []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', estimates.append, 1000)
    params = [*IMU_PARAMS, '-p', 'preset:=dgps', '-p', f'fusion.gps.delay_s:={delay_s}']
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                  ros_args=params)
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731
    log = lambda: (tmp_path / 'ekf.log').read_text(errors='replace')  # noqa: E731
    last_t = T0 + DURATION_S
    try:
        assert wait_until(lambda: all(p.get_subscription_count() >= 1
                                      for p in (imu, wheel, fix)), 30.0, spin=spin), log()
        for k in range(int(DURATION_S * 10) + 1):          # 10 Hz, fixes at 2 Hz
            t = T0 + k / 10
            imu.publish(_imu(Imu, t))
            wheel.publish(_odom_message(Odometry, t, V))
            if k % 5 == 0 and t - T0 >= LAG_S:        # the position LAG_S before its stamp
                fix.publish(_fix(NavSatFix, t, V * (t - T0 - LAG_S) + rng.normal(0.0, 1.0)))
            wait_until(lambda: False, 0.01, spin=spin)
        assert wait_until(lambda: estimates and stamp_s(estimates[-1]) >= last_t - 1e-6,
                          60.0, spin=spin), log()
        assert proc.poll() is None, log()
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()
    errors = np.array([e.pose.pose.position.y - V * (stamp_s(e) - T0) for e in estimates
                       if e.header.frame_id == 'map' and stamp_s(e) - T0 > SETTLED_S])
    assert len(errors) > 100, log()
    return errors, log()


def test_gps_delay_s_removes_the_lag_of_late_stamped_fixes(ros_context, tmp_path):
    lagging, _ = _northing_errors(ros_context, tmp_path / 'no_delay', 0.0)
    delayed, _ = _northing_errors(ros_context, tmp_path / 'delay', LAG_S)
    assert np.mean(lagging) < -2.5, np.mean(lagging)      # ~ -5 m: 0.5 s at 10 m/s
    assert abs(np.mean(delayed)) < 1.0, np.mean(delayed)
    assert np.sqrt(np.mean(delayed**2)) < np.sqrt(np.mean(lagging**2)) / 2
