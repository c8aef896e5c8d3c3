"""Merge of live inputs into stamp order before the filter (``ekf_node``; no ROS).

Each topic arrives in stamp order, but an executor takes one message per ready topic in
turn, so under load a 10 Hz gyro backlog falls seconds behind a 2 Hz fix stream. A
record therefore waits here until no input kind can still deliver an earlier stamp:
topics are FIFO, so kind ``k`` cannot before its next expected stamp, its last stamp plus
:data:`NEXT_STAMP_FRACTION` of its measured period (an exponential average of the stamp
steps, ``0.9 old + 0.1 new``). A kind heard once has no period yet and holds nothing
back (were it to, the first fix would hold every gyro sample for a GPS period after
start-up). A kind silent for more than ``max_wait_s`` (data seconds) behind the newest
stamp (a GPS outage) stops holding the others back, and everything waiting is released
when no input has come for ``flush_idle_s`` (wall seconds, given by the caller). What is
still late goes to the filter's own reorder window (``filter.reorder_window_s``).

Times are arguments: data stamps (s) and the caller's wall clock (s); nothing here reads
a clock.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterator
from typing import Any

from lvnav_sim.config import ConfigError

__all__ = ['NEXT_STAMP_FRACTION', 'NODE_RANGES', 'ROUNDING_S', 'InputMerge', 'node_parameter']

NEXT_STAMP_FRACTION = 0.98  # of a kind's period: when its next stamp can come at the earliest
#: Tolerance of :meth:`InputMerge.release` (s): a stamp at the horizon exactly, which the
#: float rounding of integer nanoseconds (and of the period) can put an ulp above it, is
#: released (an ulp of a wall time in seconds is ~0.24 us; 1 us is nothing against 2 % of
#: any sensor's period). Without it a gyro sample 0.98 s after a 1 Hz fix could wait for
#: the next fix.
ROUNDING_S = 1e-6
# ekf_node's merge parameters (s): default and allowed range, checked at start
# (ConfigError: exit 2)
NODE_RANGES = {'input_merge_max_wait_s': (2.0, 0.01, 3600.0),
               'input_flush_idle_s': (0.5, 0.01, 60.0)}


def node_parameter(overrides: dict[str, Any], name: str) -> float:
    """Pop the node parameter ``name`` (seconds) from ``overrides``; ConfigError naming it
    and its range when it is out of range."""
    default, low, high = NODE_RANGES[name]
    value = overrides.pop(name, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f'{name}: expected a number of seconds, got {value!r}')
    value = float(value)
    if not low <= value <= high:          # NaN fails too
        raise ConfigError(f'{name}: {value!r} is out of range; must be in [{low:g}, {high:g}] s')
    return value


class InputMerge:
    """Records waiting in stamp order, per-kind latest stamp and period (module docstring).

    ``max_wait_s``: how far (data s) a kind's latest stamp may lag the newest one and
    still hold records back, and the longest stamp step counted as a period.
    ``flush_idle_s``: wall seconds without input after which :meth:`idle` is true.
    """

    def __init__(self, max_wait_s: float, flush_idle_s: float) -> None:
        self.max_wait_s = float(max_wait_s)
        self.flush_idle_s = float(flush_idle_s)
        self._heap: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()   # equal stamps: the input rate, then arrival order
        self.latest_by_kind: dict[str, float] = {}
        self.period_by_kind: dict[str, float] = {}
        self._last_input_wall_s = -math.inf

    def __len__(self) -> int:
        """Number of records waiting."""
        return len(self._heap)

    def heard(self, wall_s: float) -> None:
        """An input arrived (accepted or not) at wall time ``wall_s``."""
        self._last_input_wall_s = wall_s

    def idle(self, wall_s: float) -> bool:
        """Records wait and no input came for more than ``flush_idle_s`` before ``wall_s``."""
        return bool(self._heap) and wall_s - self._last_input_wall_s > self.flush_idle_s

    def beyond_waiting(self, stamp: float, jump_s: float) -> bool:
        """``stamp`` is more than ``jump_s`` past every stamp heard (waiting or applied)."""
        return stamp > max(self.latest_by_kind.values(), default=-math.inf) + jump_s

    def add(self, kind: str, stamp: float, item: Any, holds: bool = True,
            exogenous: bool = False) -> None:
        """Let ``item`` (a record of input ``kind`` stamped ``stamp``, s) wait.
        ``holds=False``: a lagging input (the map-matched pose, computed from the filter's
        own output): it waits in stamp order but never holds the others back (were it
        to, the filter would wait for a pose that needs the filter's next output).
        ``exogenous``: the input rate (the gyro), released before the other records of its
        stamp whatever the arrival order: its sample covers the interval ending at its
        stamp, so a fix at that stamp must be predicted with it (as offline)."""
        if holds:
            self._note_stamp(kind, stamp)
        heapq.heappush(self._heap, (stamp, not exogenous, next(self._seq), item))

    def _note_stamp(self, kind: str, stamp: float) -> None:
        last = self.latest_by_kind.get(kind)
        if last is not None and last < stamp <= last + self.max_wait_s:
            step = stamp - last           # (a longer step is silence, or a bad stamp)
            old = self.period_by_kind.get(kind)
            self.period_by_kind[kind] = step if old is None else 0.9 * old + 0.1 * step
        self.latest_by_kind[kind] = stamp if last is None else max(last, stamp)

    def horizon(self) -> float:
        """No input heard from recently can still deliver a stamp at or before this (s);
        ``inf`` when none holds anything back."""
        latest = self.latest_by_kind
        if not latest:
            return math.inf
        oldest_holding = max(latest.values()) - self.max_wait_s
        periods = self.period_by_kind
        horizon = math.inf
        for kind, last in latest.items():     # (a loop: no comprehension's frame per input)
            if kind in periods and last >= oldest_holding:
                horizon = min(horizon, last + NEXT_STAMP_FRACTION * periods[kind])
        return horizon

    def release(self, horizon: float) -> Iterator[Any]:
        """Remove and yield the waiting items stamped at or before ``horizon`` (within
        :data:`ROUNDING_S`), in stamp order (``math.inf``: all of them, the flush); each
        leaves as it is yielded."""
        horizon += ROUNDING_S
        while self._heap and self._heap[0][0] <= horizon:
            yield heapq.heappop(self._heap)[-1]

    def restart(self) -> None:
        """Forget every kind's latest stamp and period (the source restarted); records
        still waiting stay."""
        self.latest_by_kind.clear()
        self.period_by_kind.clear()
