"""The records of N simulated Monte Carlo runs as arrays, on one schedule (for
:mod:`.batch_fusion`).

:func:`sim_streams` stacks the records ``records_from_simulation`` gives each run (the
gyro rate from the volts, Eq. 3.3; the cumulative odometer count modulo 2**32; the
available fixes, ENU m), for the record kinds the batch applies (gyro, odometer, GPS):
record ``r`` is of one kind at one stamp for every run, only its values differ. A run with
another schedule, or with a record the fusion core's screen would reject (non-finite, a
gyro rate beyond the limits, a count that is not a whole number in range), is not
``regular``: the Monte Carlo runs it through the single filter.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.fusion import FusionCore
from lvnav_fusion.estimator.records import Measurement
from lvnav_fusion.sensors import gps, gyro, odometer
from lvnav_fusion.sensors.gyro import GyroParams
from lvnav_fusion.sensors.odometer import COUNT_MODULUS

__all__ = ['GPS', 'GYRO', 'ODOMETER', 'Streams', 'sim_streams']

#: The record kinds the batch applies (their sensors' own names).
GYRO, ODOMETER, GPS = gyro.SENSOR.name, odometer.NAME, gps.NAME


def _gyro(chunk, cfg) -> tuple[np.ndarray, np.ndarray] | None:
    """Gyro records: the volts converted with the nominal scale factor (Eq. 3.3)."""
    s = chunk.gyro
    if s is None:
        return None
    p = GyroParams.from_config(cfg)
    rate = p.nominal_scale_factor * (np.asarray(s.volts, float) - p.nominal_voltage_v)
    return np.asarray(s.t, float), rate[:, None]


def _odometer(chunk, cfg) -> tuple[np.ndarray, np.ndarray] | None:
    """Odometer records: the cumulative count modulo 2**32."""
    s = chunk.odometer
    if s is None:
        return None
    return np.asarray(s.t, float), np.mod(np.asarray(s.count), COUNT_MODULUS).astype(float)[:, None]


def _gps(chunk, cfg) -> tuple[np.ndarray, np.ndarray] | None:
    """GPS records: the available fixes, ENU m."""
    g = chunk.gps
    if g is None:
        return None
    ok = np.asarray(g.available, bool)
    return np.asarray(g.t, float)[ok], np.stack([np.asarray(g.east, float)[ok],
                                                 np.asarray(g.north, float)[ok]], axis=1)


#: The record kinds the batch applies, with their records from a chunk (the values of
#: each sensor's ``sim_records``, as arrays: a test compares them).
_STREAMS = {GYRO: _gyro, ODOMETER: _odometer, GPS: _gps}


@dataclass
class Streams:
    """The records of N runs on one schedule: record ``r`` is of ``kinds[r]`` at
    ``stamps[r]``, its value for run ``i`` is ``values[kinds[r]][i, index[r]]``.
    ``regular[i]``: run ``i`` has this schedule and every record passes the core's screen."""

    kinds: tuple[str, ...]
    stamps: np.ndarray
    index: np.ndarray
    values: dict[str, np.ndarray]
    regular: np.ndarray

    def measurement(self, r: int, i: int) -> Measurement:
        """Record ``r`` of run ``i`` as the core takes it."""
        kind = self.kinds[r]
        return Measurement(kind, float(self.stamps[r]), self.values[kind][i, self.index[r]].copy())

    def select(self, runs: np.ndarray) -> Streams:
        """The streams of the runs ``runs`` (indices) only."""
        return Streams(self.kinds, self.stamps, self.index,
                       {k: v[runs] for k, v in self.values.items()}, self.regular[runs])


def _screen(kind: str, values: np.ndarray, limits) -> np.ndarray:
    """(N,) bool: every record of ``kind`` (values N x count x dim) passes the core's
    screen (``FusionCore.screen``: finite, physical limits, the kind's own check)."""
    ok = np.all(np.isfinite(values), axis=(1, 2))
    if kind == GYRO:                 # out_of_range / implausible beyond either limit
        limit = min(limits.gyro_full_scale_rad_s, limits.max_yaw_rate_rad_s)
        ok &= np.all(np.abs(values[..., 0]) <= limit, axis=1)
    elif kind == ODOMETER:
        c = values[..., 0]
        ok &= np.all((c >= 0) & (c < COUNT_MODULUS) & (c == np.floor(c)), axis=1)
    return ok


def sim_streams(cfg: Mapping[str, Any], chunks: Sequence[Any]) -> Streams | None:
    """The records of the simulated runs ``chunks`` as :class:`Streams` (the schedule is
    the first run's), or None when the batch cannot apply them (another record kind,
    input delays, stamps that are not strictly increasing per kind, a gap over
    ``fusion.reset_jump_s``)."""
    core = FusionCore(cfg)
    if any(core.delay_s.values()):
        return None
    for sensor in sensors.SENSORS:
        if sensor.name not in _STREAMS and any(sensor.sim_records(c, cfg) for c in chunks):
            return None
    per_kind = {}
    for kind, extract in _STREAMS.items():
        runs = [extract(c, cfg) for c in chunks]
        if runs[0] is not None:
            per_kind[kind] = runs
    if not per_kind:
        return None
    regular = np.ones(len(chunks), bool)
    values = {}
    for kind, runs in per_kind.items():
        t0, v0 = runs[0]
        if t0.size > 1 and not np.all(np.diff(t0) > 0.0):
            return None
        same = [r is not None and np.array_equal(r[0], t0) for r in runs]
        regular &= same
        values[kind] = np.stack([r[1] if ok else np.zeros_like(v0)
                                 for r, ok in zip(runs, same, strict=True)])
        regular &= _screen(kind, values[kind], core.limits)
    rank = {s.name: k for k, s in enumerate(sensors.SENSORS)}
    kinds = list(per_kind)
    stamps = np.concatenate([per_kind[k][0][0] for k in kinds])
    ranks = np.concatenate([np.full(per_kind[k][0][0].size, rank[sensors.owner(k).name])
                            for k in kinds])
    which = np.concatenate([np.full(per_kind[k][0][0].size, j) for j, k in enumerate(kinds)])
    index = np.concatenate([np.arange(per_kind[k][0][0].size) for k in kinds])
    order = np.lexsort((ranks, stamps))              # stable: as records_from_simulation
    stamps = stamps[order]
    if stamps.size > 1 and np.max(np.diff(stamps)) > core.reset_jump_s:
        return None
    return Streams(tuple(kinds[j] for j in which[order]), stamps, index[order], values,
                   regular)
