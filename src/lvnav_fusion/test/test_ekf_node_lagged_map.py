"""A lagging map-matched pose in ekf_node, closed loop over real topics (issue 13; the
core's test: test_fusion_lagged_map.py).

The probe is the sensors and a matcher: IMU, wheel odometry (10 Hz) and fixes (2 Hz) of a
drive due North at 10 m/s, and for each whole second of the filter's own output
(``/lvnav/fusion/odometry``) a ``PoseWithCovarianceStamped`` on the road at that stamp,
published only once the filter's output has moved ``LAG_S`` past it (as mapmatch_node's
poses come back, seconds of sim time late at 10x real time). Without a lag window every
pose is ``stale``; with ``fusion.mapmatch.max_lag_s`` they are fused at their stamps, and
the pose (an input that waits for the filter) must not hold the input merge back, or the
filter waits for a pose that waits for the filter.
"""

import math

import pytest
from ekf_diagnostics import diagnostic_counts
from test_ekf_node_delay import DATUM, T0, V, _fix, _imu
from test_ekf_node_inputs import IMU_PARAMS, _odom_message

from lvnav_sim.testing import launch, probe_node, set_stamp, stamp_s, stop, wait_until

pytestmark = pytest.mark.ros

LAG_S = 1.2              # > filter.reorder_window_s (1 s in IMU_PARAMS), < the
                         # merge's input_merge_max_wait_s (2 s)
DURATION_S = 60.0
IN_FLIGHT_S = 1.0        # data s published ahead of the filter's output at most (the
                         # output holds for the next 2 Hz fix: 0.5 s behind when on time)


def _pose(Pose, t):
    m = Pose()
    set_stamp(m, t)
    m.header.frame_id = 'map'
    m.pose.pose.position.y = V * (t - T0)        # on the road (x = 0), due North
    m.pose.pose.orientation.w = 1.0
    cov = [0.0] * 36
    cov[0], cov[7] = 0.25, 400.0                  # tight across the road, loose along
    m.pose.covariance = cov
    return m


def _closed_loop(ros_context, tmp_path, extra):
    """Run the drive; returns the poses published, ekf_node's last diagnostics, the
    largest step between its output stamps (s of data) and its log."""
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, NavSatFix

    rng = np.random.default_rng(5)
    tmp_path.mkdir()
    node, ex = probe_node(ros_context, f'probe_lagged_map_{len(extra)}')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    imu = node.create_publisher(Imu, '/imu/data', qos)
    wheel = node.create_publisher(Odometry, '/wheel/odom', qos)
    fix = node.create_publisher(NavSatFix, '/fix', qos)
    pose = node.create_publisher(PoseWithCovarianceStamped, '/lvnav/mapmatch/pose', qos)
    newest = [-math.inf]
    out_stamps = []
    diags = []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry',
                             lambda m: (out_stamps.append(stamp_s(m)),
                                        newest.__setitem__(0, max(newest[0], stamp_s(m)))), 1000)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
    params = [*IMU_PARAMS, '-p', 'preset:=sa-off', '-p', 'map_matching.enabled:=true',
              '-p', f'datum.latitude_deg:={DATUM[0]}', '-p', f'datum.longitude_deg:={DATUM[1]}',
              *extra]
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log', ros_args=params)
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731
    log = lambda: (tmp_path / 'ekf.log').read_text(errors='replace')  # noqa: E731
    sent = []
    try:
        assert wait_until(lambda: all(p.get_subscription_count() >= 1
                                      for p in (imu, wheel, fix, pose)), 30.0, spin=spin), log()
        next_pose = T0 + 5.0
        for k in range(int(DURATION_S * 10) + 1):
            t = T0 + k / 10
            imu.publish(_imu(Imu, t))
            wheel.publish(_odom_message(Odometry, t, V))
            if k % 5 == 0:
                fix.publish(_fix(NavSatFix, t, V * (t - T0) + rng.normal(0.0, 1.0)))
            wait_until(lambda: False, 0.01, spin=spin)
            # flow control: never more than IN_FLIGHT_S of data ahead of the filter's
            # output, so that a loaded machine slowing one topic cannot put it
            # input_merge_max_wait_s behind the others (then it stops holding them back
            # and its late records are rightly stale: the node's rule, not this test's)
            wait_until(lambda t=t: newest[0] >= t - IN_FLIGHT_S or newest[0] == -math.inf,
                       30.0, spin=spin)
            while newest[0] >= next_pose + LAG_S:     # the matcher's pose, LAG_S late
                pose.publish(_pose(PoseWithCovarianceStamped, next_pose))
                sent.append(next_pose)
                next_pose += 1.0
        n_diag = len(diags)
        assert wait_until(lambda: len(diags) >= n_diag + 3, 30.0, spin=spin), log()
        assert proc.poll() is None, log()
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()
    return sent, diagnostic_counts(diags), float(np.max(np.diff(np.unique(out_stamps)))), log()


def test_late_map_poses_are_stale_without_a_lag_window(ros_context, tmp_path):
    sent, counts, _, log = _closed_loop(ros_context, tmp_path / 'no_window',
                                        ['-p', 'fusion.mapmatch.max_lag_s:=0.0'])
    assert len(sent) > 40, log
    assert int(counts['map'].get('rejected_stale', 0)) > len(sent) / 2, counts['map']


def test_with_max_lag_s_ekf_node_fuses_every_late_pose(ros_context, tmp_path):
    sent, counts, step_s, log = _closed_loop(ros_context, tmp_path / 'window',
                                             ['-p', 'fusion.mapmatch.max_lag_s:=5.0'])
    assert len(sent) > 40, log
    assert int(counts['map']['accepted']) == len(sent), counts['map']
    assert int(counts['filter']['resets']) == 0, counts['filter']
    for kind in ('gyro', 'speed', 'gps'):       # (a fix before a heading waits: start-up)
        c = counts[kind]
        assert int(c['rejected']) == int(c.get('rejected_waiting_for_heading', 0)), (kind, c)
    # the pose holds nothing back: an estimate after every 0.1 s sensor step (a GPS
    # message the executor takes late can hold 0.5 s). Were the pose to hold the merge,
    # the filter would wait for it until the merge's 2 s limit: ~1 s steps.
    assert step_s < 0.7, step_s
