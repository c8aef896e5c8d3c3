"""ekf_node against what real buses send (issue 17): a short simulated drive replayed on
the wall clock (stamps = the wall time of sending) into ekf_node in its own process, with
malformed messages from the test's publisher between the valid ones; the estimate must
stay sane, every bad message must be counted on ``/diagnostics``, and no estimate may be
stamped off the accepted data clock."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from ekf_diagnostics import diagnostic_counts

from lvnav_sim.frames import wrap_angle
from lvnav_sim.testing import launch, set_stamp, stamp_s, stop, wait_until

pytestmark = pytest.mark.ros

RELIABLE_DEPTH = 1000
DRIVE_S = 14.0
BAD_FROM_S = 4.0          # malformed messages start once the filter has settled
DAY_S = 86400.0
SANE_POSITION_M = 10.0    # the valid drive alone: ~2 m, ~5 deg (the turn, compass noise)
SANE_HEADING_DEG = 15.0


def _restamp(data: bytes, t: float) -> bytes:
    """CDR bytes with the header stamp (first field: bytes 4-12) set to ``t`` seconds."""
    sec, nsec = divmod(round(t * 1e9), 10**9)
    return data[:4] + int(sec).to_bytes(4, 'little', signed=True) + \
        int(nsec).to_bytes(4, 'little') + data[12:]


@dataclass
class Event:
    """One message to send ``t`` s after the drive's start: ``topic`` and ``make(t0)``
    returning CDR bytes or an rclpy message (``t0``: the stamp of the drive's start)."""

    t: float
    topic: str
    make: Callable[[float], Any]
    bad: bool = False


@dataclass
class Drive:
    """A simulated drive, its valid messages and the outcome of replaying it."""

    cfg: Any
    truth: Any
    valid: list[tuple[float, str, bytes]]            # (t s, topic, CDR)
    types: dict[str, Any]
    t0: float = 0.0                                   # stamp of the drive's start (s)
    wall0: float = 0.0                                # wall time of the drive's start
    estimates: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    diags: list[tuple[float, dict]] = field(default_factory=list)   # (wall, counts)
    sent_bad: int = 0
    log: str = ''

    def truth_at(self, t_rel: float) -> tuple[float, float, float]:
        tr = self.truth
        return (float(np.interp(t_rel, tr.t, tr.x)), float(np.interp(t_rel, tr.t, tr.y)),
                float(np.interp(t_rel, tr.t, tr.heading)))

    def errors(self, after_s: float = BAD_FROM_S) -> tuple[float, float]:
        """Largest position (m) and heading (deg) error of the estimates stamped after
        ``after_s`` into the drive."""
        pos, head = 0.0, 0.0
        for t, x, y, theta, _ in self.estimates:
            rel = t - self.t0
            if rel < after_s or rel > self.truth.t[-1]:
                continue
            tx, ty, th = self.truth_at(rel)
            pos = max(pos, math.hypot(x - tx, y - ty))
            head = max(head, abs(math.degrees(wrap_angle(theta - th))))
        return pos, head

    def off_clock(self, slack_s: float = 1.0) -> list[float]:
        """Estimate stamps outside the drive's data clock [t0, t0 + duration + slack]."""
        end = self.t0 + float(self.truth.t[-1]) + slack_s
        return [t - self.t0 for t, *_ in self.estimates if not self.t0 - 1e-6 <= t <= end]

    def last_counts(self) -> dict:
        return self.diags[-1][1] if self.diags else {}


def simulate_drive(**overrides: Any) -> Drive:
    """A seeded drive with a 90-degree turn in the middle: DGPS fixes (so that a valid
    run stays within a few metres), gyro volts, odometer pulses, compass."""
    from lvnav_sim.config import load_config
    from lvnav_sim.ros.adapters import encode_chunk, merge_time_order
    from lvnav_sim.simulation import Simulator

    base = {'run.duration_s': DRIVE_S, 'run.seed': 7, 'gps.mode': 'dgps', 'gps.outages': [],
            'compass.enabled': True, 'compass.disturbance_psd': 0.0,
            'trajectory.kind': 'turn90', 'trajectory.turn_start_s': 6.0,
            'trajectory.turn_duration_s': 4.0}
    base.update(overrides)
    cfg = load_config(overrides=base)
    sim = Simulator(cfg)
    chunk = sim.advance(DRIVE_S)
    streams = encode_chunk(chunk, sim)
    types = {s.topic: s.msgtype for s in streams}
    from lvnav_fusion.ros.adapters import input_topics

    wanted = input_topics(cfg)
    valid = [(t_ns * 1e-9, topic, data) for t_ns, topic, data in merge_time_order(streams)
             if topic in wanted]
    return Drive(cfg, chunk.truth, valid, {t: types[t] for t in wanted if t in types})


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


def replay(drive: Drive, ros_context, tmp_path, bad: list[Event], node_args=(),
           settle: Callable[[Drive], bool] | None = None, name='probe',
           stamp_base: float | None = None) -> Drive:
    """Start ekf_node, send the drive's valid messages and ``bad`` at their times on the
    wall clock (each stamped ``t0 + t``: ``t0`` the wall time of the start, or
    ``stamp_base``, a data clock the node clock does not bound), collect the estimates
    and diagnostics; after the drive wait (up to 20 s) until ``settle(drive)``; stop the
    node."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from lvnav_sim.frames import heading_from_quaternion

    node = Node(f'{name}_ekf_bad_input', context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    qos = QoSProfile(depth=RELIABLE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {topic: node.create_publisher(_msg_class(mt), topic, qos)
            for topic, mt in drive.types.items()}
    for ev in bad:
        if ev.topic not in pubs:
            pubs[ev.topic] = node.create_publisher(type(ev.make(0.0)), ev.topic, qos)

    def on_odom(m):
        q = m.pose.pose.orientation
        drive.estimates.append((stamp_s(m), m.pose.pose.position.x, m.pose.pose.position.y,
                                float(heading_from_quaternion(q.x, q.y, q.z, q.w)),
                                time.time()))

    node.create_subscription(Odometry, '/lvnav/fusion/odometry', on_odom, 1000)
    node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: drive.diags.append((time.time(), diagnostic_counts([m]))), 100)
    log_path = tmp_path / 'ekf.log'
    proc = launch('lvnav_fusion', 'ekf_node', log_path=log_path,
                  ros_args=[*_ros_params(drive.cfg), *node_args])
    spin = lambda: ex.spin_once(timeout_sec=0.01)  # noqa: E731
    try:
        ok = wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                        and node.count_publishers('/diagnostics') >= 1, 30.0, spin=spin)
        assert ok, log_path.read_text(errors='replace')
        events = [Event(t, topic, (lambda t0, d=data, t=t: _restamp(d, t0 + t)))
                  for t, topic, data in drive.valid] + bad
        events.sort(key=lambda e: e.t)            # stable: a bad one after the valid one
        drive.wall0 = wall0 = time.time() + 0.5
        drive.t0 = t0 = wall0 if stamp_base is None else stamp_base
        for ev in events:
            while (wait := wall0 + ev.t - time.time()) > 0:
                ex.spin_once(timeout_sec=min(wait, 0.005))
            pubs[ev.topic].publish(ev.make(t0))
            drive.sent_bad += ev.bad
        if settle is not None:
            wait_until(lambda: settle(drive), 20.0, spin=spin)
        for _ in range(20):
            spin()
        assert proc.poll() is None, 'ekf_node died:\n' + log_path.read_text(errors='replace')
    finally:
        stop(proc)
        ex.shutdown()
        node.destroy_node()
        drive.log = log_path.read_text(errors='replace')
    return drive


def _ros_params(cfg) -> list[str]:
    """The drive's sensor set as ekf_node parameters (the node's defaults otherwise)."""
    keys = ('compass.enabled', 'gps.mode', 'fusion.gyro.source', 'fusion.gyro.topic',
            'map_matching.enabled', 'run.seed')
    out = []
    for k in keys:
        v = cfg[k]
        out += ['-p', f'{k}:={str(v).lower() if isinstance(v, bool) else v}']
    return out


def copies(drive: Drive, topic: str, every: int, stamp: Callable[[float, float], float],
           change: Callable[[Any, int], None] | None = None, offset_s: float = 0.002,
           from_s: float = BAD_FROM_S) -> list[Event]:
    """A malformed copy after every ``every``-th valid message of ``topic`` from
    ``from_s`` on: ``stamp(t0, t)`` gives its stamp (s), ``change(msg, k)`` edits the k-th."""
    from rclpy.serialization import deserialize_message

    cls = _msg_class(drive.types[topic])
    out = []
    mine = [(t, d) for t, tp, d in drive.valid if tp == topic and t >= from_s]
    for k, (t, data) in enumerate(mine[::every]):
        def make(t0, t=t, data=data, k=k):
            msg = deserialize_message(bytes(data), cls)
            if change is not None:
                change(msg, k)
            set_stamp(msg, stamp(t0, t))
            return msg
        out.append(Event(t + offset_s, topic, make, bad=True))
    return out


def counted(drive: Drive, kind: str, reason: str) -> int:
    return int(drive.last_counts().get(kind, {}).get(f'rejected_{reason}', 0))


# --------------------------------------------------------------------------- the control
def test_the_valid_drive_alone_stays_sane_and_on_the_clock(ros_context, tmp_path):
    drive = replay(simulate_drive(), ros_context, tmp_path, [], name='control')
    pos, head = drive.errors()
    assert len(drive.estimates) > 100, drive.log
    assert pos < SANE_POSITION_M and head < SANE_HEADING_DEG, (pos, head)
    assert not drive.off_clock()
    assert drive.last_counts()['filter']['resets'] == '0'


def _assert_sane(drive: Drive) -> None:
    pos, head = drive.errors()
    assert pos < SANE_POSITION_M and head < SANE_HEADING_DEG, \
        f'position error {pos:.1f} m, heading error {head:.1f} deg; ' \
        f'counts {drive.last_counts()}\n{drive.log[-3000:]}'
    assert not drive.off_clock(), f'estimates off the data clock at {drive.off_clock()[:5]}'


# ---------------------------------------------------------------- 1. absurd gyro input
ABSURD_VOLTS = (1e300, 1e12, 1e6, -1e6, 50.0)


def test_absurd_gyro_volts_are_rejected_counted_and_the_heading_stays_sane(
        ros_context, tmp_path):
    drive = simulate_drive()

    def absurd(msg, k):
        msg.vector.z = ABSURD_VOLTS[k % len(ABSURD_VOLTS)]

    bad = copies(drive, '/lvnav/gyro/volts', 3, lambda t0, t: t0 + t + 0.002, absurd)
    replay(drive, ros_context, tmp_path, bad, name='gyro_volts',
           settle=lambda d: counted(d, 'gyro', 'out_of_range') == len(bad))
    assert counted(drive, 'gyro', 'out_of_range') == len(bad), drive.last_counts()
    _assert_sane(drive)
    assert counted(drive, 'gps', 'gate') <= 2, drive.last_counts()
    assert any('out_of_range' in c.get('gyro', {}).get('flags', '') for _, c in drive.diags)


def test_absurd_imu_yaw_rates_and_bad_rate_covariances_are_rejected_and_counted(
        ros_context, tmp_path):
    drive = simulate_drive(**{'fusion.gyro.source': 'imu', 'fusion.gyro.topic': '/lvnav/gyro/imu'})
    topic = '/lvnav/gyro/imu'

    def absurd(msg, k):
        msg.angular_velocity.z = 1e6 * (-1) ** k

    def bad_cov(msg, k):
        cov = [0.0] * 9
        cov[0] = cov[4] = cov[8] = 1e-4
        if k % 3 == 0:
            cov[8] = float('nan')
        elif k % 3 == 1:
            cov[8] = -1e-4
        else:
            cov[5] = 1e-5                           # asymmetric
        msg.angular_velocity_covariance = cov

    rates = copies(drive, topic, 4, lambda t0, t: t0 + t + 0.002, absurd)
    covs = copies(drive, topic, 4, lambda t0, t: t0 + t + 0.004, bad_cov, offset_s=0.004,
                  from_s=BAD_FROM_S + 0.15)
    replay(drive, ros_context, tmp_path, rates + covs, name='gyro_imu',
           settle=lambda d: counted(d, 'gyro', 'out_of_range') == len(rates)
           and counted(d, 'gyro', 'bad_covariance') == len(covs))
    assert counted(drive, 'gyro', 'out_of_range') == len(rates), drive.last_counts()
    assert counted(drive, 'gyro', 'bad_covariance') == len(covs), drive.last_counts()
    _assert_sane(drive)


# ------------------------------------------------------ 2. old stamps reset the filter
INPUTS = ('/lvnav/gyro/volts', '/lvnav/odometer/pulses', '/lvnav/gps/fix',
          '/lvnav/compass/heading')
KIND = {'/lvnav/gyro/volts': 'gyro', '/lvnav/odometer/pulses': 'odometer',
        '/lvnav/gps/fix': 'gps', '/lvnav/compass/heading': 'compass'}


def _total(drive: Drive, reason: str) -> int:
    return sum(counted(drive, KIND[t], reason) for t in INPUTS)


def test_old_stamps_are_rejected_as_stale_without_resets_or_off_clock_output(
        ros_context, tmp_path):
    drive = simulate_drive()
    olds = (lambda t0, t: 0.0, lambda t0, t: -2.0**31, lambda t0, t: t0 + t - 1e6)
    bad = []
    for i, topic in enumerate(INPUTS):
        every = 3 if 'gyro' in topic or 'odometer' in topic else 1
        for j, old in enumerate(olds):
            bad += copies(drive, topic, every * 3, old, offset_s=0.002 + 0.001 * j,
                          from_s=BAD_FROM_S + 0.1 * (i + j))
    replay(drive, ros_context, tmp_path, bad, name='old',
           settle=lambda d: _total(d, 'stale') == len(bad))
    assert drive.last_counts()['filter']['resets'] == '0', drive.last_counts()
    assert _total(drive, 'stale') == len(bad), drive.last_counts()
    _assert_sane(drive)


def test_a_drive_played_twice_is_one_restart_and_the_second_play_is_followed(
        ros_context, tmp_path):
    # the other side of "old stamps never reset": a source that really restarts (a bag
    # looping) is one reset, and the second play is fused like the first
    drive = simulate_drive()
    half = DRIVE_S / 2
    first = [(t, tp, d) for t, tp, d in drive.valid if t < half]
    drive.valid = first
    again = [Event(t + half, tp, (lambda t0, d=d, t=t: _restamp(d, t0 + t)))
             for t, tp, d in first]
    replay(drive, ros_context, tmp_path, again, name='twice',
           settle=lambda d: d.last_counts().get('filter', {}).get('resets') == '1'
           and len(d.estimates) and d.estimates[-1][0] - d.t0 > half - 1.0)
    assert drive.last_counts()['filter']['resets'] == '1', drive.last_counts()
    second = [e for e in drive.estimates if e[4] > drive.wall0 + half + 2.0]
    assert second and max(e[0] for e in second) - drive.t0 > half - 1.0
    _assert_sane(drive)


# ------------------------------------------------- 3. stamps stepping back 10 ms
def _all_counted(drive: Drive, n: int) -> bool:
    c = drive.last_counts()
    return sum(int(c.get(KIND[t], {}).get('accepted', 0))
               + int(c.get(KIND[t], {}).get('rejected', 0)) for t in INPUTS) == n


def backward_stream(drive: Drive, topic: str, n: int, rate_hz: float) -> list[Event]:
    """``n`` copies of ``topic``'s valid messages from ``BAD_FROM_S`` on, sent at
    ``rate_hz``, each stamped 10 ms before the one before it (a clock running back)."""
    from rclpy.serialization import deserialize_message

    cls = _msg_class(drive.types[topic])
    mine = [d for t, tp, d in drive.valid if tp == topic and t >= BAD_FROM_S]
    out = []
    for k in range(n):
        data = mine[min(k, len(mine) - 1)]

        def make(t0, k=k, data=data):
            msg = deserialize_message(bytes(data), cls)
            set_stamp(msg, t0 + BAD_FROM_S - 0.010 * k)
            return msg
        out.append(Event(BAD_FROM_S + k / rate_hz + 0.003, topic, make, bad=True))
    return out


def test_stamps_stepping_back_10_ms_do_not_stall_the_node(ros_context, tmp_path):
    # Before: each step past fusion.reset_jump_s reset the filter (65 resets in 8 s) and
    # the restarted filter rewound and replayed its history for every later step (2,374
    # replays of ~21 records: 26x the CPU of the valid data): /diagnostics silent 4.8 s
    # here (26.5 s on a 900 s drive), heading 178 deg off, 1,287 estimates off the clock.
    # The stall is work, so the work is what is counted (a silence on the wall clock also
    # measures the machine's load: 3.6-7.4 s on a loaded machine with the fix in place):
    # no reset, and the filter steps redone for late records ('replayed') at most one per
    # message received, i.e. reordering at most doubles the filter's work. With the old
    # rule (fusion.restart_confirm_s:=0, each jump back resets at once) this drive gives
    # 130 resets and 17,108 replayed steps for 3,664 messages; with the fix 0 and ~460.
    drive = simulate_drive()
    bad = []
    for topic in INPUTS:
        bad += backward_stream(drive, topic, 800, 100.0)          # 8 s, back to -4 s
        bad += copies(drive, topic, 2, lambda t0, t: t0 + t - 0.010)   # single steps
    n = len(drive.valid) + len(bad)
    replay(drive, ros_context, tmp_path, bad, name='back',
           settle=lambda d: _all_counted(d, n))
    assert _all_counted(drive, n), (n, drive.last_counts())
    health = drive.last_counts()['filter']
    assert health['resets'] == '0', health
    assert int(health['replayed']) <= n, (n, health)
    _assert_sane(drive)


def test_replayed_counts_the_filter_steps_a_late_record_redoes():
    # The counter the test above bounds, without ROS: records in stamp order redo
    # nothing; one late inside the reorder window redoes every later record's step.
    from lvnav_fusion.estimator.fusion import FusionCore, records_from_simulation
    from lvnav_sim.simulation import Simulator

    cfg = simulate_drive().cfg
    records = records_from_simulation(Simulator(cfg).advance(DRIVE_S), cfg)
    end = records[-1].stamp
    late = next(m for m in reversed(records)
                if m.kind == 'gyro' and m.stamp < end - 0.5 * cfg['filter.reorder_window_s'])
    core = FusionCore(cfg)
    for m in records:
        if m is not late:
            core.push(m)
    assert core.replayed == 0
    assert core.push(late).accepted
    assert core.replayed == sum(m.stamp > late.stamp for m in records) > 0


# ----------------------------------------------------------------- 4. 1 kHz bursts
def test_a_1_khz_burst_of_each_input_leaves_the_estimate_sane(ros_context, tmp_path):
    from rclpy.serialization import deserialize_message

    drive = simulate_drive()
    start, n_burst = 5.0, 1000
    bad = []
    for topic in INPUTS:
        cls = _msg_class(drive.types[topic])
        data = [d for t, tp, d in drive.valid if tp == topic and t <= start][-1]
        for k in range(n_burst):
            t = start + 0.001 * (k + 0.5)

            def make(t0, t=t, data=data, cls=cls):
                msg = deserialize_message(bytes(data), cls)   # the last message, again
                set_stamp(msg, t0 + t)
                return msg
            bad.append(Event(t, topic, make, bad=True))
    n = len(drive.valid) + len(bad)
    replay(drive, ros_context, tmp_path, bad, name='burst',
           settle=lambda d: _all_counted(d, n))
    assert _all_counted(drive, n), (n, drive.last_counts())
    _assert_sane(drive)


# -------------------------------------------------------------------- 5. future stamps
@pytest.mark.parametrize('stamp_base', [None, 1000.0], ids=['node_clock', 'data_clock'])
def test_future_stamps_are_counted_while_other_data_flows(ros_context, tmp_path, stamp_base):
    # data_clock: stamps far behind the node's wall clock (a bag replayed without /clock),
    # so only the data's own clock says +11.6 days is in the future
    drive = simulate_drive()
    bad = []
    for topic in INPUTS:
        bad += copies(drive, topic, 2, lambda t0, t: t0 + t + 1e6, from_s=BAD_FROM_S,
                      offset_s=0.003)
    early = [b for b in bad if b.t < DRIVE_S - 2.0]
    replay(drive, ros_context, tmp_path, bad, name='future', stamp_base=stamp_base,
           settle=lambda d: _total(d, 'future') == len(bad))
    during = [c for w, c in drive.diags if w < drive.wall0 + DRIVE_S]
    seen = sum(int(during[-1].get(KIND[t], {}).get('rejected_future', 0)) for t in INPUTS)
    assert seen >= len(early), f'{seen} of {len(early)} counted before the input stopped'
    assert _total(drive, 'future') == len(bad), drive.last_counts()
    _assert_sane(drive)


# ------------------------------------------------------ 6. the map-matched pose's frame
def test_map_matched_poses_in_another_frame_are_rejected_and_counted(ros_context, tmp_path):
    from geometry_msgs.msg import PoseWithCovarianceStamped

    drive = simulate_drive(**{'map_matching.enabled': True})
    topic = '/lvnav/mapmatch/pose'
    events = []
    for t in np.arange(1.0, DRIVE_S, 0.5):
        for j, frame in enumerate(('map', 'odom', 'utm', '')):
            def make(t0, t=t, frame=frame, j=j):
                m = PoseWithCovarianceStamped()
                set_stamp(m, t0 + t + 0.001 * j)
                m.header.frame_id = frame
                x, y, _ = drive.truth_at(t)
                m.pose.pose.position.x, m.pose.pose.position.y = (x, y) if j == 0 else \
                    (x + 3.0, y - 2.0)    # another frame, a few metres from map's origin
                m.pose.pose.orientation.w = 1.0
                cov = [0.0] * 36
                cov[0] = cov[7] = 4.0
                m.pose.covariance = cov
                return m
            events.append(Event(t + 0.003 + 0.001 * j, topic, make, bad=j > 0))
    bad = [e for e in events if e.bad]
    replay(drive, ros_context, tmp_path, events, name='frame',
           settle=lambda d: counted(d, 'map', 'wrong_frame') == len(bad))
    assert counted(drive, 'map', 'wrong_frame') == len(bad), drive.last_counts()
    _assert_sane(drive)


# ------------------------------------------------------ out-of-range node parameters
@pytest.mark.parametrize('param, allowed, says', [
    ('input_flush_idle_s:=-1.0', 'input_flush_idle_s', 'must be in [0.01, 60] s'),
    ('input_merge_max_wait_s:=0.0', 'input_merge_max_wait_s', 'must be in [0.01, 3600] s'),
    ('input_merge_max_wait_s:=abc', 'input_merge_max_wait_s', 'expected a number'),
])
def test_an_out_of_range_node_parameter_exits_2_with_one_line(tmp_path, param, allowed, says):
    log = tmp_path / 'ekf.log'
    proc = launch('lvnav_fusion', 'ekf_node', log_path=log, ros_args=['-p', param])
    try:
        code = proc.wait(timeout=60)
    finally:
        stop(proc)
    text = log.read_text(errors='replace')
    assert code == 2, text
    lines = [ln for ln in text.splitlines() if allowed in ln]
    assert len(lines) == 1 and says in lines[0], text
