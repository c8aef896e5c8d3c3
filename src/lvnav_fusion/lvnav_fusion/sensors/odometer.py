"""The odometer and wheel speed (Abbott 1997, Sections 3.3-3.4, Eq. 5.10, 5.25, 5.28, 5.43).

- Record ``odometer``: ``[count]`` pulses, the cumulative count modulo 2**32, differenced
  over the filter period ``run.filter_period_s``: distance ``S_o N`` over ``T_odo`` s,
  ``h = V T - a T^2 / 2 - S_b N - K_S_b V N`` (Eq. 5.28 with the state at the *end* of
  the interval, so ``-a T^2/2``; with ``filter.odometer_interval_state: start``, the
  thesis presets, at its start as Eq. 3.23 and 5.28 print it, ``+a T^2/2``; the sign of
  ``S_b N`` as Eq. 5.28, which follows Eq. 3.21). ``N`` in the bias terms is the count
  the state predicts when ``pulses=None`` (the EKF smooths the pulse rate instead: the
  counted ``N`` carries the quantization error that is the innovation's noise).
  R = ``(filter.odometer_quantization_noise_fraction S_o)^2`` (``white``, the thesis),
  or with ``filter.odometer_quantization_model: phase`` the filter carries the pulse
  phase ``odo_phase`` (``d_k-1``, Section 3.4, Eq. 3.22): R is one phase's variance
  ``S_o^2/12`` and after a count the state becomes this count's ``d_k``
  (:func:`phase_after_count`; the sensitivity analysis substitutes the same).
- Record ``speed``: a wheel-odometry speed (``nav_msgs/Odometry`` twist), the odometer
  model divided by ``T`` with ``N = V T / S_o``: ``V - (S_b + K_S_b V) V / S_o``;
  R = ``filter.speed_noise_rms_m_s^2`` or the message's (``fusion.speed.covariance``).
- ROS inputs: ``odometer`` (``sensor_msgs/JointState`` ``position`` of the joint named
  ``odometer``) or ``speed`` (``nav_msgs/Odometry`` twist); ``fusion.odometer.source``.
- Filter states: ``odo_sf_bias`` (S_b per pulse, first-order Gauss-Markov, Eq. 5.10) and,
  with the phase model, ``odo_phase``. Reference: ``S_b,r`` (Eq. 5.43) and, with
  ``analysis.odometer_quantization: exact``, the pulse phases ``d_k``, ``d_k-1``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.estimator.records import ACCEPTED, Measurement, PushResult
from lvnav_fusion.estimator.state import State
from lvnav_fusion.sensors.base import (
    Input,
    Kind,
    OutputRow,
    Ranks,
    ReferenceBlock,
    ReferenceNoise,
    Sensor,
)
from lvnav_sim.processes import FirstOrderGaussMarkov, RandomConstant
from lvnav_sim.sensors import pulse_phase_variance_m2

__all__ = ['COUNT_MODULUS', 'PULSE_RATE_WEIGHT', 'SENSOR', 'OdometerParams', 'phase_after_count']

COUNT_MODULUS = 2**32
PULSE_RATE_WEIGHT = 0.1      # smoothing of the pulse rate used as N in Eq. 5.28
NAME = 'odometer'
_V, _A = int(State.V), int(State.A)         # plain ints index faster than the enum


@dataclass(frozen=True)
class OdometerParams:
    """The filter's odometer and wheel-speed model, typed (schema ``odometer.*``,
    ``filter.odometer_*``, ``filter.speed_noise_rms_m_s``)."""

    scale_m: float              # S_o, m per pulse
    speed_rate_s: float         # K_S_b of the filter
    noise_m: float              # RMS quantization noise of one interval (filter)
    phase: bool                 # the filter carries the pulse phase
    state_at_start: bool        # the count is referred to the state at its interval's start
    speed_noise_m_s: float
    sf_bias_tau_s: float
    sf_bias_rms_m: float
    sf_bias_initial_rms_m: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> OdometerParams:
        S_o = float(cfg['odometer.nominal_scale_factor_m_per_pulse'])
        phase = bool(cfg['odometer.enabled']
                     and cfg['filter.odometer_quantization_model'] == 'phase')
        return cls(
            scale_m=S_o, speed_rate_s=cfg['filter.odometer_speed_error_rate'],
            noise_m=(math.sqrt(pulse_phase_variance_m2(S_o)) if phase else
                     cfg['filter.odometer_quantization_noise_fraction'] * S_o),
            phase=phase, speed_noise_m_s=cfg['filter.speed_noise_rms_m_s'],
            state_at_start=cfg['filter.odometer_interval_state'] == 'start',
            sf_bias_tau_s=cfg['filter.odometer_scale_factor_bias_time_constant_s'],
            sf_bias_rms_m=cfg['filter.odometer_scale_factor_bias_rms_fraction'] * S_o,
            sf_bias_initial_rms_m=(
                cfg['filter.initial.odometer_scale_factor_bias_rms_fraction'] * S_o))


@dataclass(frozen=True)
class OdometerReference:
    """The reference odometer (schema ``odometer.*``, ``analysis.odometer_quantization``)."""

    scale_m: float
    speed_rate_s: float          # K_S_b of the reference
    quantization: str            # exact / thesis

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> OdometerReference:
        return cls(scale_m=float(cfg['odometer.nominal_scale_factor_m_per_pulse']),
                   speed_rate_s=float(cfg['odometer.speed_error_rate']),
                   quantization=str(cfg['analysis.odometer_quantization']))


# --- measurement models (Eq. 5.28) ----------------------------------------------------------
def _distance_row(model: Any, x: np.ndarray, *, pulses: float | None = 0.0,
                  interval_s: float = 0.0, **_: Any) -> np.ndarray:
    """``H`` (1, n) of a count's distance (Eq. 5.28), ``h(x) = H x``."""
    p: OdometerParams = model.params[NAME]
    idx = model.index
    T = float(interval_s)
    # N multiplies the bias terms. ``pulses=None``: the count the state predicts,
    # (V T - a T^2/2) / S_o, not the counted one, whose quantization error is the
    # innovation's own noise (the counted N correlates gain and innovation and biases
    # S_b). At the nominal state both equal the nominal V T / S_o that the linearization
    # (Eq. 5.34) uses. The state is at the end of the counted interval (-a T^2/2), or,
    # filter.odometer_interval_state: start, at its start as Eq. 3.23 and 5.28 print it
    # (+a T^2/2: the count of the T seconds after sample k; the thesis presets).
    half_T2 = (0.5 if p.state_at_start else -0.5) * T * T
    N = (float(pulses) if pulses is not None
         else (float(x[_V]) * T + half_T2 * float(x[_A])) / p.scale_m)
    H = np.zeros((1, len(idx)))
    H[0, _V] = T - p.speed_rate_s * N
    H[0, _A] = half_T2
    bias = idx.get('odo_sf_bias')
    if bias is not None:
        H[0, bias] = -N
    if p.phase:                                 # + d_k-1 (- d_k is the noise)
        H[0, idx['odo_phase']] = 1.0
    return H


