"""Offline fusion core: time-ordered measurement records -> EKF estimates (no ROS).

Inputs are plain :class:`Measurement` records (``ros/adapters.py`` makes them from
messages, :func:`records_from_simulation` from a simulator chunk). Their kinds, values
(SI, thesis conventions: heading clockwise from North, heading rate clockwise positive,
ENU metres) and how each is applied are their sensor modules' (:mod:`lvnav_fusion.sensors`:
the gyro rate is the held exogenous input, odometer counts are differenced over the
filter period, fixes and map positions start the filter, the rest are gated updates).
``cov`` is the measurement covariance, or ``None`` for the filter's own (Table A.3).

Time: every record is applied at its stamp, in stamp order. Records are applied as
soon as they arrive (no added latency); one arriving out of order, up to
``filter.reorder_window_s`` behind the newest stamp, rewinds the filter to just before
its stamp and replays the later records (the history is kept that long). Rejected and
counted per kind (``counts``; every reason: ``input_limits.REASONS``): ``stale`` (older
than the window), ``future`` (stamp more than ``fusion.max_future_s`` ahead of the
caller's ``now``), ``duplicate`` (same kind and stamp twice), ``invalid`` (non-finite
value, bad covariance), ``out_of_range`` / ``implausible`` (beyond the physical limits
``limits.*``: gyro full scale, vehicle yaw rate and speed; :mod:`input_limits`),
``backwards`` (odometer count decreasing), ``too_fast`` (a fix, heading or twist speed
when its input already has ``fusion.max_records_per_period`` records within one sensor
period ``1 / <sensor>.rate_hz`` of it: a burst), ``gate`` (innovation test).
:meth:`FusionCore.screen` runs the checks that need no other record (a receiver can
reject at arrival, before any queue).

A stale record never resets the filter by itself: one far back (more than
``fusion.reset_jump_s`` behind the newest stamp), or far ahead (that much ahead of it:
``future`` even when no receiver clock bounds it, e.g. a bag replayed without
``/clock``), is only a restart candidate. The source restarted (a bag looping, a
simulator restarted, every input resuming after a gap) when such candidates form one
sequence (consecutive ones less than ``fusion.reset_jump_s`` apart) spanning
``fusion.restart_confirm_s`` of their own stamps while no record newer than the newest
arrived; then the filter resets cleanly and the held candidates are applied from the
start. Single bad stamps between valid data (stamp 0, 1901, days old or ahead) are
rejected as ``stale`` or ``future`` and change nothing.

Initialization: the first position fix starts the filter once a heading is known (a
heading record, or the course between two fixes at least ``fusion.init_distance_m``
apart). The position covariance is the exact conditional given that fix: position error
``-(H_bias b + v)``, correlated with the GPS bias states. :meth:`FusionCore.initialize`
starts it from a given state instead (Monte Carlo tests). Without a fix the filter starts
in ``odom`` from the first yaw rate and speed and is aligned to ``map`` when fixes come
(:mod:`lvnav_fusion.estimator.startup`; ``waiting_for`` says what start-up waits for).
The ordering half of the core (history, replays, bursts, restarts) is
:mod:`lvnav_fusion.estimator.reorder`, the start-up half :mod:`~lvnav_fusion.estimator.startup`.

Real robots (issue 12): a record of an input with ``fusion.<input>.delay_s`` describes the
vehicle that long before its stamp and is applied there (the window grows by the largest
delay); without a position fix accepted for ``fusion.aiding_timeout_s`` the odometer
scale-factor bias is a consider state (only position aiding observes it); fixes rejected
for ``fusion.gps.reset_after_s`` reset the position to the fix
(:mod:`lvnav_fusion.estimator.recovery`, counted ``reset``).

Lagging inputs (robot_localization's ``smooth_lagged_data`` with ``history_length``): a
record of an input with ``fusion.<input>.max_lag_s`` (the map-matched pose, computed from
the filter's own output and arriving that much later) is applied at its stamp when it is
up to that long behind the newest stamp (rewind, replay); the history is kept that long.
Older, it is ``stale`` and never a restart candidate (it cannot mean the source restarted).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.ekf import NavigationEKF
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import Innovation
from lvnav_fusion.estimator.input_limits import InputLimits, check_record
from lvnav_fusion.estimator.input_timing import input_delays, input_lags
from lvnav_fusion.estimator.records import Estimate, Measurement, PushResult
from lvnav_fusion.estimator.recovery import LockoutClock, reset_to_fix
from lvnav_fusion.estimator.reorder import MAX_RESTART_HELD, Entry, Reordering
from lvnav_fusion.estimator.startup import StartUp

__all__ = ['KINDS', 'Estimate', 'FusionCore', 'Measurement', 'PushResult',
           'records_from_simulation', 'run_offline']

#: The record kinds (the registry's, :data:`lvnav_fusion.sensors.RECORD_KINDS`).
KINDS = sensors.RECORD_KINDS
_DIM = {name: sensors.kind(name).dim for name in KINDS}
_SPEC = sensors.KINDS             # kind name -> Kind (one dict lookup per record)
_new = tuple.__new__
#: States only position aiding observes: consider states while unaided (consider_states).
_UNAIDED_CONSIDER = ('odo_sf_bias',)


@dataclass
class _Aux:
    """Filter-side bookkeeping besides x and P (snapshotted with them for replays)."""

    t: float | None = None                 # filter time (s)
    omega: float = 0.0                     # held gyro rate (rad/s)
    omega_psd: float | None = None         # its noise from the message, (rad/s)^2 s
    omega_t: float | None = None           # stamp of the last gyro sample
    count: float | None = None             # last odometer count
    count_t: float | None = None
    speed: float | None = None             # last speed (odometer or twist)
    pulse_rate: float | None = None        # smoothed pulses/s of the intervals before
    heading: float | None = None           # last heading record (rad) and its stamp
    heading_t: float | None = None
    pending_fix: tuple[float, np.ndarray, np.ndarray] | None = None
    initialized: bool = False
    frame: str | None = None               # 'odom' (dead reckoning) or 'map' once started
    rate_seen: bool = False                # a yaw-rate record came
    fix_seen: bool = False                 # a position record came (start-up at a fix)
    aided_t: float | None = None           # stamp of the last accepted position record
    lockout: LockoutClock = field(default_factory=LockoutClock)   # recovery

    def snapshot(self) -> dict[str, Any]:
        """Its fields (a dict copy, the cheapest snapshot; the values are immutable or
        replaced, never changed in place), for :meth:`restored`."""
        return self.__dict__.copy()

    @staticmethod
    def restored(fields: Mapping[str, Any]) -> _Aux:
        """A new bookkeeping with the fields of a :meth:`snapshot`."""
        new = _Aux.__new__(_Aux)
        new.__dict__.update(fields)
        return new


class FusionCore(StartUp, Reordering):
    """Applies records to a :class:`NavigationEKF` in stamp order (module docstring)."""

    def __init__(self, cfg: Mapping[str, Any], model: FilterModel | None = None,
                 keep_innovations: bool = True) -> None:
        self.cfg = cfg
        self.keep_innovations = keep_innovations    # (a node running for days: False)
        self.model = model or FilterModel.from_config(cfg)
        self.ekf = NavigationEKF(self.model, gate_probability=cfg['filter.gate_probability'])
        self.delay_s = input_delays(cfg)
        self.lag_s = input_lags(cfg)
        self.late_s = float(cfg['filter.reorder_window_s']) + max(self.delay_s.values(),
                                                                   default=0.0)
        self.window_s = max([self.late_s, *self.lag_s.values()])   # the history kept
        self.aiding_timeout_s = float(cfg['fusion.aiding_timeout_s'])
        self.reset_after_s = float(cfg['fusion.gps.reset_after_s'])
        self._dead_reckoning = bool(cfg['gyro.enabled'] and cfg['odometer.enabled'])
        self._consider = tuple(self.model.index[n] for n in _UNAIDED_CONSIDER
                               if self.model.has(n))
        self.reset_jump_s = float(cfg['fusion.reset_jump_s'])
        self.max_future_s = float(cfg['fusion.max_future_s'])
        self.restart_confirm_s = float(cfg['fusion.restart_confirm_s'])
        self.limits = InputLimits.from_config(cfg)
        self.burst_n = int(cfg['fusion.max_records_per_period'])
        # kinds limited to their sensor's rate (too_fast)
        self.period_s = {k.name: 1.0 / float(cfg[f'{k.rate_of}.rate_hz'])
                         for k in sensors.KINDS.values() if k.rate_of}
        self._seen: dict[str, deque[float]] = {}      # the latest stamps of each input
        self.init_distance_m = float(cfg['fusion.init_distance_m'])
        self.counts: dict[str, dict[str, int]] = {}
        self.resets = 0
        self.replayed = 0       # records re-applied after a late one (reordering's cost)
        self.innovations: list[Innovation] = []     # final outcomes, each once (if kept)
        self._history: deque[Entry] = deque()
        self._held: set[tuple[str, float]] = set()      # (kind, stamp) in the history
        self._aux = _Aux()
        self._newest: float | None = None
        self._restart: deque[tuple[Measurement, float | None, str]] = deque(
            maxlen=MAX_RESTART_HELD)
        self._restart_span = (0.0, 0.0)     # stamps of the held candidates, min and max

    # -- public API ----------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        """Whether the filter has started."""
        return self._aux.initialized

    @property
    def aux(self) -> _Aux:
        """The bookkeeping besides x and P (held rate, last count, speed, heading) that
        the sensors' record handlers read and write."""
        return self._aux

    @property
    def frame(self) -> str | None:
        """The frame of the estimate: ``'odom'`` (dead reckoning, not aligned to any fix
        yet), ``'map'``, or None before the start."""
        return self._aux.frame

    def initialize(self, stamp: float, x0: np.ndarray, P0: np.ndarray | None = None) -> None:
        """Start the filter at ``stamp`` from ``x0``/``P0`` (default P: the model's P(0)),
        in ``map``, as if aided at ``stamp``."""
        self.ekf.reset(x0, P0)
        self._aux.t = float(stamp)
        self._aux.initialized = True
        self._aux.frame = 'map'
        self._aux.aided_t = float(stamp)
        self._newest = max(self._newest or stamp, stamp)

    def estimate(self, copy: bool = True) -> Estimate | None:
        """The current estimate (at the newest applied stamp), or None before start.
        ``copy=False``: ``x`` and ``P`` are the filter's own arrays, not copies, for a
        caller that only reads them (the node publishing it): they stay as they are, as
        :class:`NavigationEKF` replaces its arrays and never writes them in place."""
        if not self._aux.initialized:
            return None
        x, P = self.ekf.x, self.ekf.P
        return Estimate(float(self._aux.t), x.copy() if copy else x, P.copy() if copy else P,
                        self.model.names, self._aux.omega, self.model.gps_mode,
                        self._aux.frame or 'map')

    def unaided(self, stamp: float) -> bool:
        """Whether no position record was accepted within ``fusion.aiding_timeout_s`` of
        ``stamp`` (or none yet)."""
        aided = self._aux.aided_t
        return self.aiding_timeout_s > 0.0 and (
            aided is None or stamp - aided > self.aiding_timeout_s)

    def consider_states(self, stamp: float) -> tuple[int, ...]:
        """The states a non-position update must leave unchanged at ``stamp``: while
        unaided, those only position aiding observes (the odometer scale-factor bias:
        wheel speed and counts observe ``V (1 - S_b / S_o)``, Eq. 5.28, not ``S_b``;
        the EKF's linearization at a changing speed would otherwise learn it from noise
        and shrink its variance). A Schmidt consider update: their gain is zero, the
        Joseph form keeps the covariance exact for that gain."""
        if not self._consider or self.aiding_timeout_s <= 0.0:      # (unaided, inline)
            return ()
        aided = self._aux.aided_t
        return self._consider if aided is None or stamp - aided > self.aiding_timeout_s else ()

    def screen(self, meas: Measurement, now: float | None = None) -> str:
        """``''`` or the reason to reject a record, from the checks that need no other
        record: kind, finite stamp, ``future`` against the receiver clock ``now``, value
        and covariance, physical limits (``out_of_range``, ``implausible``)."""
        if meas.kind not in _DIM or not math.isfinite(meas.stamp):
            return 'invalid'
        if now is not None and meas.stamp > now + self.max_future_s:
            return 'future'
        return check_record(meas) or self.limits.check(meas.kind, float(meas.value[0]))

    def reject(self, kind: str, reason: str) -> PushResult:
        """Count a record of ``kind`` rejected for ``reason`` (by :meth:`screen` or by
        an adapter) without applying it."""
        return self._reject(kind, reason)

    def push(self, meas: Measurement, now: float | None = None,
             screened: bool = False) -> PushResult:
        """Apply one record (``now``: the receiver's clock, for the future-stamp check;
        ``screened``: the caller had :meth:`screen` pass it, so only the future-stamp
        check against this ``now`` is made again)."""
        kind = meas.kind
        if screened:
            problem = ('future' if now is not None and meas.stamp > now + self.max_future_s
                       else '')
        else:
            problem = self.screen(meas, now)
        if problem:
            return self._reject(kind, problem)
        delay = self.delay_s.get(kind)
        if delay:                             # it describes the vehicle that long before
            meas = Measurement(kind, meas.stamp - delay, meas.value, meas.cov)
        stamp = meas.stamp
        newest = self._newest
        if newest is not None and stamp < newest - self.lag_s.get(kind, self.late_s):
            if kind in self.lag_s:       # a lagging input's old record restarts nothing
                return self._reject(kind, 'stale')
            return self._candidate(meas, now, 'stale')
        if newest is not None and stamp > newest + self.reset_jump_s:     # ahead()
            return self._candidate(meas, now, 'future')
        if (kind, stamp) in self._held:
            return self._reject(kind, 'duplicate')
        if kind in self.period_s and self._too_fast(kind, stamp):   # (rate-bound kinds)
            return self._reject(kind, 'too_fast')
        if newest is None or stamp >= newest:
            if newest is None or stamp > newest:
                self._restart.clear()           # the data clock goes on: no restart
            result = self._apply_new(meas)
        else:
            result = self._insert_late(meas)
        self._newest = stamp if newest is None or stamp >= newest else newest
        history = self._history
        if history and history[0].meas.stamp < self._newest - self.window_s:
            self._trim()                          # (the test of _trim's first step)
        return result

    def ahead(self, stamp: float) -> bool:
        """Whether ``stamp`` is more than ``fusion.reset_jump_s`` ahead of the newest
        applied stamp (the data clock): ``future`` unless it starts a confirmed jump."""
        return self._newest is not None and stamp > self._newest + self.reset_jump_s

    def flush(self) -> None:
        """Finalize every record still held for reordering (end of a bag)."""
        while self._history:
            self._finalize(self._history.popleft())

    def reset(self) -> None:
        """Forget everything but the counts (a jump back in time)."""
        self.flush()
        self.ekf.reset()
        self._aux = _Aux()
        self._newest = None
        self._restart.clear()
        self._seen.clear()
        self.resets += 1

    def summary(self) -> dict[str, Any]:
        """Counts per kind, last test ratio per kind, resets: what diagnostics report."""
        out: dict[str, Any] = {k: dict(v) for k, v in self.counts.items()}
        for kind, rec in self.ekf.last.items():
            out.setdefault(kind, {'accepted': 0, 'rejected': 0})['test_ratio'] = rec.test_ratio
        out['resets'] = self.resets
        return out

    def _count(self, kind: str, result: PushResult, sign: int) -> None:
        c = self.counts.get(kind)
        if c is None:
            c = self.counts[kind] = {'accepted': 0, 'rejected': 0}
        if result.accepted:
            c['accepted'] += sign
            if result.reason == 'reset':          # a position reset (recovery)
                c['reset'] = c.get('reset', 0) + sign
        else:
            c['rejected'] += sign
            key = f'rejected_{result.reason}'
            c[key] = c.get(key, 0) + sign

    def _reject(self, kind: str, reason: str) -> PushResult:
        result = PushResult(False, reason)
        self._count(kind, result, +1)
        return result

    # -- applying one record ---------------------------------------------------------------
    def _process(self, meas: Measurement) -> PushResult:
        aux = self._aux
        kind = _SPEC[meas.kind]       # (screened: a known kind)
        stamp = meas.stamp
        if kind.exogenous:            # a sample covers the interval ending at its stamp
            aux.omega = float(meas.value[0])
            aux.omega_psd = (float(meas.cov[0, 0]) * (stamp - aux.omega_t)
                             if meas.cov is not None and aux.omega_t is not None
                             and stamp > aux.omega_t else None)   # variance x interval
            aux.omega_t = stamp
            aux.rate_seen = True
        if aux.initialized and stamp > aux.t:    # (predict does nothing for dt <= 0)
            self.ekf.predict(aux.omega, stamp - aux.t, aux.omega_psd)
            aux.t = stamp
        if kind.note is not None:
            kind.note(self, meas)
        if kind.start_cov is None:                    # not a position record
            result = kind.on_record(self, meas)
            if not aux.initialized and not aux.fix_seen and self._dead_reckoning:
                self._maybe_start_in_odom(meas.stamp)
            return result
        if aux.frame == 'odom':                       # fixes align map (start-up rule)
            return self.try_start(meas)
        result = kind.on_record(self, meas)
        if aux.initialized and meas.kind == 'gps':
            result = self._recover(meas, result)
        if result.accepted and aux.initialized:
            aux.aided_t = meas.stamp
        return result

    def fuse(self, meas: Measurement, **measure_kwargs: Any) -> PushResult:
        """A gated update with the record (the sensors' handlers call it); while unaided
        a non-position update leaves the consider states unchanged
        (:meth:`consider_states`)."""
        consider = () if _SPEC[meas.kind].start_cov is not None else (
            self.consider_states(meas.stamp))
        rec = self.ekf.update(meas.kind, meas.value, meas.cov, stamp=meas.stamp,
                              consider=consider, **measure_kwargs)
        return _new(PushResult, (rec.accepted, rec.reason, rec))   # (no __new__ frame)

    def _recover(self, meas: Measurement, result: PushResult) -> PushResult:
        """Fixes rejected for ``fusion.gps.reset_after_s``: reset the position to this
        one (:mod:`lvnav_fusion.estimator.recovery`), counted ``reset``."""
        aux = self._aux
        if result.accepted:
            aux.lockout = aux.lockout.accepted()
            return result
        if result.reason != 'gate':
            return result
        aux.lockout = aux.lockout.rejected(meas.stamp)
        if not aux.lockout.reset_due(meas.stamp, self.reset_after_s):
            return result
        x, P = reset_to_fix(self.model, self.ekf.x, self.ekf.P, meas.value,
                            self._start_R(meas))
        self.ekf.set_state((x, P, 0.0, 0.0, None))
        aux.lockout = aux.lockout.accepted()
        rec = result.innovation               # gated, then the position reset to it
        return PushResult(True, 'reset', None if rec is None else rec._replace(reason='reset'))


