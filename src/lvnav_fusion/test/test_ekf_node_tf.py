"""ekf_node's REP-105 TF and fused fix over real topics, with sim_node in another process:
``map -> odom -> base_link`` from ``/tf`` is the fused pose, ``odom -> base_link`` never
jumps (it moves by the filter's own speed and yaw rate only), ``map -> odom`` takes the
corrections, ``/lvnav/fusion/fix`` is the fused position in WGS-84; frame names and
on/off are parameters (bad ones: one line, exit 2)."""

import itertools
import math
import subprocess

import numpy as np
import pytest

from lvnav_sim.testing import launch, stop, wait_until

pytestmark = pytest.mark.ros

DURATION_S, TURN_START_S = 40.0, 15.0
# ekf_node's inputs in this drive: sim_node starts the drive once they are matched (CI,
# stop 22: without the wait, discovery under load took ~1.6 s wall, 16 s of the drive at
# 10x, and the filter began mid-turn: it saw 71 of the 90 degrees)
INPUTS = ("['/lvnav/gyro/volts', '/lvnav/odometer/pulses', '/lvnav/gps/fix', "
          "'/lvnav/compass/heading']")
DRIVE = ['-p', 'gps.mode:=sa_off', '-p', f'run.duration_s:={DURATION_S}', '-p', 'seed:=5',
         '-p', "gps.outages:='[]'", '-p', 'trajectory.kind:=turn90',
         '-p', f'trajectory.turn_start_s:={TURN_START_S}', '-p', 'compass.enabled:=true']


def _ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def _yaw(q):
    return 2.0 * math.atan2(q.z, q.w)


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _run_drive(ros_context, tmp_path, ekf_args, name):
    """sim_node's drive through ekf_node; returns what the probe heard on the outputs."""
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import NavSatFix
    from tf2_msgs.msg import TFMessage

    node = Node(name, context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    heard = {'tf': [], 'odom': [], 'fix': []}
    reliable = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(TFMessage, '/tf', heard['tf'].append, reliable)
    node.create_subscription(Odometry, '/lvnav/fusion/odometry', heard['odom'].append, reliable)
    node.create_subscription(NavSatFix, '/lvnav/fusion/fix', heard['fix'].append, reliable)
    ekf = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                 ros_args=[*DRIVE, '-p', 'use_sim_time:=true', *ekf_args])
    spin = lambda: ex.spin_once(timeout_sec=0.05)  # noqa: E731
    sim = None
    try:
        log = lambda: (tmp_path / 'ekf.log').read_text(errors='replace')  # noqa: E731
        assert wait_until(lambda: node.count_publishers('/lvnav/fusion/odometry') >= 1,
                          30.0, spin=spin), log()
        sim = launch('lvnav_sim', 'sim_node', log_path=tmp_path / 'sim.log',
                     ros_args=[*DRIVE, '-p', 'run.real_time_factor:=10.0',
                               '-p', 'wait_for_subscribers:=1', '-p', f'wait_for_topics:={INPUTS}'])
        done = wait_until(lambda: sim.poll() is not None, 120.0, spin=spin)
        # the drive's last second estimated (however far a loaded machine leaves ekf_node
        # behind), then what is still in flight
        latest_s = lambda: max((_ns(m.header) for m in heard['odom']), default=0) * 1e-9  # noqa: E731
        reached = wait_until(lambda: latest_s() >= DURATION_S - 1.0, 60.0, spin=spin)
        wait_until(lambda: False, 1.0, spin=spin)        # the last TF and fixes in flight
        n = len(heard['odom'])
        assert done and n > 100, f"{n} estimates; log:\n{log()}"
        assert reached, f'estimates heard up to {latest_s():.2f} s of {DURATION_S} s'
        assert ekf.poll() is None, log()
    finally:
        if sim is not None:
            stop(sim)
        stop(ekf)
        ex.shutdown()
        node.destroy_node()
    return heard


def _transforms(tf_msgs):
    """``{(parent, child): {stamp_ns: (x, y, z, yaw)}}`` of every transform heard."""
    out = {}
    for msg in tf_msgs:
        for t in msg.transforms:
            p, q = t.transform.translation, t.transform.rotation
            assert abs(q.x) < 1e-12 and abs(q.y) < 1e-12 and abs(p.z) < 1e-12   # planar
            out.setdefault((t.header.frame_id, t.child_frame_id), {})[_ns(t.header)] = (
                p.x, p.y, _yaw(q))
    return out


