"""ekf_node in its own process: bad inputs over real topics are rejected and counted, the
state stays finite and the node keeps running; with sim_node in another process its
estimates stay within its own 3 sigma of the truth most of the time."""

import math

import numpy as np
import pytest
from ekf_diagnostics import diagnostic_counts

from lvnav_sim.testing import launch, stop, wait_until
from lvnav_sim.testing import probe_node as _probe
from lvnav_sim.testing import set_stamp as _stamp

pytestmark = pytest.mark.ros

DATUM = (37.4275, -122.1697, 30.0)
RELIABLE_DEPTH = 1000


def test_bad_inputs_over_real_topics_are_rejected_counted_and_the_node_keeps_running(
        ros_context, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, JointState, NavSatFix

    from lvnav_sim.frames import geodetic_from_enu, quaternion_from_heading

    node, ex = _probe(ros_context, 'probe_ekf_bad_inputs')
    qos = QoSProfile(depth=RELIABLE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    gyro = node.create_publisher(Vector3Stamped, '/lvnav/gyro/volts', qos)
    odo = node.create_publisher(JointState, '/lvnav/odometer/pulses', qos)
    fix = node.create_publisher(NavSatFix, '/lvnav/gps/fix', qos)
    compass = node.create_publisher(Imu, '/lvnav/compass/heading', qos)
    estimates, diags = [], []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', estimates.append, 100)
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 100)
    # a reorder window of 1 s absorbs the delivery skew between topics on a loaded
    # machine (the executor serves one subscription's queue, then the next)
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                  ros_args=['-p', 'compass.enabled:=true', '-p', 'filter.reorder_window_s:=1.0'])
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731

    def pace():   # sensors publish in (2.5x accelerated) real time, not in one burst
        wait_until(lambda: False, 0.04, spin=spin)

    def send_gyro(t, volts=2.5):
        m = Vector3Stamped()
        _stamp(m, t)
        m.vector.z = volts
        gyro.publish(m)

    def send_odo(t, count):
        m = JointState()
        _stamp(m, t)
        m.name = ['odometer']
        m.position = [float(count)]
        odo.publish(m)

    def send_fix(t, north, lat=None, lon=None, status=0, cov=None, cov_type=2):
        m = NavSatFix()
        _stamp(m, t)
        la, lo, _ = geodetic_from_enu(0.0, north, 0.0, *DATUM)
        m.latitude = float(la) if lat is None else lat
        m.longitude = float(lo) if lon is None else lon
        m.altitude = DATUM[2]
        m.status.status = status
        m.position_covariance = cov or [400.0, 0, 0, 0, 400.0, 0, 0, 0, 1e6]
        m.position_covariance_type = cov_type
        fix.publish(m)

    def send_compass(t, heading=0.0):
        m = Imu()
        _stamp(m, t)
        x, y, z, w = quaternion_from_heading(heading)
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = x, y, z, w
        m.orientation_covariance = [1e6, 0, 0, 0, 1e6, 0, 0, 0, 0.01]
        m.angular_velocity_covariance[0] = -1.0
        m.linear_acceleration_covariance[0] = -1.0
        compass.publish(m)

    try:
        assert wait_until(lambda: all(p.get_subscription_count() >= 1
                                      for p in (gyro, odo, fix, compass)), 30.0, spin=spin), \
            (tmp_path / 'ekf.log').read_text(errors='replace')
        t = 1.0
        for k in range(40):                       # 4 s of good data at 10 m/s due North
            t = 1.0 + 0.1 * k
            send_gyro(t)
            send_odo(t, 5 * k)
            if k % 5 == 0:
                send_compass(t)
                send_fix(t, 10.0 * (t - 1.0))
            pace()
        assert wait_until(lambda: len(estimates) > 10, 20.0, spin=spin)
        t0 = t + 0.1
        send_gyro(t0, float('nan'))                                   # NaN volts
        send_fix(t0, 40.0, lat=float('nan'))                          # NaN latitude
        send_fix(t0 + 0.01, 40.0, lat=95.0)                           # impossible latitude
        send_fix(t0 + 0.02, 40.0, lon=float('inf'))                   # inf longitude
        send_fix(t0 + 0.03, 40.0, status=-1)                          # NO_FIX
        send_fix(t0 + 0.04, 40.0, cov=[-4.0, 0, 0, 0, 4.0, 0, 0, 0, 1.0])    # negative
        send_fix(t0 + 0.05, 40.0, cov=[4.0, 1.0, 0, 0, 4.0, 0, 0, 0, 1.0])   # asymmetric
        send_odo(t0, 10)                                              # count backwards
        send_odo(t0 + 0.05, 2.5e9 + 0.5)                              # not an integer
        send_fix(t0 + 0.06, 40.0)                                     # good ...
        send_fix(t0 + 0.06, 40.0)                                     # ... then duplicate
        for k in range(1, 20):                    # the node goes on with good data
            t = t0 + 0.1 * k
            send_gyro(t)
            send_odo(t, 10 + 5 * k)
            if k % 5 == 0:
                send_fix(t, 10.0 * (t - 1.0))
            pace()
        wanted = {'rejected_invalid', 'rejected_no_fix', 'rejected_bad_covariance',
                  'rejected_backwards', 'rejected_duplicate'}

        def all_counted():
            c = diagnostic_counts(diags[-3:])
            keys = set()
            for kind in ('gyro', 'gps', 'odometer'):
                keys |= set(c.get(kind, {}))
            return wanted <= keys and c.get('gyro', {}).get('rejected_invalid') == '1'

        ok = wait_until(all_counted, 20.0, spin=spin)
        log = (tmp_path / 'ekf.log').read_text(errors='replace')
        assert ok, f'diagnostics: {diagnostic_counts(diags[-3:])}\nlog:\n{log}'
        c = diagnostic_counts(diags[-3:])
        assert c['gps']['rejected_invalid'] == '3'          # NaN lat, lat 95, inf lon
        assert c['gps']['rejected_no_fix'] == '1'
        assert c['gps']['rejected_bad_covariance'] == '2'
        assert c['gps']['rejected_duplicate'] == '1'
        assert c['odometer']['rejected_backwards'] == '1'
        assert c['odometer']['rejected_invalid'] == '1'
        assert c['filter'].get('state_finite') == 'True', c['filter']
        assert proc.poll() is None, 'ekf_node died'
        last = estimates[-1]
        assert all(math.isfinite(v) for v in last.pose.covariance)
        assert math.isfinite(last.pose.pose.position.y)
        assert last.header.frame_id == 'map' and last.child_frame_id == 'base_link'
        assert 'rejected' in log                                     # and it says so
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()