def run_offline(cfg: Mapping[str, Any], records: Iterable[tuple[Measurement, float | None]],
                output_period_s: float | None = None,
                core: FusionCore | None = None) -> tuple[list[Estimate], FusionCore]:
    """Fuse ``(record, receive_time_or_None)`` pairs in arrival order; estimates every
    ``output_period_s`` of filter time (default ``fusion.output_period_s``; 0: after
    every record)."""
    core = core or FusionCore(cfg)
    period = cfg['fusion.output_period_s'] if output_period_s is None else output_period_s
    out: list[Estimate] = []
    next_t: float | None = None
    for meas, now in records:
        core.push(meas, now)
        est = core.estimate()
        if est is None:
            continue
        if out and est.stamp < out[-1].stamp - core.reset_jump_s:
            next_t = None                   # the filter was reset
        if next_t is None or est.stamp >= next_t:
            out.append(est)
            next_t = est.stamp + period if period > 0 else est.stamp
    core.flush()
    return out, core


def records_from_simulation(chunk: Any, cfg: Mapping[str, Any]) -> list[Measurement]:
    """The records a simulator chunk (``lvnav_sim.simulation.SimChunk``) gives the filter,
    in stamp order (ties in registry order: the gyro first, as its sample covers the
    interval ending there) -- the raw-topic inputs without ROS, from each sensor's
    ``sim_records`` (gyro volts converted with the nominal scale factor, Eq. 3.3;
    cumulative pulses, fixes in ENU, headings)."""
    out: list[tuple[float, int, Measurement]] = []
    for rank, sensor in enumerate(sensors.SENSORS):
        out.extend((m.stamp, rank, m) for m in sensor.sim_records(chunk, cfg))
    out.sort(key=lambda r: (r[0], r[1]))
    return [m for _, _, m in out]
