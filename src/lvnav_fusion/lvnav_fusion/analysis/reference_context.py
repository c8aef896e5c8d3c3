"""What the sensors' parts of the reference system see (Abbott 1997, Section 5.4).

:class:`ReferenceContext` is built once by
:func:`lvnav_fusion.analysis.reference_system.land_vehicle_problem` and handed to every
sensor's ``reference_*`` methods (:mod:`lvnav_fusion.sensors.base`): the configuration,
the nominal trajectory on the filter grid, the measurement schedule of a recorded drive,
the linearized filter, the reference state index and the measurement rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.linearization import byte_codes

__all__ = ['LINEARIZE', 'AnalysisRun', 'ReferenceContext']

#: A stand-in for ``estimator.linearization.linearize(nominal, cfg)`` while it is set (the
#: sweep's memo of the linearized filter, shared by points with the same nominal and
#: filter keys: ``lvnav_fusion.sweep.reuse``); None = ``linearize`` itself.
LINEARIZE: ContextVar[Callable[..., Any] | None] = ContextVar('lvnav_linearize', default=None)


@dataclass(frozen=True)
class AnalysisRun:
    """The run keys the reference system reads, typed (schema ``run.*``,
    ``trajectory.kind``, ``gps.outages``, ``gps.blockage.enabled``)."""

    period_s: float
    duration_s: float
    trajectory_kind: str
    outages: tuple
    random_blockage: bool

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> AnalysisRun:
        return cls(period_s=float(cfg['run.filter_period_s']),
                   duration_s=float(cfg['run.duration_s']),
                   trajectory_kind=str(cfg['trajectory.kind']),
                   outages=tuple(cfg['gps.outages']),
                   random_blockage=bool(cfg['gps.blockage.enabled']))


@dataclass
class ReferenceContext:
    """The nominal run and the filter that the reference rows are built against.

    ``t``, ``speed`` (m/s), ``heading`` (rad, clockwise from North) on the filter grid of
    step ``T``; ``given[sensor]``: the steps a recorded drive measured (else the
    configuration's schedule); ``outages``: GPS outage windows ``[start, end)`` (s);
    ``lin``/``model``: the linearized filter and its model; ``ri``: reference state
    index (set once the reference state is composed)."""

    cfg: Mapping[str, Any]
    T: float
    t: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    given: Mapping[str, np.ndarray]
    duration: float
    outages: tuple
    lin: Any
    model: Any
    drive: Any = None
    yaw: np.ndarray | None = None          # the nominal heading rate of each interval
    ri: dict[str, int] = field(default_factory=dict)
    DEG2: float = (180.0 / math.pi) ** 2   # rad^2 -> deg^2 of the angle outputs
    _typed: dict[type, Any] = field(default_factory=dict, repr=False)
    _enabled: dict[str | None, tuple] = field(default_factory=dict, repr=False)
    _every: dict[float, int] = field(default_factory=dict, repr=False)
    _outage: list[bool] | None = field(default=None, repr=False)

    def typed(self, params: type) -> Any:
        """``params.from_config(cfg)`` (a sensor's typed keys), built once per analysis."""
        hit = self._typed.get(params)
        if hit is None:
            hit = self._typed[params] = params.from_config(self.cfg)
        return hit

    def sensors(self, part: str | None = None) -> tuple:
        """The enabled sensors (``sensors.enabled``), computed once per analysis."""
        hit = self._enabled.get(part)
        if hit is None:
            hit = self._enabled[part] = sensors.enabled(self.cfg, part)
        return hit

    @property
    def n(self) -> int:
        """Number of reference states."""
        return len(self.ri)

    @staticmethod
    def row(name: str) -> int:
        """Index of a measurement row (``sensors.MEASUREMENT_ROWS``, Eq. 5.24)."""
        return sensors.MEASUREMENT_ROWS.index(name)

    def every(self, rate_hz: float) -> int:
        """Measurement every this many filter steps for a sensor at ``rate_hz``."""
        hit = self._every.get(rate_hz)
        if hit is None:
            T = self.T
            hit = self._every[rate_hz] = (max(1, round(1.0 / (rate_hz * T)))
                                          if rate_hz * T < 1.0 else 1)
        return hit

    def outage(self, k: int) -> bool:
        """Sample ``k`` inside a GPS outage window ``[start, end)`` (the simulator's
        convention); a window reaching the end of the run also covers its last instant
        (fixes denied to the end). Computed for every sample at once, on first use."""
        if self._outage is None:
            t, end = np.asarray(self.t, float), self.duration
            flags = np.zeros(t.shape, bool)
            for a, b in self.outages:
                flags |= ((a <= t) & (t < b)) | ((t == b) & (b >= end))
            self._outage = flags.tolist()
        return self._outage[k]

    def outage_flags(self) -> np.ndarray:
        """:meth:`outage` of every sample, ``(K,)`` bool."""
        self.outage(0)
        return np.array(self._outage, bool)

    def scheduled(self, rate_hz: float) -> np.ndarray:
        """``k % every(rate_hz) == 0`` of every sample, ``(K,)`` bool."""
        return np.arange(self.t.size) % self.every(rate_hz) == 0

    def row_codes(self, kind: str) -> np.ndarray:
        """``(K,)`` numbers of the filter's rows of ``kind`` (``lin.H_f[kind]``) at every
        sample: equal numbers, equal bytes (the ``tobytes`` of a sensor's ``step_key``)."""
        codes = getattr(self.lin.H_f, 'codes', None)
        return codes(kind) if codes is not None else byte_codes(self.lin.H_f[kind])

    @staticmethod
    def value_codes(values: np.ndarray) -> np.ndarray:
        """``(K,)`` numbers of a nominal's samples by their bytes (``values[k].tobytes()``)."""
        return byte_codes(np.asarray(values)[:, None])

    @staticmethod
    def joint_codes(*columns: np.ndarray) -> np.ndarray:
        """``(K,)`` numbers of the tuples of the columns' integers, in order of first
        appearance: equal numbers if and only if every column's integers are equal."""
        return byte_codes(np.column_stack([np.asarray(c, dtype=np.int64) for c in columns]))

    @staticmethod
    def float_codes(values: np.ndarray) -> np.ndarray:
        """``(K,)`` numbers of floats compared as numbers (as a dict's keys: ``-0.0 ==
        0.0``, a NaN equal to none)."""
        return np.unique(values, return_inverse=True, equal_nan=False)[1].ravel()

    @staticmethod
    def rounded_codes(values: np.ndarray) -> np.ndarray:
        """``(K,)`` numbers of ``round(v, 12)`` (Python's) compared as numbers, each
        distinct value rounded once."""
        uniq, inverse = np.unique(values, return_inverse=True, equal_nan=False)
        seen: dict[float, int] = {}
        codes = np.array([seen.setdefault(round(v, 12), len(seen)) for v in uniq.tolist()],
                         dtype=np.int64)
        return codes[inverse.ravel()]

    @staticmethod
    def key_codes(keys: list) -> np.ndarray:
        """Numbers of hashable keys, equal for equal keys."""
        seen: dict = {}
        return np.array([seen.setdefault(key, len(seen)) for key in keys], dtype=np.int64)

    def sim_model(self, name: str, *args: Any) -> Any:
        """The simulator's sensor model ``name`` (``lvnav_sim.sensors``): its error
        processes are the reference's (one definition of each model). Its random
        constants are drawn and unused here."""
        from lvnav_sim import sensors as sim_sensors

        return getattr(sim_sensors, name)(self.cfg, np.random.default_rng(0), *args)