def test_estimates_follow_every_gyro_sample_from_the_first_fix_on(ros_context, tmp_path):
    # The input merge waits for kinds whose next stamp could still come earlier; a kind
    # heard once (the first fix) has no period yet and must not hold the gyro back.
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu, NavSatFix

    from lvnav_sim.frames import geodetic_from_enu, quaternion_from_heading

    node, ex = _probe(ros_context, 'probe_ekf_first_fix')
    qos = QoSProfile(depth=RELIABLE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    gyro = node.create_publisher(Vector3Stamped, '/lvnav/gyro/volts', qos)
    fix = node.create_publisher(NavSatFix, '/lvnav/gps/fix', qos)
    compass = node.create_publisher(Imu, '/lvnav/compass/heading', qos)
    stamps = []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry',
                             lambda m: stamps.append(round(m.header.stamp.sec
                                                           + m.header.stamp.nanosec * 1e-9, 3)),
                             100)
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                  ros_args=['-p', 'compass.enabled:=true', '-p', 'odometer.enabled:=false'])
    spin = lambda: ex.spin_once(timeout_sec=0.02)  # noqa: E731
    try:
        assert wait_until(lambda: all(p.get_subscription_count() >= 1
                                      for p in (gyro, fix, compass)), 30.0, spin=spin), \
            (tmp_path / 'ekf.log').read_text(errors='replace')
        def send_gyro(t):
            g = Vector3Stamped()
            _stamp(g, t)
            g.vector.z = 2.5
            gyro.publish(g)

        def start(t):   # heading, fix and gyro at t; the filter starts on them
            c = Imu()
            _stamp(c, t)
            c.orientation.x, c.orientation.y, c.orientation.z, c.orientation.w = \
                quaternion_from_heading(0.0)
            c.orientation_covariance = [1e6, 0, 0, 0, 1e6, 0, 0, 0, 0.01]
            compass.publish(c)
            f = NavSatFix()
            _stamp(f, t)
            f.latitude, f.longitude, f.altitude = (float(v) for v in
                                                   geodetic_from_enu(0.0, 0.0, 0.0, *DATUM))
            f.status.status = 0
            fix.publish(f)
            send_gyro(t)
            return wait_until(lambda: t in stamps, 1.0, spin=spin)

        # until matched both ways: a sample sent before that is lost, so try again later
        t0 = next((t for t in (1.0, 3.0, 5.0, 7.0, 9.0) if start(t)), None)
        assert t0 is not None, 'the filter did not start'
        for k in range(1, 10):                    # then 0.9 s of gyro, no second fix
            send_gyro(t0 + 0.1 * k)
            wait_until(lambda: False, 0.05, spin=spin)
        expected = [round(t0 + 0.1 * k, 3) for k in range(1, 10)]
        ok = wait_until(lambda: set(expected) <= set(stamps), 10.0, spin=spin)
        assert ok, f'estimates at {stamps}\n' + (tmp_path / 'ekf.log').read_text(errors='replace')
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()


