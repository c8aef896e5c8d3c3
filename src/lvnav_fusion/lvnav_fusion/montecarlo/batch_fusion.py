"""The fusion core's handling of simulated records for N Monte Carlo runs at once.

:class:`BatchFusion` is :class:`lvnav_fusion.estimator.fusion.FusionCore` applying the
records of ``N`` simulated runs that share one record schedule (the same kinds at the
same stamps; only the values differ), over a :class:`.batch_ekf.BatchEKF`: the gyro rate
held as the exogenous input, odometer counts differenced over the filter period with the
smoothed pulse rate as ``N`` of Eq. 5.28 (and the pulse phase with
``filter.odometer_quantization_model: phase``), gated fixes with the lock-out reset of
:mod:`lvnav_fusion.estimator.recovery`, the odometer scale-factor bias a consider state
while a run is unaided, bursts (``too_fast``) as the core counts them. Everything that
differs between runs (gates, consider states, lock-outs, resets) is per run.

How a Monte Carlo uses it (:func:`lvnav_fusion.montecarlo.run.ekf_states_batch`,
:func:`lvnav_fusion.montecarlo.ekf_consistency.run_batch`): :func:`.streams.sim_streams`
stacks the runs' records (the values ``records_from_simulation`` gives, as arrays); each
run's own ``FusionCore`` takes the records until every run has started and they are in step
(:meth:`BatchFusion.ready`: started in ``map``, same filter time, same odometer interval,
no covariance propagation pending); from there one :class:`BatchFusion` takes the rest.
A run the batch cannot follow exactly is flagged: its schedule differs, a record fails
the core's screen (:attr:`Streams.regular`), or a count goes backwards or is implausible
(:attr:`BatchFusion.departed`); the caller runs those through the single filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.fusion import FusionCore
from lvnav_fusion.estimator.innovation import nis_per_dim
from lvnav_fusion.estimator.recovery import reset_to_fix
from lvnav_fusion.montecarlo.batch_ekf import BatchEKF, BatchUpdate
from lvnav_fusion.montecarlo.streams import GPS, GYRO, ODOMETER, Streams, sim_streams
from lvnav_fusion.sensors.odometer import COUNT_MODULUS, PULSE_RATE_WEIGHT, OdometerParams

__all__ = ['BatchFusion', 'Streams', 'apply_record', 'sim_streams']


# --- the fusion core over N runs ------------------------------------------------------------
#: Pulses between the two evaluations of the odometer's rows that give their slope in ``N``.
_SLOPE_STEP = 2.0**20


def _nan_if_none(v: float | None) -> float:
    return math.nan if v is None else float(v)


class BatchFusion:
    """``FusionCore`` over ``N`` runs in step (module docstring); built from their cores."""

    def __init__(self, cores: Sequence[FusionCore]) -> None:
        if not self.ready(cores):
            raise ValueError('the cores are not in step (BatchFusion.ready)')
        first = cores[0]
        self.model = model = first.model
        self.ekf = BatchEKF.stack([c.ekf for c in cores])
        self._schedule = first            # bursts: the schedule is the same for every run
        self.t = float(first.aux.t)
        aux = [c.aux for c in cores]
        self.omega = np.array([a.omega for a in aux], float)
        self.count = np.array([_nan_if_none(a.count) for a in aux])
        self.count_t = aux[0].count_t
        self.pulse_rate = np.array([_nan_if_none(a.pulse_rate) for a in aux])
        self.aided_t = np.array([_nan_if_none(a.aided_t) for a in aux])
        self.first_rejected = np.array([_nan_if_none(a.lockout.first_rejected_s) for a in aux])
        self._departed = np.zeros(len(cores), bool)
        self._unchecked: list[tuple[float, np.ndarray]] = []
        self.odometer: OdometerParams = model.params[ODOMETER]
        self.limits = first.limits
        self.aiding_timeout_s = first.aiding_timeout_s
        self.reset_after_s = first.reset_after_s
        self._consider = first._consider
        self._gps_H = model.measure(GPS, np.zeros(model.n))[1] if model.gps_mode else None
        self._R = {k: model.default_R(k) for k in (ODOMETER, GPS)
                   if k == ODOMETER or model.gps_mode}
        for c in cores:
            c.flush()                                # the innovations so far, final
        self.cores = list(cores)
        self.log: list[tuple[str, float, np.ndarray, np.ndarray, int]] = []
        self._tally: dict[tuple[str, str], np.ndarray] = {}
        self._last: dict[str, tuple[np.ndarray, float]] = {}
        self._odo_rows: tuple[float, np.ndarray, np.ndarray] | None = None
        self._handlers = {GYRO: self._on_rate, ODOMETER: self._on_count, GPS: self._on_fix}

    @staticmethod
    def ready(cores: Sequence[FusionCore]) -> bool:
        """Whether the cores are in step: started in ``map``, the same filter time, newest
        stamp and odometer interval start, the pulse rate known, no covariance
        propagation pending, no restart candidates held."""
        a0 = cores[0].aux
        for c in cores:
            a = c.aux
            if not (a.initialized and a.frame == 'map') or c.ekf._pending_x is not None:
                return False
            if a.t != a0.t or a.count_t != a0.count_t or c._newest != cores[0]._newest:
                return False
            if c._restart or (c.cfg['odometer.enabled'] and (a.count is None
                                                               or a.pulse_rate is None)):
                return False
        return True

    # -- records ---------------------------------------------------------------------------
    def push(self, kind: str, stamp: float, values: np.ndarray) -> None:
        """Apply record ``kind`` at ``stamp`` with every run's value (N, dim)."""
        if self._schedule._too_fast(kind, stamp):
            self._count(kind, False, 'too_fast')
            return
        if sensors.kind(kind).exogenous:
            self.omega = values[:, 0]
        self.ekf.predict(self.omega, stamp - self.t)
        self.t = max(self.t, stamp)
        self._handlers[kind](stamp, values)

    @property
    def departed(self) -> np.ndarray:
        """(N,) bool: the runs the batch did not follow (a count that went backwards or
        was implausible: the core re-references it, the batch does not)."""
        self._check_counts()
        return self._departed

    def _check_counts(self) -> None:
        """The checks of ``sensors.odometer._on_count`` on every count since the last
        fused one (the same reference count and stamp), done together: backwards (a
        decrease beyond half the modulus) or implausible (faster than
        ``limits.max_speed_m_s``, or no time since the reference)."""
        if not self._unchecked:
            return
        stamps = np.array([t for t, _ in self._unchecked])[:, None]
        counts = np.array([c for _, c in self._unchecked])
        self._unchecked.clear()
        delta = (counts - self.count) % COUNT_MODULUS
        interval = stamps - self.count_t
        bad = (delta > COUNT_MODULUS // 2) | (interval <= 0.0) | (
            delta * self.odometer.scale_m > self.limits.max_speed_m_s * interval)
        self._departed |= bad.any(axis=0)

    @property
    def runs(self) -> int:
        """Number of runs."""
        return self.ekf.runs

    def estimate(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(stamp, x, P)`` of every run now (``FusionCore.estimate``; it propagates the
        covariance, as the core's does)."""
        P = self.ekf.P
        return self.t, self.ekf.x.copy(), P.copy()

    def _on_rate(self, stamp: float, values: np.ndarray) -> None:
        self._count(GYRO, True, '')

    def _on_count(self, stamp: float, values: np.ndarray) -> None:
        """``sensors.odometer._on_count`` for every run (Eq. 5.25, 5.28)."""
        p = self.odometer
        count = values[:, 0]
        self._unchecked.append((stamp, count))
        interval = stamp - self.count_t
        if interval < float(self.model.period_s) - 1e-6:
            self._count(ODOMETER, True, '')
            return
        self._check_counts()
        delta = (count - self.count) % COUNT_MODULUS
        self.count, self.count_t = count, stamp
        rate = delta / interval
        pulses = self.pulse_rate * interval
        self.pulse_rate = self.pulse_rate + PULSE_RATE_WEIGHT * (rate - self.pulse_rate)
        if not self.model.has('odo_sf_bias'):
            self._count(ODOMETER, True, '')
            return
        distance = delta * p.scale_m
        res = self.ekf.update(distance[:, None], self._odometer_H(pulses, interval),
                              self._R[ODOMETER], consider=self._unaided(stamp),
                              consider_states=self._consider)
        if p.phase:                            # this count's phase d_k (Eq. 3.22)
            i = self.model.index['odo_phase']
            self.ekf.substitute(i, res.H[:, 0, :], -distance, res.accepted)
            self.ekf.restart_state(i, p.noise_m ** 2, ~res.accepted)
        self._outcome(ODOMETER, stamp, res)

    def _odometer_H(self, pulses: np.ndarray, interval: float) -> np.ndarray:
        """``H`` (N, 1, n) of the odometer's distance (``FilterModel.measure``, Eq. 5.28)
        with each run's ``N = pulses``: the model's own rows, which are affine in ``N``
        (``V T -/+ a T^2/2 - S_b N - K_S_b V N``), ``H(0) + N dH/dN`` (the slope from a
        power-of-two step, to an ulp of the model's)."""
        key = float(interval)
        if self._odo_rows is None or self._odo_rows[0] != key:
            x0 = np.zeros(self.model.n)
            H0 = self.model.measure(ODOMETER, x0, pulses=0.0, interval_s=key)[1]
            H1 = self.model.measure(ODOMETER, x0, pulses=_SLOPE_STEP, interval_s=key)[1]
            self._odo_rows = (key, H0, (H1 - H0) / _SLOPE_STEP)
        _, H0, dH = self._odo_rows
        return H0 + pulses[:, None, None] * dH

    def _unaided(self, stamp: float) -> np.ndarray | None:
        """``FusionCore.consider_states`` per run: no position accepted within
        ``fusion.aiding_timeout_s``."""
        if not self._consider or self.aiding_timeout_s <= 0.0:
            return None
        return np.isnan(self.aided_t) | (stamp - self.aided_t > self.aiding_timeout_s)

    def _on_fix(self, stamp: float, values: np.ndarray) -> None:
        """A fix (``sensors.gps._on_fix``, ``FusionCore._recover``): gated update, the
        lock-out clock per run, a reset to the fix when it is due."""
        if self._gps_H is None:
            self._count(GPS, False, 'unused')
            return
        res = self.ekf.update(values, self._gps_H, self._R[GPS])
        if res.accepted.all():                  # every run fused it: no lock-out
            self.first_rejected.fill(math.nan)
            self.aided_t.fill(stamp)
            self._outcome(GPS, stamp, res)
            return
        first = self.first_rejected
        first = np.where(res.accepted, math.nan, first)
        first = np.where(res.gated & np.isnan(first), stamp, first)
        due = (res.gated & (self.reset_after_s > 0.0) & ~np.isnan(first)
               & (stamp - first >= self.reset_after_s))
        for k in np.flatnonzero(due):           # rare: one run at a time, the core's code
            x, P = reset_to_fix(self.model, self.ekf.x[k], self.ekf.P[k], values[k],
                                self._R[GPS])
            self.ekf.set_run(k, x, P)
        first = np.where(due, math.nan, first)
        self.first_rejected = first
        fused = res.accepted | due
        self.aided_t = np.where(fused, stamp, self.aided_t)
        self._outcome(GPS, stamp, res, reset=due)

    # -- counts and innovations ------------------------------------------------------------
    def _count(self, kind: str, accepted: np.ndarray | bool, reason: str,
               reasons: np.ndarray | None = None, reset: np.ndarray | None = None) -> None:
        """Add one record's outcome per run (``FusionCore._count``): ``accepted`` (N,)
        bool or one bool for every run; ``reasons`` (N,) str overrides ``reason`` for the
        rejected runs."""
        if isinstance(accepted, bool):          # the same outcome for every run
            key = 'accepted' if accepted else 'rejected'
            self._add(kind, key, 1)
            if not accepted and reason:
                self._add(kind, f'rejected_{reason}', 1)
            return
        self._add(kind, 'accepted', accepted)
        rejected = ~accepted
        self._add(kind, 'rejected', rejected)
        if reset is not None and reset.any():
            self._add(kind, 'reset', reset)
        if not rejected.any():
            return
        if reasons is None:
            if reason:
                self._add(kind, f'rejected_{reason}', rejected)
            return
        for why in set(reasons[rejected].tolist()):
            self._add(kind, f'rejected_{why}', rejected & (reasons == why))

    def _add(self, kind: str, key: str, add: np.ndarray | int) -> None:
        self._tally[kind, key] = self._tally.get((kind, key), 0) + add

    def _outcome(self, kind: str, stamp: float, res: BatchUpdate,
                 reset: np.ndarray | None = None) -> None:
        self.log.append((kind, stamp, res.nis, res.accepted, res.H.shape[1]))
        self._last[kind] = (res.nis, res.threshold)
        if res.accepted.all():
            self._count(kind, True, '')
            return
        accepted = res.accepted if reset is None else res.accepted | reset
        reasons = np.where(res.gated, 'gate', 'numerical')
        self._count(kind, accepted, '', reasons=reasons, reset=reset)

    def nis(self, k: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Run ``k``: NIS / dim of every accepted update per sensor ``(stamps, values)``,
        its core's before the batch and the batch's."""
        out = {kind: (list(s), list(v)) for kind, (s, v) in nis_per_dim(
            self.cores[k].innovations, accepted_only=True).items()}
        for kind, stamp, nis, accepted, dim in self.log:
            if accepted[k]:
                s, v = out.setdefault(kind, ([], []))
                s.append(stamp)
                v.append(float(nis[k]) / dim)
        return {kind: (np.array(a), np.array(b)) for kind, (a, b) in out.items()}

    def summary(self, k: int) -> dict[str, Any]:
        """Run ``k``'s ``FusionCore.summary``: counts per kind and reason, the last test
        ratio per kind, resets."""
        core = self.cores[k]
        out: dict[str, Any] = {kind: dict(v) for kind, v in core.counts.items()}
        for (kind, key), arr in self._tally.items():
            c = out.setdefault(kind, {'accepted': 0, 'rejected': 0})
            n = int(arr[k] if np.ndim(arr) else arr)
            if n or key in ('accepted', 'rejected'):
                c[key] = c.get(key, 0) + n
        for kind, rec in core.ekf.last.items():
            out.setdefault(kind, {'accepted': 0, 'rejected': 0})['test_ratio'] = rec.test_ratio
        for kind, (nis, threshold) in self._last.items():   # Innovation.test_ratio
            out[kind]['test_ratio'] = (float(nis[k] / threshold) if math.isfinite(threshold)
                                       else 0.0)
        out['resets'] = core.resets
        return out


def apply_record(batch: BatchFusion | None, cores: Sequence[FusionCore], streams: Streams,
                 r: int) -> BatchFusion | None:
    """Record ``r`` of ``streams`` to the batch or, before the hand-off, to each run's core,
    handing off to a :class:`BatchFusion` as soon as the cores are in step; the batch
    (None before the hand-off)."""
    kind = streams.kinds[r]
    if batch is not None:
        batch.push(kind, float(streams.stamps[r]), streams.values[kind][:, streams.index[r]])
        return batch
    for k, core in enumerate(cores):
        core.push(streams.measurement(r, k))
    return BatchFusion(cores) if BatchFusion.ready(cores) else None
