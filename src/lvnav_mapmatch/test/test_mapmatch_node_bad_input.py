"""mapmatch_node as a real process survives bad input (issue 17): one bad message in a
valid drive is rejected, counted per reason, reported on /diagnostics and in the log, and
the matcher keeps going (no re-initialization, a pose for every valid message after it,
none stamped in the future); a burst is processed or counted. Bad maps:
test_bad_maps.py."""

import math

import numpy as np
import pytest

from lvnav_mapmatch.synthetic import drive_route
from lvnav_sim.roadmap import random_route
from lvnav_sim.testing import launch, stop, wait_until

from .conftest import OAKLAND_PATH
from .helpers import Probe, odometry

pytestmark = pytest.mark.ros

T0 = 100.0  # s: the drive's first stamp
DAYS_11_6 = 1.0e6  # s: the future stamp


class DiagProbe(Probe):
    """Also keeps every mapmatch_node status message (level, text)."""

    def __init__(self, context, depth=50):
        super().__init__(context, depth)
        self.messages = []

    def _on_diag(self, msg):
        super()._on_diag(msg)
        self.messages += [(st.level, st.message) for st in msg.status
                          if st.name.startswith('mapmatch_node')]


def _drive(oakland_map, length_m=600.0, dt_s=1.0):
    rng = np.random.default_rng(7)
    return drive_route(random_route(oakland_map, rng, length_m), 10.0, dt_s)


def _start(tmp_path, oakland_map, *extra):
    d = oakland_map.datum
    log = tmp_path / 'node.log'
    proc = launch('lvnav_mapmatch', 'mapmatch_node', log_path=log,
                  ros_args=['-p', f'map_file:={OAKLAND_PATH}',
                            '-p', f'datum_lat_deg:={d.lat_deg!r}',
                            '-p', f'datum_lon_deg:={d.lon_deg!r}', *extra])
    return proc, log


def _valid(drive, k):
    x, y = drive.xy[k] + np.array([2.0, -1.5])
    return odometry(T0 + drive.t[k], x, y, drive.heading_rad[k], 10.0)


def _set_cov(msg, field, i, j, value):
    cov = getattr(msg, field)
    c = np.array(cov.covariance).reshape(6, 6)
    c[i, j] = value
    cov.covariance = c.ravel().tolist()
    return msg


def _future(drive, k):
    m = _valid(drive, k)
    m.header.stamp.sec += int(DAYS_11_6)
    return m


def _old(drive, k):
    return _valid(drive, k - 10)


def _far(drive, k):
    m = _valid(drive, k)
    m.pose.pose.position.x += 500.0
    return m


BAD = {  # name: (message made from the drive at index k, the rejection reason)
    'future_stamp': (_future, 'future'),
    'old_stamp': (_old, 'out_of_order'),
    'far_pose': (_far, 'outlier'),
    'asymmetric_covariance': (lambda d, k: _set_cov(_valid(d, k), 'pose', 0, 1, 1.0),
                              'covariance_asymmetric'),
    'negative_twist_variance': (lambda d, k: _set_cov(_valid(d, k), 'twist', 0, 0, -0.5),
                                'covariance_negative_variance'),
    'nan_covariance': (lambda d, k: _set_cov(_valid(d, k), 'pose', 3, 3, math.nan),
                       'covariance_not_finite'),
}
BAD_AT = 20  # the bad message follows valid message 20 (the matcher locks at 4)


def _stamp(pose):
    return pose.header.stamp.sec + 1e-9 * pose.header.stamp.nanosec


def _publish_paced(probe, log, msgs):
    """Once the node listens: each message, then 20 ms of spinning (the probe's queue
    never overflows; the bursts are test_every_message_of_a_burst_...)."""
    assert wait_until(lambda: probe.pub.get_subscription_count() > 0, 30.0,
                      spin=probe.spin), log.read_text(errors='replace')
    for m in msgs:
        probe.pub.publish(m)
        probe.spin()