#: What the end-to-end drive waits for (ekf_node's inputs in that drive, the probe's truth).
WATCHED = ("['/lvnav/gyro/volts', '/lvnav/odometer/pulses', '/lvnav/gps/fix', "
           "'/lvnav/truth/odometry']")


@pytest.mark.slow
def test_sim_node_and_ekf_node_estimates_stay_within_three_sigma_of_the_truth(
        ros_context, tmp_path):
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node, ex = _probe(ros_context, 'probe_ekf_end_to_end')
    estimates, truth = [], []
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', estimates.append, 1000)
    node.create_subscription(Odometry, '/lvnav/truth/odometry', truth.append,
                             QoSProfile(depth=RELIABLE_DEPTH,
                                        reliability=ReliabilityPolicy.RELIABLE))
    common = ['-p', 'gps.mode:=sa_off', '-p', 'run.duration_s:=200.0', '-p', 'seed:=3',
              '-p', "gps.outages:='[]'"]
    ekf = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                 ros_args=[*common, '-p', 'use_sim_time:=true'])
    spin = lambda: ex.spin_once(timeout_sec=0.05)  # noqa: E731
    sim = None
    try:
        assert wait_until(lambda: node.count_publishers('/lvnav/fusion/odometry') >= 1,
                          30.0, spin=spin), (tmp_path / 'ekf.log').read_text(errors='replace')
        # the drive starts once ekf_node's inputs and the probe's truth are matched: a
        # second of discovery under load is 20 s of this drive (test_ekf_node_tf, stop 22)
        sim = launch('lvnav_sim', 'sim_node', log_path=tmp_path / 'sim.log',
                     ros_args=[*common, '-p', 'run.real_time_factor:=20.0',
                               '-p', 'wait_for_subscribers:=1',
                               '-p', f'wait_for_topics:={WATCHED}'])
        done = wait_until(lambda: sim.poll() is not None, 120.0, spin=spin)
        for _ in range(40):
            spin()
        logs = (tmp_path / 'ekf.log').read_text(errors='replace')
        assert done and len(estimates) > 100, f'{len(estimates)} estimates; log:\n{logs}'
    finally:
        if sim is not None:
            stop(sim)
        stop(ekf)
        ex.shutdown()
        node.destroy_node()

    def ns(m):
        return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec

    true_at = {ns(m): m for m in truth}
    inside, checked = 0, 0
    for est in estimates:
        t = ns(est)
        if t < 60 * 10**9 or t not in true_at:   # after the first minute, truth samples
            continue
        tm = true_at[t]
        dx = est.pose.pose.position.x - tm.pose.pose.position.x
        dy = est.pose.pose.position.y - tm.pose.pose.position.y
        C = np.array(est.pose.covariance).reshape(6, 6)[:2, :2]
        d2 = float(np.array([dx, dy]) @ np.linalg.solve(C, [dx, dy]))
        checked += 1
        inside += d2 <= 9.0
    assert checked > 100
    # "within 3 sigma": the 2-D Mahalanobis distance below 3 (P(chi2_2 > 9) = 1.1 %);
    # "most of the time": more than 90 % (one run's errors are correlated over ~60 s)
    assert inside / checked > 0.9, f'{inside}/{checked} inside'
