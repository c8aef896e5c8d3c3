"""Record ordering for :class:`lvnav_fusion.estimator.fusion.FusionCore`: the history
that lets a late record rewind the filter and replay the later ones, bursts
(``too_fast``), and restart candidates (stale or far-ahead records that may confirm a
restart of the source). The rules are the fusion core's module docstring's ("Time").
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from lvnav_fusion.estimator.records import Measurement, PushResult

__all__ = ['MAX_RESTART_HELD', 'Entry', 'Reordering']

MAX_RESTART_HELD = 10_000   # restart candidates held at most (a flood of bad stamps)


_PENDING = PushResult(False, 'pending')      # (immutable: one for every entry)


@dataclass(slots=True)
class Entry:
    """One applied record with the filter state just before it (for a replay): the
    EKF's snapshot shares its arrays (``NavigationEKF.get_state``: no copies), ``aux``
    is the bookkeeping's ``_Aux.snapshot``."""

    meas: Measurement
    state: tuple
    aux: dict
    result: PushResult = _PENDING


class Reordering:
    """The ordering half of ``FusionCore`` (a mixin: it uses the core's ``ekf``, ``_aux``,
    ``_history``, ``_held``, ``_restart``, ``_newest`` and its ``_process``, ``_count``,
    ``_reject``, ``push`` and ``reset``)."""

    def _too_fast(self, kind: str, stamp: float) -> bool:
        """Whether the input already has ``fusion.max_records_per_period`` records
        (accepted or not) within one sensor period of this stamp: a burst. Each update
        counts as independent information; a thousand copies of one fix in a second would
        make the filter sure of a position the vehicle has left."""
        period = self.period_s.get(kind)
        if period is None or self.burst_n <= 0:
            return False
        seen = self._seen.get(kind)
        if seen is None:
            seen = self._seen[kind] = deque(maxlen=self.burst_n)
        # every |stamp - s| < period: the rounded differences are monotone in s, so
        # the extremes decide (min and max: no generator to run)
        burst = (len(seen) == self.burst_n and stamp - min(seen) < period
                 and max(seen) - stamp < period)
        seen.append(stamp)
        return burst

    def _candidate(self, meas: Measurement, now: float | None, reason: str) -> PushResult:
        """Reject a record behind the window (``stale``) or far ahead of the data clock
        (``future``); one more than ``fusion.reset_jump_s`` away is a restart candidate,
        and enough of them in one sequence confirm a restart (module docstring)."""
        result = self._reject(meas.kind, reason)
        if abs(meas.stamp - self._newest) <= self.reset_jump_s:
            return result                                   # late, not a restart
        held = self._restart
        if held and abs(meas.stamp - held[-1][0].stamp) > self.reset_jump_s:
            held.clear()              # not the sequence held so far: a bad stamp, again
        if not held:
            self._restart_span = (meas.stamp, meas.stamp)
        held.append((meas, now, reason))
        lo, hi = self._restart_span
        lo, hi = min(lo, meas.stamp), max(hi, meas.stamp)
        self._restart_span = (lo, hi)
        if hi - lo < self.restart_confirm_s:
            return result
        records = list(held)
        self.reset()
        for m, t, why in records:     # they were counted rejected: apply them afresh
            self._count(m.kind, PushResult(False, why), -1)
            result = self.push(m, t)
        return result

    def _snapshot(self, meas: Measurement) -> Entry:
        return Entry(meas, self.ekf.get_state(), self._aux.snapshot())

    def _restore(self, entry: Entry) -> None:
        self.ekf.set_state(entry.state)
        self._aux = self._aux.restored(entry.aux)

    def _apply_new(self, meas: Measurement) -> PushResult:
        entry = Entry(meas, self.ekf.get_state(), self._aux.__dict__.copy())  # (_snapshot)
        entry.result = self._process(meas)
        self._count(meas.kind, entry.result, +1)
        self._history.append(entry)
        self._held.add((meas.kind, meas.stamp))
        return entry.result

    def _insert_late(self, meas: Measurement) -> PushResult:
        entries = list(self._history)
        pos = next((i for i, e in enumerate(entries) if e.meas.stamp > meas.stamp),
                   len(entries))
        later = entries[pos:]
        if later:
            self._restore(later[0])
        for _ in later:
            self._history.pop()
        new = self._snapshot(meas)
        new.result = self._process(meas)
        self._count(meas.kind, new.result, +1)
        self._history.append(new)
        self._held.add((meas.kind, meas.stamp))
        self.replayed += len(later)
        for old in later:                      # replay, re-counting their outcomes
            self._count(old.meas.kind, old.result, -1)
            entry = self._snapshot(old.meas)
            entry.result = self._process(old.meas)
            self._count(old.meas.kind, entry.result, +1)
            self._history.append(entry)
        return new.result

    def _trim(self) -> None:
        if self._newest is None:
            return
        limit = self._newest - self.window_s
        while self._history and self._history[0].meas.stamp < limit:
            self._finalize(self._history.popleft())

    def _finalize(self, entry: Entry) -> None:
        self._held.discard((entry.meas.kind, entry.meas.stamp))
        if entry.result.innovation is not None and self.keep_innovations:
            self.innovations.append(entry.result.innovation)