@pytest.mark.parametrize('case', sorted(BAD))
def test_one_bad_message_is_rejected_and_the_matcher_keeps_going(ros_context, tmp_path,
                                                                 oakland_map, case):
    make, reason = BAD[case]
    drive = _drive(oakland_map)
    n = len(drive.t)
    probe = DiagProbe(ros_context)
    proc, log = _start(tmp_path, oakland_map)
    try:
        valid = [_valid(drive, k) for k in range(n)]
        _publish_paced(probe, log, [*valid[:BAD_AT + 1], make(drive, BAD_AT),
                                    *valid[BAD_AT + 1:]])
        after = T0 + drive.t[BAD_AT + 1:]
        assert wait_until(lambda: int(probe.diag.get('accepted', 0)) == n
                          and sum(_stamp(p) >= after[0] for p in probe.poses) == len(after),
                          30.0, spin=probe.spin), (probe.diag, len(probe.poses))
        assert probe.diag[f'rejected_{reason}'] == '1', probe.diag
        assert probe.diag['rejected'] == '1'
        assert probe.diag['reinitializations'] == '1'  # the first one only
        assert probe.diag['restarts'] == '0'
        assert max(_stamp(p) for p in probe.poses) <= T0 + drive.t[-1] + 1e-6
        from diagnostic_msgs.msg import DiagnosticStatus

        assert wait_until(lambda: any(lvl == DiagnosticStatus.WARN and f'1 {reason}' in text
                                      for lvl, text in probe.messages), 10.0,
                          spin=probe.spin), probe.messages  # WARN, with the reason
        assert f'rejected odometry ({reason}' in log.read_text(errors='replace')
        assert proc.poll() is None
    finally:
        stop(proc)
        probe.close()


def test_after_a_bad_first_stamp_the_matcher_resumes(ros_context, tmp_path, oakland_map):
    """The issue's poisoning: the first message is stamped 11.6 days ahead; the node used
    to reject every later (valid) one for good as "time went backwards"."""
    drive = _drive(oakland_map)
    n = len(drive.t)
    probe = DiagProbe(ros_context)
    proc, log = _start(tmp_path, oakland_map)
    try:
        _publish_paced(probe, log, [_future(drive, 0), *(_valid(drive, k) for k in range(n))])
        restart_after = 5  # GateParams default
        assert wait_until(lambda: int(probe.diag.get('accepted', 0)) == n + 2 - restart_after,
                          30.0, spin=probe.spin), probe.diag
        assert probe.diag['rejected_out_of_order'] == str(restart_after - 1)
        assert probe.diag['restarts'] == '1'
        assert wait_until(lambda: len(probe.poses) >= n - 2 * restart_after, 10.0,
                          spin=probe.spin), len(probe.poses)
        assert max(_stamp(p) for p in probe.poses) <= T0 + drive.t[-1] + 1e-6
    finally:
        stop(proc)
        probe.close()


@pytest.mark.parametrize(('depth', 'all_kept'), [(None, True), (5, False)])
def test_every_message_of_a_burst_is_processed_or_counted(ros_context, tmp_path, oakland_map,
                                                          depth, all_kept):
    """1,000 messages published at once: with the default queue all are processed; with a
    queue of 5 the lost ones are counted as dropped (accepted + dropped = sent)."""
    drive = _drive(oakland_map, length_m=1100.0, dt_s=0.1)
    burst = 1000
    assert len(drive.t) > burst
    probe = DiagProbe(ros_context, depth=burst)
    extra = [] if depth is None else ['-p', f'queue_depth:={depth}']
    proc, log = _start(tmp_path, oakland_map, *extra)
    try:
        assert wait_until(lambda: probe.pub.get_subscription_count() > 0, 30.0,
                          spin=probe.spin), log.read_text(errors='replace')
        probe.pub.publish(_valid(drive, 0))  # the node has heard this publisher once
        assert wait_until(lambda: probe.diag.get('accepted') == '1', 30.0, spin=probe.spin)
        for k in range(1, burst + 1):
            probe.pub.publish(_valid(drive, k))

        def counted():
            d = probe.diag
            return int(d.get('accepted', 0)) + int(d.get('rejected', 0)) + \
                int(d.get('dropped', 0)) == burst + 1

        assert wait_until(counted, 90.0, spin=probe.spin), probe.diag
        if all_kept:
            assert probe.diag['dropped'] == '0'
            assert probe.diag['accepted'] == str(burst + 1)
        else:  # (a long run of lost messages may leave a gap the gate then rejects at)
            assert int(probe.diag['dropped']) > 0
            assert 'lost before the callback' in log.read_text(errors='replace')
    finally:
        stop(proc)
        probe.close()

