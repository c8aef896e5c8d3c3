"""Exact reuse between the points of a sweep, in one worker process.

Points of one sweep share much of their work; what two points share is found from the
content of their sensitivity problems (Chapter 2), never from what a key is assumed to
change, so a reused piece is the same computation on the same numbers:

- **the filter pass** (:func:`lvnav_fusion.analysis.sensitivity.propagation._filter_pass`,
  Eq. 2.6-2.10): the filter's gains and covariance depend only on the filter's model
  (``Phi_f``, ``Q_f``, ``H_f``, ``R_f``, the schedule, ``P_f(0)``), not on the truth;
  points that change only the truth (a gyro's true noise, a GPS bias's true spectrum)
  share it. Keyed by the bytes of those matrices at every step;
- **a prefix of a run**: the recursion is sequential in time, so a point whose problem is
  the first K steps of a problem already computed (the same sources, initial
  covariances, outputs and the same matrices at each of those steps: an outage axis that
  ends the run, ``run.duration_s`` with it) has the first K steps of that budget. Taken
  only when the longer run's superposition holds (then the shorter's does too: its mean
  is the longer's, cut).

- **the linearized filter** (``estimator.linearization.linearize``, Eq. 2.49-2.53, 5.3-5.35:
  the filter's per-step matrices and measurement rows about the nominal): keyed by the
  nominal trajectory's bytes and the value of every configuration key it read (recorded
  while it ran: the same values take the same path, reading the same keys), so points
  that change only the truth share it.

A point whose pieces were not seen is computed as ``lvnav budget`` computes it. Memory is
bounded (the last few of each).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from lvnav_fusion.analysis.sensitivity import BudgetResult, SensitivityProblem, Step, run

__all__ = ['PointReuse', 'process_reuse']

#: Every Step field (a prefix must match in all of them).
_ALL_FIELDS = tuple(f.name for f in fields(Step))
#: The truth's fields (Eq. 2.1-2.3, 2.14, 2.50): the filter pass reads none of them. Every
#: other field (the filter's model, the schedule, a field added later) is in its key.
_TRUTH_FIELDS = ('Phi_r', 'Q_r', 'H_r', 'R_r', 'C_r', 'Gamma', 'Psi', 'xi_u', 'dz')
_FILTER_FIELDS = tuple(f for f in _ALL_FIELDS if f not in _TRUTH_FIELDS)


def _digest(parts: Iterable[Any]) -> bytes:
    """Content digest of arrays (dtype, shape and bytes), tuples, strings and None."""
    h = hashlib.blake2b(digest_size=16)
    for v in parts:
        if v is None:
            h.update(b'N;')
        elif isinstance(v, str | bytes | int | float | bool | tuple):
            h.update(repr(v).encode() + b';')
        else:
            a = np.ascontiguousarray(v)
            h.update(f'{a.dtype.str}{a.shape};'.encode())
            h.update(a.tobytes())
    return h.digest()


def _step_sequence(steps: list[Step], fields: tuple[str, ...]) -> bytes:
    """The digests of ``fields`` of every step, concatenated (16 bytes a step); steps
    sharing a ``Step`` object (the builder's time-invariant stretches) are digested once."""
    seen: dict[int, bytes] = {}
    out = []
    for st in steps:
        d = seen.get(id(st))
        if d is None:
            d = seen[id(st)] = _digest(getattr(st, f) for f in fields)
        out.append(d)
    return b''.join(out)


def _head(problem: SensitivityProblem) -> bytes:
    """What a run depends on besides its steps: sources, initial covariances, outputs."""
    return _digest([tuple((s.name, s.group, s.kind) for s in problem.sources),
                    problem.P_r0, problem.P_f0, tuple(problem.output_names)])


_RESULT_ARRAYS = ('times', 'contributions', 'total', 'deterministic', 'filter_mean_square')


def _frozen(result: BudgetResult) -> BudgetResult:
    """``result`` with its arrays read-only: kept in the memo and handed out as it is
    (copying a 3000-step ``sa-on`` budget and its filter pass cost ~7 ms a point, 7-10 %
    of it; a reader that wrote into a kept array would now get numpy's ValueError
    instead of changing the next point's numbers). ``run`` makes every one of them, its
    times too (a copy of the problem's, which a build may keep)."""
    for name in _RESULT_ARRAYS:
        getattr(result, name).flags.writeable = False
    return result


def _prefix(result: BudgetResult, K: int) -> BudgetResult:
    """The first K steps of a kept budget: read-only views of its arrays, no copies."""
    return BudgetResult(
        times=result.times[:K], output_names=list(result.output_names),
        sources=list(result.sources), contributions=result.contributions[:K],
        total=result.total[:K], deterministic=result.deterministic[:K],
        filter_mean_square=result.filter_mean_square[:K],
        superposition=result.superposition)


_MISSING = object()


class _Recorder(Mapping):
    """A configuration that records every key read through it (and what it held)."""

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        self._cfg = cfg
        self.reads: dict[str, Any] = {}
        self.everything = False

    def __getitem__(self, key: str) -> Any:
        try:
            value = self._cfg[key]
        except KeyError:
            self.reads[key] = _MISSING
            raise
        self.reads[key] = value
        return value

    def __iter__(self):
        self.everything = True            # a reader of the whole: keyed by all of it
        return iter(self._cfg)

    def __len__(self) -> int:
        self.everything = True
        return len(self._cfg)


def _same_reads(cfg: Mapping[str, Any], reads: Mapping[str, Any] | None) -> bool:
    """``cfg`` holds what a recorded reader saw (``None``: the whole, compared in full)."""
    if reads is None:
        return False
    return all(cfg.get(k, _MISSING) == v for k, v in reads.items())


@dataclass
class _Linearized:
    nominal: bytes
    reads: dict[str, Any] | None
    lin: Any


@dataclass
class _Stored:
    head: bytes
    sequence: bytes
    times: np.ndarray
    result: BudgetResult


@dataclass
class PointReuse:
    """The reuse memo of one process: :meth:`analyse` is a drop-in for
    :func:`lvnav_fusion.analysis.sensitivity.run`; the counters say what it reused. The
    memo's lists are guarded by a lock (a worker may run tasks in several threads); the
    work itself runs outside it."""

    max_filters: int = 6
    max_results: int = 6
    max_linearized: int = 4
    counts: dict[str, int] = field(default_factory=lambda: {
        'filter_hits': 0, 'filter_misses': 0, 'prefix_hits': 0, 'runs': 0,
        'linearize_hits': 0, 'linearize_misses': 0})
    _filters: OrderedDict = field(default_factory=OrderedDict, repr=False)
    _results: list[_Stored] = field(default_factory=list, repr=False)
    _linearized: list[_Linearized] = field(default_factory=list, repr=False)
    _lock: Any = field(default_factory=threading.Lock, repr=False)

    @contextmanager
    def building(self) -> Iterator[None]:
        """While active, the land-vehicle build takes its linearized filter from
        :meth:`linearize` (``analysis.reference_context.LINEARIZE``)."""
        from lvnav_fusion.analysis.reference_context import LINEARIZE

        token = LINEARIZE.set(self.linearize)
        try:
            yield
        finally:
            LINEARIZE.reset(token)

    def linearize(self, nominal: Any, cfg: Mapping[str, Any]) -> Any:
        """``linearize(nominal, cfg)``, or the one of a point with the same nominal and
        the same values of every key that one read."""
        from lvnav_fusion.estimator.linearization import linearize

        key = _digest([nominal.t, nominal.speed, nominal.heading, nominal.yaw_rate])
        with self._lock:
            for i, seen in enumerate(self._linearized):
                if seen.nominal == key and _same_reads(cfg, seen.reads):
                    self._linearized.insert(0, self._linearized.pop(i))
                    self.counts['linearize_hits'] += 1
                    return seen.lin
            self.counts['linearize_misses'] += 1
        recorder = _Recorder(cfg)
        lin = linearize(nominal, recorder)
        reads = None if recorder.everything else recorder.reads
        with self._lock:
            self._linearized.insert(0, _Linearized(key, reads, lin))
            del self._linearized[self.max_linearized:]
        return lin

    def analyse(self, problem: SensitivityProblem) -> BudgetResult:
        """The batched sensitivity analysis of ``problem``, reusing what was seen; its
        arrays are read-only (the memo keeps them: :func:`_frozen`)."""
        head = _head(problem)
        sequence = _step_sequence(problem.steps, _ALL_FIELDS)
        times = np.asarray(problem.times, dtype=float)
        K = times.size
        with self._lock:
            longer = next((stored for stored in self._results
                           if stored.head == head and stored.times.size >= K
                           and stored.sequence.startswith(sequence)
                           and np.array_equal(stored.times[:K], times)
                           and stored.result.superposition), None)
            self.counts['prefix_hits' if longer else 'runs'] += 1
        if longer is not None:
            return _prefix(longer.result, K)
        result = _frozen(run(problem, filter_pass=self._filter_pass))
        kept = _Stored(head, sequence, times, result)   # the caller's, read-only (_frozen)
        with self._lock:
            self._results.insert(0, kept)
            del self._results[self.max_results:]
        return result

    def _filter_pass(self, problem: SensitivityProblem, steps: Any, m: int, p: int
                     ) -> tuple[np.ndarray, np.ndarray]:
        from lvnav_fusion.analysis.sensitivity.propagation import _filter_pass

        key = (_digest([problem.P_f0, m, p, np.asarray(steps.u_of_k)]),
               _step_sequence(problem.steps, _FILTER_FIELDS))
        with self._lock:
            hit = self._filters.get(key)
            if hit is not None:
                self._filters.move_to_end(key)
            self.counts['filter_hits' if hit is not None else 'filter_misses'] += 1
        if hit is None:
            hit = _filter_pass(problem, steps, m, p)
            with self._lock:
                self._filters[key] = hit
                while len(self._filters) > self.max_filters:
                    self._filters.popitem(last=False)
        # the kept arrays themselves: the propagation only reads them (a test checks that
        # they are unchanged by a run); writable, as the compiled kernels take them (a
        # read-only array is another numba type: another compilation)
        return hit


_PROCESS: PointReuse | None = None


_PROCESS_LOCK = threading.Lock()


def process_reuse() -> PointReuse:
    """This process's memo (a Dask worker keeps it across the tasks it runs)."""
    global _PROCESS
    with _PROCESS_LOCK:
        if _PROCESS is None:
            _PROCESS = PointReuse()
        return _PROCESS
