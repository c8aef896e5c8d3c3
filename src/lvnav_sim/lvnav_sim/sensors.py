"""Sensor error models of the reference system (Abbott 1997, Chapter 3; Tables A.4-A.6).

Each model composes the error processes of :mod:`lvnav_sim.processes` from a
:class:`lvnav_sim.config.Config`, exposes them (``*_process``) so the sensitivity analysis
can propagate the very same objects, and turns truth into sensor output, chunk by chunk in
time order (state is carried between calls, so a run can be produced in pieces).

- :class:`GyroModel` (Eq. 3.1-3.13, 5.44-5.47): output in **volts**,
  ``V_out = V_nominal + (omega_T + omega_b + v) / K_T``. ``omega_T`` is the true heading
  rate averaged over the sample interval (an integrating ADC: summing ``rate * dt``
  reproduces the true heading change exactly). ``omega_b = phi_b + varpi_b``: a random
  constant (Table A.5's ``N(0, 1.39e-6)``: a variance in (rad/s)^2, the table's "rad"
  read as rad/s) plus a second-order Gauss-Markov drift (``beta`` 2.98e-4 1/s, ``u``
  2.94e-17 (rad/s^2)^2/s: stationary RMS 5.27e-4 rad/s = 109 deg/h). The white noise
  ``v`` has RMS 4.71e-4 rad/s per filter period ``T`` (Table A.6; 0.6 mV x K_T); samples
  at ``dt`` carry RMS ``4.71e-4 sqrt(T / dt)`` (see :class:`~lvnav_sim.processes.WhiteNoise`),
  so the average over one filter period has the tabulated RMS whatever the gyro rate.
  Converting back with ``K_nominal = K_T (1 + dK/K_T)`` gives Eq. 3.5. The "10 deg/h
  better gyro" of Section 6.3.2 is ``gyro.bias_drift_psd`` divided by 9 (RMS / 3).
- :class:`OdometerModel` (Eq. 3.21-3.33): integer pulses from a physical shaft. The true
  distance per pulse is ``S_true = S_o + S_b + K_Sb V`` (Eq. 3.21, 3.31), ``S_b`` a
  first-order Gauss-Markov process (Eq. 3.32). The shaft phase (in pulses) advances by
  ``ds / S_true`` with a random initial phase ``U(0, 1)``; the cumulative count is its
  integer part. The quantization error of Fig. 3.8 is not added: it arises from counting.
  ``V`` in ``K_Sb V`` is the mean speed over the sample interval and ``S_b`` is held over
  one interval (it changes with a 1800 s time constant).
- :class:`GpsModel` (Eq. 3.34-3.44): per axis (East, North) a second-order Gauss-Markov
  bias (SA on / SA off) or the sum of two first-order Gauss-Markov biases (DGPS), plus
  white noise (1.4 m). Fixes are missing inside ``gps.outages`` windows ``[start, end)``
  (closed at the run's end when a window reaches it) and, optionally, during random
  urban blockage: a two-state Markov chain (visible /
  blocked, exponential spells with the configured means, started in its stationary
  distribution). The biases evolve through outages (the satellites' errors do not pause).
- :class:`CompassModel` (Eq. 3.14-3.19): ``Theta + theta_o + phi(Theta) + vartheta + v``,
  ``phi = A sin + B cos + C sin 2 + D cos 2`` with ``A..D ~ U(0, 0.0872)`` drawn per run,
  ``vartheta`` second-order Gauss-Markov (8 deg RMS), white noise 0.0349 rad.
- :class:`GpsHeadingModel` (Section 3.5.4): ``Theta + theta_o + v``; optionally missing
  when position fixes are (``gps_heading.available_during_outage: false``).

Every random number comes from a generator of its own (:func:`component_rng`, then one
child stream per error source), so turning one sensor on or off does not change what the
others produce for the same seed, and producing a run in pieces of any length gives the
same numbers as producing it at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from lvnav_sim.frames import wrap_angle
from lvnav_sim.processes import (
    ErrorProcess,
    FirstOrderGaussMarkov,
    RandomConstant,
    SecondOrderGaussMarkov,
    StackedProcess,
    WhiteNoise,
)
from lvnav_sim.trajectories import TruthSamples

__all__ = [
    'COMPONENTS',
    'Blockage',
    'CompassModel',
    'GpsHeadingModel',
    'GpsModel',
    'GpsStream',
    'GyroModel',
    'GyroStream',
    'HeadingStream',
    'OdometerModel',
    'OdometerStream',
    'ProcessSampler',
    'Stream',
    'compass_harmonics',
    'component_rng',
    'pulse_phase_variance_m2',
]

COMPONENTS = ('trajectory', 'gyro', 'odometer', 'gps', 'compass', 'gps_heading', 'blockage')
PULSE_WRAP = 2**32  # the published cumulative count wraps modulo 2**32 (docs/contracts.md)


def component_rng(seed: int, component: str) -> np.random.Generator:
    """The generator of one component of a run: independent streams per component."""
    return np.random.default_rng(np.random.SeedSequence(int(seed),
                                                        spawn_key=(COMPONENTS.index(component),)))


# ------------------------------------------------------------------ process sampling
class ProcessSampler:
    """Sample one :class:`ErrorProcess` along increasing times, carrying its state.

    ``x(t_first)`` is drawn from the process's initial covariance; each step uses the
    exact discretization ``(Phi, Qd)`` of its length (the same object the sensitivity
    analysis propagates), so the statistics do not depend on the sample rate.
    """

    def __init__(self, process: ErrorProcess, rng: np.random.Generator) -> None:
        self.process = process
        self.rng = rng
        P0 = process.initial_covariance
        w, V = np.linalg.eigh(0.5 * (P0 + P0.T))
        self.x = (V * np.sqrt(np.clip(w, 0, None))) @ rng.standard_normal(process.n_states)
        self.t: float | None = None

    def states(self, times: np.ndarray) -> np.ndarray:
        """States at ``times`` (s, increasing, after any earlier call): ``(len, n)``."""
        t = np.asarray(times, dtype=float)
        n = self.process.n_states
        out = np.empty((t.size, n))
        if t.size == 0:
            return out
        prev = t[0] if self.t is None else self.t
        dts = np.diff(np.concatenate([[prev], t]))
        if np.any(dts[1:] <= 0) or (self.t is not None and dts[0] <= 0):
            raise ValueError('sample times must be strictly increasing across calls')
        keys = np.round(dts, 12)
        steps = {}
        for d in np.unique(keys):
            if d > 0:
                Phi, Qd = self.process.discretize(float(d))
                w, V = np.linalg.eigh(Qd)
                steps[float(d)] = (Phi, V * np.sqrt(np.clip(w, 0, None)))
        noise = self.rng.standard_normal((t.size, n))
        if len(steps) == 1:
            out = self._constant_step(self.x, keys, steps, noise, out)
        else:
            x = self.x
            for k, d in enumerate(keys):
                if d > 0:
                    Phi, C = steps[float(d)]
                    x = Phi @ x + C @ noise[k]
                out[k] = x
        self.x = out[-1].copy()
        self.t = float(t[-1])
        return out

    @staticmethod
    def _constant_step(x: np.ndarray, keys: np.ndarray, steps: dict, noise: np.ndarray,
                       out: np.ndarray) -> np.ndarray:
        """All steps of one length (the common case), ``x_k = Phi x_{k-1} + w_k``; a zero
        first step (the first call) keeps ``x`` itself. Plain-float loops for 1 and 2
        states: a few ms per hour of samples, and no scipy.signal import at start-up."""
        (Phi, C), = steps.values()
        w = noise @ C.T
        k0 = 1 if keys[0] == 0.0 else 0
        if k0:
            out[0] = x
        n = len(x)
        if n == 1:
            phi, x0 = float(Phi[0, 0]), float(x[0])
            r0 = w[k0:, 0].tolist()
            for k, wk in enumerate(r0):
                x0 = phi * x0 + wk
                r0[k] = x0
            out[k0:, 0] = r0
        elif n == 2:
            a, b, c, d = (float(v) for v in Phi.ravel())
            x0, x1 = float(x[0]), float(x[1])
            w0, w1 = w[k0:, 0].tolist(), w[k0:, 1].tolist()
            r0, r1 = [0.0] * len(w0), [0.0] * len(w0)
            for k in range(len(w0)):
                x0, x1 = a * x0 + b * x1 + w0[k], c * x0 + d * x1 + w1[k]
                r0[k] = x0
                r1[k] = x1
            out[k0:, 0] = r0
            out[k0:, 1] = r1
        else:
            for k in range(k0, len(keys)):
                x = Phi @ x + w[k]
                out[k] = x
        return out

    def output(self, times: np.ndarray) -> np.ndarray:
        """The error value ``H x`` at ``times``."""
        return self.states(times) @ self.process.output_row[0]


# ------------------------------------------------------------------ streams
@dataclass(frozen=True)
class Stream:
    """Columnar samples of one sensor (arrays of equal length). ``records()`` yields one
    plain dataclass per sample (``<Stream>.Record``)."""

    t: np.ndarray  # s

    def __len__(self) -> int:
        return len(self.t)

    def records(self):
        """One frozen dataclass per sample, in time order."""
        rec = _record_type(type(self))
        names = [f.name for f in fields(self)]
        cols = [getattr(self, n) for n in names]
        for i in range(len(self.t)):
            yield rec(*(c[i].item() if hasattr(c[i], 'item') else c[i] for c in cols))


_RECORD_TYPES: dict[type, type] = {}


def _record_type(stream_type: type) -> type:
    if stream_type not in _RECORD_TYPES:
        from dataclasses import make_dataclass

        name = stream_type.__name__.removesuffix('Stream') + 'Record'
        _RECORD_TYPES[stream_type] = make_dataclass(
            name, [(f.name, float) for f in fields(stream_type)], frozen=True)
    return _RECORD_TYPES[stream_type]


@dataclass(frozen=True)
class GyroStream(Stream):
    volts: np.ndarray  # V_out, V
    true_rate: np.ndarray  # omega_T, rad/s (thesis, clockwise +), mean over the interval
    bias: np.ndarray  # omega_b = phi_b + varpi_b, rad/s
    noise: np.ndarray  # v_T, rad/s
    measured_rate: np.ndarray  # K_nominal (V_out - V_nominal), rad/s (Eq. 3.3)


@dataclass(frozen=True)
class OdometerStream(Stream):
    count: np.ndarray  # cumulative pulses since t = 0 (int64, not wrapped)
    distance: np.ndarray  # true path length since t = 0, m
    scale_factor: np.ndarray  # S_true = S_o + S_b + K_Sb V, m/pulse
    scale_factor_bias: np.ndarray  # S_b, m/pulse


@dataclass(frozen=True)
class GpsStream(Stream):
    available: np.ndarray  # bool: a fix is produced (not in an outage / blockage)
    east: np.ndarray  # measured position, ENU m
    north: np.ndarray
    bias_east: np.ndarray  # the correlated error, m
    bias_north: np.ndarray
    noise_east: np.ndarray  # white noise, m
    noise_north: np.ndarray


@dataclass(frozen=True)
class HeadingStream(Stream):
    available: np.ndarray  # bool
    heading: np.ndarray  # measured thesis heading, rad, wrapped to [-pi, pi)
    bias: np.ndarray  # the total bias (everything but white noise), rad
    noise: np.ndarray  # white noise, rad


# ------------------------------------------------------------------ gyro
@dataclass
class GyroModel:
    """Rate gyro in volts (Eq. 3.1-3.13); see the module docstring."""

    cfg: object
    rng: np.random.Generator
    constant_bias: float = field(init=False)

    def __post_init__(self) -> None:
        c = self.cfg
        self.v_nominal = float(c['gyro.nominal_voltage_v'])
        self.k_true = float(c['gyro.true_scale_factor_rad_s_per_v'])
        self.k_nominal = self.k_true * (1.0 + float(c['gyro.scale_factor_error_fraction']))
        self.period_s = 1.0 / float(c['gyro.rate_hz'])
        self.constant = RandomConstant(float(c['gyro.constant_bias_variance_rad2_s2']))
        self.drift = SecondOrderGaussMarkov(float(c['gyro.bias_drift_beta_1_s']),
                                            float(c['gyro.bias_drift_psd']))
        self.noise = WhiteNoise(float(c['gyro.noise_rms_rad_s']), float(c['run.filter_period_s']))
        r_const, r_drift, self._r_noise = self.rng.spawn(3)  # one stream per source
        self.constant_bias = float(math.sqrt(self.constant.variance) * r_const.standard_normal())
        self._drift = ProcessSampler(self.drift, r_drift)
        self._last_heading: float | None = None

    @property
    def bias_process(self) -> StackedProcess:
        """``omega_b,r = phi_b,r + varpi_b,r`` (Eq. 5.44-5.47), states [phi, varpi, alpha]."""
        return StackedProcess((self.constant, self.drift))

    def measure(self, truth: TruthSamples) -> GyroStream:
        """Gyro output at ``truth.t`` (consecutive samples of the gyro's own rate)."""
        t = truth.t
        if len(t) == 0:
            return GyroStream(*(np.zeros(0) for _ in range(6)))
        prev = truth.heading[0] - truth.yaw_rate[0] * self.period_s \
            if self._last_heading is None else self._last_heading
        heads = np.concatenate([[prev], truth.heading])
        rate = np.diff(heads) / self.period_s
        self._last_heading = float(truth.heading[-1])
        bias = self.constant_bias + self._drift.output(t)
        noise = self.noise.sample(self._r_noise, len(t), self.period_s)
        volts = self.v_nominal + (rate + bias + noise) / self.k_true  # Eq. 3.1-3.2, 3.6-3.7
        measured = self.k_nominal * (volts - self.v_nominal)  # Eq. 3.3
        return GyroStream(t, volts, rate, bias, noise, measured)


# ------------------------------------------------------------------ odometer
def pulse_phase_variance_m2(scale_m_per_pulse: float) -> float:
    """Variance (m^2) of the pulse phase ``d_k`` (Eq. 3.22): the distance past the last
    pulse when a count is taken, uniform on ``[0, S_o)`` for a pick-up anywhere between
    trigger points (Section 3.4). Each interval's quantization error is ``d_k-1 - d_k``."""
    return float(scale_m_per_pulse) ** 2 / 12.0


@dataclass
class OdometerModel:
    """Odometer pulses from a shaft with random initial phase (Eq. 3.21-3.33)."""

    cfg: object
    rng: np.random.Generator

    def __post_init__(self) -> None:
        c = self.cfg
        self.s_o = float(c['odometer.nominal_scale_factor_m_per_pulse'])
        self.k_sb = float(c['odometer.speed_error_rate'])
        self.period_s = 1.0 / float(c['odometer.rate_hz'])
        self.scale_bias = FirstOrderGaussMarkov.from_rms(
            float(c['odometer.scale_factor_bias_time_constant_s']),
            float(c['odometer.scale_factor_bias_rms_fraction']) * self.s_o)
        r_sb, r_phase = self.rng.spawn(2)
        self._sb = ProcessSampler(self.scale_bias, r_sb)
        self.initial_phase = float(r_phase.uniform(0.0, 1.0))  # pulses, U(0, 1)
        self._phase = self.initial_phase
        self._last_distance: float | None = None

    @property
    def scale_factor_bias_process(self) -> FirstOrderGaussMarkov:
        """``S_b,r`` (Eq. 5.43)."""
        return self.scale_bias

    def measure(self, truth: TruthSamples) -> OdometerStream:
        t = truth.t
        sb = self._sb.output(t)
        prev = truth.distance[0] if self._last_distance is None else self._last_distance
        ds = np.diff(np.concatenate([[prev], truth.distance]))
        v_mean = ds / self.period_s
        s_true = self.s_o + sb + self.k_sb * v_mean  # Eq. 3.21, 3.31
        phase = self._phase + np.cumsum(ds / s_true)
        self._phase = float(phase[-1]) if len(phase) else self._phase
        self._last_distance = float(truth.distance[-1]) if len(t) else self._last_distance
        count = (np.floor(phase) - math.floor(self.initial_phase)).astype(np.int64)
        return OdometerStream(t, count, truth.distance.copy(), s_true, sb)


# ------------------------------------------------------------------ GPS
@dataclass
class Blockage:
    """Scheduled outages plus optional random blockage: ``available(t)`` is a pure
    function of time, fixed for the whole run when the model is built."""

    windows: tuple[tuple[float, float], ...]
    switches: np.ndarray  # times at which the random blockage state flips, s
    blocked_at_0: bool
    run_end_s: float = float('inf')

    @classmethod
    def from_config(cls, cfg, rng: np.random.Generator) -> Blockage:
        windows = tuple(cfg['gps.outages'])
        run_end = float(cfg['run.duration_s'])
        if not cfg['gps.blockage.enabled']:
            return cls(windows, np.zeros(0), False, run_end)
        mv = float(cfg['gps.blockage.mean_visible_s'])
        mb = float(cfg['gps.blockage.mean_blocked_s'])
        blocked = bool(rng.uniform() < mb / (mv + mb))  # stationary start
        t_end = float(cfg['run.duration_s'])
        times, t, state = [], 0.0, blocked
        while t <= t_end:
            t += float(rng.exponential(mb if state else mv))
            times.append(t)
            state = not state
        return cls(windows, np.array(times), blocked, run_end)

    def available(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        ok = np.ones(t.shape, dtype=bool)
        for start, end in self.windows:
            # [start, end); a window reaching the end of the run also covers its last
            # instant ("fixes denied from 1300 s" to the end; the analysis does the same)
            closed = end >= self.run_end_s
            ok &= ~((t >= start) & ((t < end) | (closed & (t <= end))))
        if len(self.switches):
            flips = np.searchsorted(self.switches, t, side='right')
            blocked = (flips % 2 == 1) != self.blocked_at_0
            ok &= ~blocked
        return ok


@dataclass
class GpsModel:
    """GPS position fixes in ENU (Eq. 3.34-3.44); see the module docstring."""

    cfg: object
    rng: np.random.Generator
    blockage: Blockage

    def __post_init__(self) -> None:
        c = self.cfg
        self.mode = c['gps.mode']
        self.noise = WhiteNoise(float(c['gps.noise_rms_m']))
        self.axis_process = self.bias_process_for(c)
        r_e, r_n, r_ve, r_vn = self.rng.spawn(4)
        self._axes = [ProcessSampler(self.axis_process, r) for r in (r_e, r_n)]
        self._noise_rngs = (r_ve, r_vn)

    @staticmethod
    def bias_process_for(cfg) -> ErrorProcess:
        """The per-axis bias process of ``gps.mode`` (the same for East and North)."""
        mode = cfg['gps.mode']
        if mode in ('sa_on', 'sa_off'):  # Eq. 3.34-3.39
            return SecondOrderGaussMarkov(float(cfg[f'gps.{mode}.beta_1_s']),
                                          float(cfg[f'gps.{mode}.psd']))
        return StackedProcess((  # Eq. 3.40-3.44
            FirstOrderGaussMarkov(float(cfg['gps.dgps.lambda_tau_s']),
                                  float(cfg['gps.dgps.lambda_psd'])),
            FirstOrderGaussMarkov(float(cfg['gps.dgps.xi_tau_s']), float(cfg['gps.dgps.xi_psd'])),
        ))

    @property
    def error_variance_m2(self) -> float:
        """A-priori variance of one fix's error per horizontal axis: stationary bias + noise."""
        H = self.axis_process.output_row
        bias_var = float((H @ self.axis_process.stationary_covariance() @ H.T)[0, 0])
        return bias_var + self.noise.variance_at()

    def measure(self, truth: TruthSamples) -> GpsStream:
        t = truth.t
        be, bn = (s.output(t) for s in self._axes)
        ne, nn = (self.noise.sample(r, len(t)) for r in self._noise_rngs)
        ok = self.blockage.available(t)
        return GpsStream(t, ok, truth.x + be + ne, truth.y + bn + nn, be, bn, ne, nn)


# ------------------------------------------------------------------ headings
def compass_harmonics(A: float, B: float, C: float, D: float,
                      heading: np.ndarray) -> np.ndarray:
    """``phi = A sin(Theta) + B cos(Theta) + C sin(2 Theta) + D cos(2 Theta)`` (Eq. 3.19)."""
    h = np.asarray(heading, dtype=float)
    return A * np.sin(h) + B * np.cos(h) + C * np.sin(2 * h) + D * np.cos(2 * h)


@dataclass
class CompassModel:
    """Fluxgate compass (Eq. 3.14-3.19); see the module docstring."""

    cfg: object
    rng: np.random.Generator

    def __post_init__(self) -> None:
        c = self.cfg
        self.constant = RandomConstant(float(c['compass.constant_bias_variance_rad2']))
        self.harmonic_max = float(c['compass.harmonic_max_rad'])
        self.disturbance = SecondOrderGaussMarkov(float(c['compass.disturbance_beta_1_s']),
                                                  float(c['compass.disturbance_psd']))
        self.noise = WhiteNoise(float(c['compass.noise_rms_rad']))
        r_const, r_dist, self._r_noise = self.rng.spawn(3)
        self.theta_o = float(math.sqrt(self.constant.variance) * r_const.standard_normal())
        self.A, self.B, self.C, self.D = (float(v) for v in
                                          r_const.uniform(0.0, self.harmonic_max, 4))
        self._dist = ProcessSampler(self.disturbance, r_dist)

    def error_variance_rad2(self, heading: np.ndarray) -> np.ndarray:
        """A-priori error variance at ``heading``: constant bias + the harmonics averaged
        over ``A..D ~ U(0, a)`` + stationary disturbance + white noise."""
        a = self.harmonic_max
        h = np.asarray(heading, dtype=float)
        basis = np.stack([np.sin(h), np.cos(h), np.sin(2 * h), np.cos(2 * h)])
        mean = 0.5 * a * basis.sum(axis=0)
        harm = mean**2 + (a * a / 12.0) * (basis**2).sum(axis=0)
        dist = float(self.disturbance.stationary_covariance()[0, 0])
        return self.constant.variance + harm + dist + self.noise.variance_at()

    def measure(self, truth: TruthSamples, available: np.ndarray | None = None) -> HeadingStream:
        t = truth.t
        phi = compass_harmonics(self.A, self.B, self.C, self.D, truth.heading)
        bias = self.theta_o + phi + self._dist.output(t)
        noise = self.noise.sample(self._r_noise, len(t))
        ok = np.ones(len(t), dtype=bool) if available is None else available
        return HeadingStream(t, ok, wrap_angle(truth.heading + bias + noise), bias, noise)


@dataclass
class GpsHeadingModel:
    """Two-antenna GPS heading (Section 3.5.4): constant bias + white noise."""

    cfg: object
    rng: np.random.Generator
    blockage: Blockage

    def __post_init__(self) -> None:
        c = self.cfg
        self.constant = RandomConstant(float(c['gps_heading.constant_bias_variance_rad2']))
        self.noise = WhiteNoise(float(c['gps_heading.noise_rms_rad']))
        r_const, self._r_noise = self.rng.spawn(2)
        self.theta_o = float(math.sqrt(self.constant.variance) * r_const.standard_normal())
        self.survives_outages = bool(c['gps_heading.available_during_outage'])

    @property
    def error_variance_rad2(self) -> float:
        return self.constant.variance + self.noise.variance_at()

    def measure(self, truth: TruthSamples) -> HeadingStream:
        t = truth.t
        noise = self.noise.sample(self._r_noise, len(t))
        bias = np.full(len(t), self.theta_o)
        ok = (np.ones(len(t), dtype=bool) if self.survives_outages
              else self.blockage.available(t))
        return HeadingStream(t, ok, wrap_angle(truth.heading + bias + noise), bias, noise)