def test_tf_composes_to_the_fused_pose_odom_never_jumps_and_the_fix_is_the_estimate(
        ros_context, tmp_path):
    from lvnav_sim.frames import enu_from_geodetic

    heard = _run_drive(ros_context, tmp_path, [], 'probe_ekf_tf')
    tf = _transforms(heard['tf'])
    assert set(tf) == {('map', 'odom'), ('odom', 'base_link')}
    map_odom, odom_base = tf[('map', 'odom')], tf[('odom', 'base_link')]
    odom = {_ns(m.header): m for m in heard['odom']}
    assert all(m.header.frame_id == 'map' and m.child_frame_id == 'base_link'
               for m in odom.values())
    stamps = sorted(odom)
    # every estimate has both transforms at its stamp, and they compose to it
    composed = 0
    for t in stamps:
        assert t in map_odom and t in odom_base, f'no TF at {t * 1e-9:.3f} s'
        ox, oy, oyaw = map_odom[t]
        bx, by, byaw = odom_base[t]
        c, s = math.cos(oyaw), math.sin(oyaw)
        pose = odom[t].pose.pose
        assert ox + c * bx - s * by == pytest.approx(pose.position.x, abs=1e-6)
        assert oy + s * bx + c * by == pytest.approx(pose.position.y, abs=1e-6)
        assert _wrap(oyaw + byaw - _yaw(pose.orientation)) == pytest.approx(0.0, abs=1e-9)
        composed += 1
    assert composed == len(stamps) > 100
    # odom starts at its origin (with the filter's first heading; updates at that same
    # stamp turn map -> odom, not odom -> base_link)
    first = odom_base[stamps[0]]
    assert first[:2] == (0.0, 0.0)
    assert stamps[0] * 1e-9 < TURN_START_S - 5.0     # the filter ran before the turn
    # odom -> base_link moves by the previous estimate's speed and yaw rate only (a chord
    # of the arc, never longer than V dt); the fused pose in map also jumps at updates
    odom_excess, map_excess = [], []
    for a, b in itertools.pairwise(stamps):
        dt = (b - a) * 1e-9
        v = odom[a].twist.twist.linear.x
        rate = odom[a].twist.twist.angular.z
        step = math.dist(odom_base[a][:2], odom_base[b][:2])
        odom_excess.append(step - abs(v) * dt)
        assert abs(_wrap(odom_base[b][2] - odom_base[a][2])) <= abs(rate) * dt + 1e-9
        pa, pb = odom[a].pose.pose.position, odom[b].pose.pose.position
        map_excess.append(abs(math.dist((pa.x, pa.y), (pb.x, pb.y)) - abs(v) * dt))
    assert max(odom_excess) < 1e-6
    assert max(map_excess) > 1e-3          # the corrections exist (the check can fail)
    moved = [math.dist(map_odom[stamps[0]][:2], map_odom[t][:2]) for t in stamps]
    assert max(moved) > 0.01               # ... and map -> odom took them
    # the vehicle turned 90 degrees to the right (clockwise) in odom too
    assert _wrap(odom_base[stamps[-1]][2] - first[2]) == pytest.approx(-math.pi / 2, abs=0.2)
    # the fused fix: the estimate's position in WGS-84 at the datum, its covariance
    fixes = heard['fix']
    assert len(fixes) > 20
    datum = (37.4275, -122.1697, 30.0)     # the schema's datum.* defaults, sim and filter
    for fix in fixes:
        t = _ns(fix.header)
        assert t in odom
        est = odom[t]
        enu = enu_from_geodetic(fix.latitude, fix.longitude, fix.altitude, *datum)
        assert enu[0] == pytest.approx(est.pose.pose.position.x, abs=1e-4)
        assert enu[1] == pytest.approx(est.pose.pose.position.y, abs=1e-4)
        assert fix.altitude == pytest.approx(datum[2])
        C = np.array(est.pose.covariance).reshape(6, 6)[:2, :2]
        F = np.array(fix.position_covariance).reshape(3, 3)
        np.testing.assert_allclose(F[:2, :2], C, rtol=1e-12)
        assert F[2, 2] == 1e6 and F[0, 2] == F[2, 0] == 0.0
        assert fix.position_covariance_type == 3 and fix.status.status == 0
        assert fix.header.frame_id == 'base_link'


def test_world_frame_odom_and_renamed_frames(ros_context, tmp_path):
    heard = _run_drive(ros_context, tmp_path,
                       ['-p', 'map_frame:=earth', '-p', 'odom_frame:=dead_reckoning',
                        '-p', 'base_link_frame:=chassis', '-p', 'world_frame:=dead_reckoning',
                        '-p', 'publish_filtered_gps:=false'], 'probe_ekf_tf_frames')
    tf = _transforms(heard['tf'])
    assert set(tf) == {('earth', 'dead_reckoning'), ('dead_reckoning', 'chassis')}
    assert heard['fix'] == []
    odom_base = tf[('dead_reckoning', 'chassis')]
    for m in heard['odom']:           # the odometry is the continuous odom pose now
        assert m.header.frame_id == 'dead_reckoning' and m.child_frame_id == 'chassis'
        x, y, yaw = odom_base[_ns(m.header)]
        assert m.pose.pose.position.x == pytest.approx(x, abs=1e-9)
        assert m.pose.pose.position.y == pytest.approx(y, abs=1e-9)
        assert _wrap(_yaw(m.pose.pose.orientation) - yaw) == pytest.approx(0.0, abs=1e-9)


def test_publish_tf_false_publishes_no_tf(ros_context, tmp_path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node('probe_ekf_no_tf', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log',
                  ros_args=['-p', 'publish_tf:=false'])
    spin = lambda: ex.spin_once(timeout_sec=0.05)  # noqa: E731
    try:
        assert wait_until(lambda: node.count_publishers('/lvnav/fusion/odometry') >= 1
                          and node.count_publishers('/lvnav/fusion/fix') >= 1, 30.0,
                          spin=spin), (tmp_path / 'ekf.log').read_text(errors='replace')
        assert node.count_publishers('/tf') == 0
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()


@pytest.mark.parametrize(('args', 'names'), [
    (['-p', 'world_frame:=earth'], 'world_frame'),
    (['-p', 'odom_frame:=map'], 'map_frame, odom_frame, base_link_frame'),
    (['-p', 'base_link_frame:=""'], 'base_link_frame'),
    (['-p', 'publish_tf:=yes_please'], 'publish_tf'),
])
def test_bad_tf_parameters_are_one_line_and_exit_2(tmp_path, args, names):
    proc = launch('lvnav_fusion', 'ekf_node', log_path=tmp_path / 'ekf.log', ros_args=args)
    try:
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        stop(proc)
        raise
    log = (tmp_path / 'ekf.log').read_text(errors='replace')
    assert code == 2, log
    errors = [line for line in log.splitlines() if names + ':' in line]
    assert len(errors) == 1, log
