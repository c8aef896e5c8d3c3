"""The input merge of ``ekf_node`` (lvnav_fusion.ros.input_merge), without ROS."""

import math

import pytest

from lvnav_fusion.ros.input_merge import NEXT_STAMP_FRACTION, InputMerge


def _feed(merge, arrivals):
    """Add each (kind, stamp) as the node does and release up to the horizon after each;
    returns the (kind, stamp) released, in order."""
    out = []
    for kind, stamp in arrivals:
        merge.add(kind, stamp, (kind, stamp))
        out.extend(merge.release(merge.horizon()))
    return out


def _round_robin(*queues):
    """Arrival order of an executor taking one message per ready topic in turn."""
    queues = [list(q) for q in queues]
    while any(queues):
        for q in queues:
            if q:
                yield q.pop(0)


GYRO = [('gyro', k / 10) for k in range(41)]      # 10 Hz, 0 .. 4 s
GPS = [('gps', float(k)) for k in range(5)]         # 1 Hz: arrives far ahead of the gyro


def test_a_gyro_backlog_behind_the_fixes_is_applied_in_stamp_order():
    merge = InputMerge(max_wait_s=10.0, flush_idle_s=0.5)
    out = _feed(merge, _round_robin(GYRO, GPS))
    out.extend(merge.release(math.inf))
    assert sorted(out) == sorted(GYRO + GPS)
    assert [s for _, s in out] == sorted(s for _, s in out)


def test_equal_stamps_leave_in_arrival_order():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    for item in ('first', 'second', 'third'):
        merge.add('gps', 1.0, item)
    assert list(merge.release(1.0)) == ['first', 'second', 'third']


def test_at_equal_stamps_the_input_rate_leaves_first_then_arrival_order():
    """A gyro sample covers the interval ending at its stamp: a compass and a fix at
    that stamp that came first (the sensors' publishing order) are applied after it, as
    offline, not predicted with the previous sample's rate."""
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    merge.add('compass', 1.0, 'compass')
    merge.add('gps', 1.0, 'gps')
    merge.add('odometer', 1.0, 'odometer')
    merge.add('gyro', 1.0, 'gyro', exogenous=True)
    merge.add('gyro', 0.9, 'gyro 0.9', exogenous=True)
    assert list(merge.release(1.0)) == ['gyro 0.9', 'gyro', 'compass', 'gps', 'odometer']


def test_a_kind_heard_once_holds_nothing_back():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    assert merge.horizon() == math.inf
    merge.add('gps', 0.5, 'fix')
    assert merge.horizon() == math.inf          # no period yet
    assert list(merge.release(merge.horizon())) == ['fix']
    merge.add('gyro', 0.0, 'g0')
    merge.add('gyro', 0.1, 'g1')
    assert merge.horizon() == pytest.approx(0.1 + NEXT_STAMP_FRACTION * 0.1, abs=1e-15)


def test_the_period_is_an_average_of_the_steps_and_a_long_gap_is_not_one():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    for stamp in (0.0, 1.0, 1.5):
        merge.add('gps', stamp, stamp)
    assert merge.period_by_kind['gps'] == 0.9 * 1.0 + 0.1 * 0.5
    merge.add('gps', 10.0, 10.0)                # a 8.5 s outage: not a period
    assert merge.period_by_kind['gps'] == 0.9 * 1.0 + 0.1 * 0.5
    assert merge.latest_by_kind['gps'] == 10.0
    merge.add('gps', 9.0, 9.0)                  # older than the latest: no step, no change
    assert merge.latest_by_kind['gps'] == 10.0


def test_a_kind_silent_for_longer_than_the_max_wait_stops_holding_the_others_back():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    merge.add('gps', 0.0, 'fix0')
    merge.add('gps', 1.0, 'fix1')               # period 1 s: holds back to 1.98 s
    merge.add('gyro', 0.0, 'g0')
    merge.add('gyro', 0.1, 'g1')
    assert merge.horizon() == pytest.approx(0.1 + NEXT_STAMP_FRACTION * 0.1)
    merge.add('gyro', 3.0, 'g2')                # gps now 2 s behind the newest: still holds
    assert merge.horizon() == pytest.approx(1.0 + NEXT_STAMP_FRACTION * 1.0)
    merge.add('gyro', 3.1, 'g3')                # 2.1 s behind: no longer
    assert merge.horizon() == pytest.approx(3.1 + NEXT_STAMP_FRACTION * 0.1)


def test_a_backlog_more_than_the_max_wait_behind_is_overtaken():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    out = _feed(merge, _round_robin(GYRO, GPS))
    stamps = [s for _, s in out]
    assert stamps != sorted(stamps)             # the later fixes left before the old gyro


def test_idle_is_true_only_with_records_waiting_and_no_input_for_the_flush_time():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    assert not merge.idle(100.0)                # nothing waiting
    merge.heard(100.0)
    merge.add('gps', 0.0, 'a')
    merge.add('gps', 1.0, 'b')
    merge.add('gyro', 0.0, 'g0')
    merge.add('gyro', 0.1, 'g1')
    assert list(merge.release(merge.horizon())) == ['a', 'g0', 'g1']
    assert len(merge) == 1
    assert not merge.idle(100.5)
    assert merge.idle(100.6)
    merge.heard(100.6)                          # any input, even one rejected later
    assert not merge.idle(100.7)
    assert list(merge.release(math.inf)) == ['b']
    assert len(merge) == 0 and not merge.idle(1000.0)


def test_far_ahead_means_past_every_stamp_heard_waiting_or_not():
    merge = InputMerge(max_wait_s=3600.0, flush_idle_s=0.5)
    assert merge.beyond_waiting(1e9, 10.0)      # nothing heard
    merge.add('gps', 0.0, 'a')
    merge.add('gps', 1.0, 'b')
    merge.add('gyro', 100.0, 'backlog end')     # waits behind the fixes
    assert len(merge) == 3
    assert not merge.beyond_waiting(105.0, 10.0)
    assert not merge.beyond_waiting(110.0, 10.0)
    assert merge.beyond_waiting(110.5, 10.0)


def test_restart_forgets_the_periods_and_keeps_what_waits():
    merge = InputMerge(max_wait_s=2.0, flush_idle_s=0.5)
    merge.add('gps', 0.0, 'a')
    merge.add('gps', 1.0, 'b')
    merge.add('gyro', 0.0, 'c')
    merge.add('gyro', 0.1, 'd')
    merge.restart()
    assert merge.horizon() == math.inf and len(merge) == 4
    assert merge.beyond_waiting(0.5, 0.0)
    assert list(merge.release(merge.horizon())) == ['a', 'c', 'd', 'b']