def _measure_distance(model: Any, x: np.ndarray, **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
    H = _distance_row(model, x, **kwargs)
    return H @ x, H


def _measure_speed(model: Any, x: np.ndarray, **_: Any) -> tuple[np.ndarray, np.ndarray]:
    p: OdometerParams = model.params[NAME]
    idx = model.index
    H = np.zeros((1, model.n))
    V = float(x[State.V])
    So, K = p.scale_m, p.speed_rate_s
    Sb = float(x[idx['odo_sf_bias']]) if 'odo_sf_bias' in idx else 0.0
    h = V - (Sb + K * V) * V / So
    H[0, State.V] = 1.0 - (Sb + 2.0 * K * V) / So
    if 'odo_sf_bias' in idx:
        H[0, idx['odo_sf_bias']] = -V / So
    return np.array([h]), H


def phase_after_count(model: Any, x: np.ndarray, distance_m: float, *, pulses: float,
                      interval_s: float) -> tuple[int, np.ndarray, float]:
    """The pulse phase of the count just fused as a linear function of the state:
    ``(i, row, offset)`` with ``d_k = row @ x + offset`` to put in state ``i``
    (``odo_phase``): from ``z = h(x) + d_k-1 - d_k`` (Eq. 3.22, 5.28), ``d_k = h(x) +
    d_k-1 - z``; ``h`` is linear in ``x`` given ``pulses``."""
    _, H = _measure_distance(model, x, pulses=pulses, interval_s=interval_s)
    return model.index['odo_phase'], H[0], -float(distance_m)


def _linear_args(model: Any, nominal: Any, T: float) -> dict[str, np.ndarray]:
    """Each sample's interval (``T`` at the first) and nominal pulses ``V T / S_o``
    (Eq. 5.25, 5.34); ``_measure_distance`` reads neither position."""
    Tk = np.concatenate([[T], np.diff(np.asarray(nominal.t, float))])
    return {'interval_s': Tk,
            'pulses': np.asarray(nominal.speed, float) * Tk / model.params[NAME].scale_m}


def _has_bias(model: Any) -> bool:
    return model.has('odo_sf_bias')


def _check_count(value: np.ndarray) -> str:
    c = value[0]
    return 'invalid' if c < 0 or c >= COUNT_MODULUS or c != np.floor(c) else ''


# --- the fusion core's handling of a count ---------------------------------------------------
def _on_count(core: Any, meas: Measurement) -> PushResult:
    """Difference the count over the filter period and fuse the distance (Eq. 5.25,
    5.28); a backwards or implausible count re-references without an update."""
    aux, model = core.aux, core.model
    p: OdometerParams = model.params[NAME]
    count = float(meas.value[0])
    if aux.count is None:
        _rereference(core, count, meas.stamp)
        return ACCEPTED
    delta = (count - aux.count) % COUNT_MODULUS           # a 2**32 wrap is legal
    interval = meas.stamp - aux.count_t
    if delta > COUNT_MODULUS // 2:
        _rereference(core, count, meas.stamp)             # re-reference after the fault
        return PushResult(False, 'backwards')
    if core.limits.check_distance(delta * p.scale_m, interval):
        _rereference(core, count, meas.stamp)
        return PushResult(False, 'implausible')
    if aux.initialized and interval < float(model.period_s) - 1e-6:
        return ACCEPTED                      # differenced over the filter period T
    aux.count, aux.count_t = count, meas.stamp
    aux.speed = delta * p.scale_m / interval
    # The N of the bias terms of Eq. 5.28 (S_b N + K_Sb V N): the counted N carries this
    # interval's quantization error, which is also the innovation's noise, and the
    # state's V carries the previous interval's (consecutive errors share a pulse
    # phase): both correlate gain and innovation and bias S_b. The pulse rate smoothed
    # over earlier intervals (weight 0.1 a step) is almost uncorrelated with it.
    rate = delta / interval
    pulses = rate * interval if aux.pulse_rate is None else aux.pulse_rate * interval
    aux.pulse_rate = rate if aux.pulse_rate is None else (
        aux.pulse_rate + PULSE_RATE_WEIGHT * (rate - aux.pulse_rate))
    if not aux.initialized or 'odo_sf_bias' not in model.index:
        return ACCEPTED
    distance = delta * p.scale_m
    rec = core.ekf.update(NAME, np.array((distance,)), meas.cov, stamp=meas.stamp,
                          consider=core.consider_states(meas.stamp),
                          pulses=pulses, interval_s=interval)   # Eq. 5.25, 5.28
    if p.phase:                                   # this count's phase d_k (Eq. 3.22)
        if rec.accepted:
            core.ekf.substitute(*phase_after_count(model, core.ekf.x, distance,
                                                   pulses=pulses, interval_s=interval))
        else:
            _restart_phase(core)
    return tuple.__new__(PushResult, (rec.accepted, rec.reason, rec))   # (no __new__ frame)


def _rereference(core: Any, count: float, stamp: float) -> None:
    """Difference later counts from this one; its pulse phase is a fresh draw."""
    core.aux.count, core.aux.count_t = count, stamp
    _restart_phase(core)


def _restart_phase(core: Any) -> None:
    p: OdometerParams = core.model.params[NAME]
    if p.phase and core.aux.initialized:
        core.ekf.restart_state(core.model.index['odo_phase'], p.noise_m**2)


def _note_speed(core: Any, meas: Measurement) -> None:
    core.aux.speed = float(meas.value[0])


def _source(name: str):
    return lambda cfg: cfg['fusion.odometer.source'] == name


class Odometer(Sensor):
    """The odometer pulses and the wheel speed (module docstring)."""

    name = NAME
    kinds = (
        Kind(NAME, 1, measure=_measure_distance, rows=_distance_row,
             default_cov=lambda m: np.array([[m.params[NAME].noise_m ** 2]]),
             on_record=_on_count, check=_check_count, linearized=_has_bias,
             linear_args=_linear_args),
        Kind('speed', 1, measure=_measure_speed,
             default_cov=lambda m: np.array([[m.params[NAME].speed_noise_m_s ** 2]]),
             rate_of=NAME, note=_note_speed, linearized=_has_bias),
    )
    inputs = (
        Input(NAME, NAME, 'sensor_msgs/msg/JointState', 'joint_position',
              'fusion.odometer.topic', _source('pulses'), field=NAME),
        Input('speed', 'speed', 'nav_msgs/msg/Odometry', 'odometry_twist',
              'fusion.odometer.topic', _source('twist'),
              covariance_key='fusion.speed.covariance'),
    )
    ranks = Ranks(state=3, reference=1, row=2)
    rows = (NAME,)

    def params(self, cfg: Mapping[str, Any]) -> OdometerParams:
        return OdometerParams.from_config(cfg)

    def filter_states(self, cfg: Mapping[str, Any]) -> list[tuple[list[str], Any]]:
        p = OdometerParams.from_config(cfg)
        out: list[tuple[list[str], Any]] = []
        if cfg['odometer.enabled']:
            proc = FirstOrderGaussMarkov.from_rms(p.sf_bias_tau_s, p.sf_bias_rms_m)
            out.append((['odo_sf_bias'], _with_initial(proc, p.sf_bias_initial_rms_m**2)))
        if p.phase:                                # Section 3.4: d_k ~ U(0, S_o)
            out.append((['odo_phase'], RandomConstant(variance=pulse_phase_variance_m2(p.scale_m))))
        return out

    def sim_records(self, chunk: Any, cfg: Mapping[str, Any]) -> list[Measurement]:
        stream = chunk.odometer
        if stream is None:
            return []
        return [Measurement.of(NAME, t, float(c % COUNT_MODULUS))
                for t, c in zip(stream.t, stream.count, strict=True)]

    # -- the reference system ----------------------------------------------------------------
    def reference_blocks(self, ctx: Any) -> list[ReferenceBlock]:
        ref = ctx.typed(OdometerReference)
        odo = ctx.sim_model('OdometerModel')
        blocks = [ReferenceBlock(['odo_sf_bias'], odo.scale_factor_bias_process,
                                 'odometer bias drift', 'odometer scale-factor bias S_b')]
        if ref.quantization == 'exact':
            var = pulse_phase_variance_m2(ref.scale_m)
            blocks.append(ReferenceBlock(
                ['odo_phase', 'odo_phase_prev'], None, 'odometer quantization noise',
                'odometer pulse phase d_k', Phi=np.array([[0.0, 0.0], [1.0, 0.0]]),
                Qd=np.diag([var, 0.0]), P0=np.diag([var, 0.0])))
        return blocks

    def reference_noise(self, ctx: Any) -> list[ReferenceNoise]:
        ref = ctx.typed(OdometerReference)
        if ref.quantization != 'thesis':
            return []
        return [ReferenceNoise(NAME, (ref.scale_m / 3.0) ** 2,
                               'odometer quantization (white, S_o/3)',
                               'odometer quantization noise')]

    def filter_R(self, ctx: Any) -> np.ndarray | None:
        return ctx.lin.R_f.get(NAME)

    def reference_step(self, ctx: Any, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        if k == 0:
            return
        ref = ctx.typed(OdometerReference)
        ri, T, j = ctx.ri, ctx.T, ctx.row(NAME)
        V = float(ctx.speed[k])
        N = V * T / ref.scale_m                             # nominal pulses (Eq. 5.25)
        H_r[j, ri['V']] = T - ref.speed_rate_s * N         # Eq. 5.62-5.63 with 5.28's sign
        H_r[j, ri['a']] = 0.5 * T * T
        H_r[j, ri['odo_sf_bias']] = -N
        if ref.quantization == 'exact':
            H_r[j, ri['odo_phase']], H_r[j, ri['odo_phase_prev']] = 1.0, -1.0
        H_f[j] = ctx.lin.H_f[NAME][k][0]
        measured[j] = _measured(ctx, k)
        K_f = ctx.model.params[NAME].speed_rate_s
        dz[j] = (K_f - ref.speed_rate_s) * V * N            # H_r xbar_r - H_f xbar_f

    def step_key(self, ctx: Any, k: int) -> tuple:
        """The nominal speed (Eq. 5.25), the filter's row and the schedule at ``k`` (no
        count at ``k = 0``)."""
        if k == 0:
            return ()
        return ctx.speed[k].tobytes(), ctx.lin.H_f[NAME][k].tobytes(), _measured(ctx, k)

    def step_codes(self, ctx: Any) -> np.ndarray:
        """:meth:`step_key` of every sample, as numbers (``k = 0``: its own)."""
        measured = (np.asarray(ctx.given[NAME]).astype(bool) if NAME in ctx.given
                    else np.ones(ctx.t.size, bool))
        first = np.arange(ctx.t.size) == 0
        return ctx.joint_codes(first, np.where(first, 0, ctx.value_codes(ctx.speed)),
                               np.where(first, 0, ctx.row_codes(NAME)),
                               measured & ~first)

    def outputs(self, ctx: Any, k: int) -> list[OutputRow]:
        return [OutputRow('odometer_scale_factor_bias', 'm/pulse', 1.0,
                          {'odo_sf_bias': 1.0}, {'odo_sf_bias': 1.0})]

    def substitution(self, ctx: Any) -> tuple[int, int] | None:
        """The filter's pulse phase (``filter.odometer_quantization_model: phase``)."""
        if 'odo_phase' not in ctx.lin.index:
            return None
        return ctx.lin.index['odo_phase'], ctx.row(NAME)

    def notes(self, ctx: Any) -> list[str]:
        exact = ctx.typed(OdometerReference).quantization == 'exact'
        return [
            'Odometer quantization: ' + (
                'pulse counting, D_meas - D_true = d_k - d_k-1 with d_k ~ U(0, S_o) '
                'independent per sample (RMS S_o/sqrt(6) per interval, correlated between '
                'intervals, telescoping over many).' if exact else
                'white noise of RMS S_o/3 per interval (Table A.6, as the thesis).'),
            'Filter odometer model: ' + (
                'pulse phase carried as a state (filter.odometer_quantization_model: phase), '
                'substituted after each count' if self.substitution(ctx) else
                'white quantization noise per interval (Eq. 5.28)') + (
                '; the count referred to the state at the start of its interval (Eq. 5.28 '
                'as printed, +a T^2/2).' if ctx.model.params[NAME].state_at_start else
                '; the count referred to the state at the end of its interval (the EKF, '
                '-a T^2/2).'),
        ]


def _with_initial(proc: FirstOrderGaussMarkov, variance: float) -> FirstOrderGaussMarkov:
    """The same process with another initial covariance (``filter.initial.*``)."""
    out = FirstOrderGaussMarkov(tau_s=proc.tau_s, psd=proc.psd)
    arr = np.array([[variance]])
    arr.setflags(write=False)
    object.__setattr__(out, 'initial_covariance', arr)
    return out


def _measured(ctx: Any, k: int) -> bool:
    """Whether sample ``k`` has a count (the drive's, else every sample)."""
    return bool(ctx.given[NAME][k]) if NAME in ctx.given else True


SENSOR = Odometer()
