"""The navigation filter's model (Abbott 1997, Section 5.3): one definition, two uses.

The same code gives the nonlinear extended-Kalman-filter step (``ekf.py``) and the
linearized filter about a nominal trajectory that the sensitivity analysis needs
(:func:`linearize`, Section 2.4 and 5.3).

State (Eq. 5.2), composed from the configured sensors (``FilterModel.names``): the
kinematic states first (:mod:`lvnav_fusion.estimator.state`), then each configured
sensor's own (:mod:`lvnav_fusion.sensors`, in their ``Ranks.state`` order):

=====================  ======  ==========================================================
name                   unit    meaning
=====================  ======  ==========================================================
``px``, ``py``         m       position East, North (ENU at the datum)
``V``                  m/s     speed
``a``                  m/s^2   acceleration, first-order Gauss-Markov (Eq. 5.5-5.6)
``theta``              rad     heading, clockwise from North (Eq. 5.7)
``gyro_bias``          rad/s   rate-gyro bias, random walk (Eq. 5.8, 3.9)
``compass_bias``       rad     if ``compass.enabled``: random walk (Eq. 5.9, 3.20)
``gps_heading_bias``   rad     if ``gps_heading.enabled``: random walk (Eq. 5.9)
``odo_sf_bias``        m       if ``odometer.enabled``: S_b per pulse, 1st-order GM (5.10)
``odo_phase``          m       if ``filter.odometer_quantization_model`` is ``phase``: the
                               distance past the last pulse at the last count, minus
                               ``S_o/2`` (Eq. 3.22's ``d_k``), constant between counts
``gps_lambda_x`` ...   m       if ``gps.enabled``: ``gps_lambda_x, gps_xi_x, gps_lambda_y,
                               gps_xi_y``. SA on/off: 2nd-order GM per axis (Eq. 5.13-5.14,
                               xi in m/s); DGPS: two 1st-order GM per axis (Eq. 5.15-5.16)
=====================  ======  ==========================================================

Process model (continuous time, the gyro an exogenous input, Eq. 5.3-5.11)::

    px' = V sin(theta)    py' = V cos(theta)    V' = a    a' = -a / tau_a + u_a
    theta' = omega_meas - gyro_bias             gyro_bias' = u_omega_b     (+ error blocks)

``omega_meas`` (rad/s, clockwise positive) is the converted gyro output
(:func:`gyro_rate_from_volts`, Eq. 3.3: ``K_nominal (V_out - V_nominal)``), held constant
over a step (zero-order hold). Its white noise, RMS ``filter.gyro_noise_rms_rad_s`` for
one sample per filter period ``T``, enters as the input noise ``B psi``: variance
``sigma^2 T / dt`` for a sample held ``dt`` s, i.e. the same spectral density at any rate.

Every Gauss-Markov / random-walk model is an ``lvnav_sim.processes`` object (one
definition of each model: ``F``, ``G``, ``psd``), discretized exactly for any ``dt``
in closed form (:mod:`lvnav_fusion.estimator.discretize`), and a rotation by the heading
(a gather, :mod:`lvnav_fusion.estimator.transition_basis`) gives the exact ``Phi``/``Q``
of the model linearized at ``(V, theta_mid)`` for any speed and heading: a step not seen
yet (real-world stamp jitter) is one compiled call of a few microseconds.

Measurements: ``h(x)`` and ``H`` of a kind from :meth:`FilterModel.measure`, its
default covariance from :meth:`FilterModel.default_R`: lookups of the kind's sensor
module (``gps``, ``odometer``, ``speed``, ``compass``, ``gps_heading``, ``map``,
``map_cross_track``: :mod:`lvnav_fusion.sensors` and each module's docstring).

Linearized filter for the sensitivity analysis::

    lin = linearize(NominalTrajectory(t, speed, heading, yaw_rate), cfg)
    lin.names            # state names (tuple), lin.index['theta'] etc.
    lin.xbar_f           # (K, n) nominal filter state (px, py integrated; V; theta; 0 else)
    lin.Phi_f[k]         # (n, n) step k -> k+1 (Eq. 2.49), about the nominal at step k
    lin.Q_f[k]           # (n, n) filter process noise of that step, including the filter's
                         #        own gyro-noise term B Psi_f B^T
    lin.B[k]             # (n, 1) input matrix of the exogenous gyro input u_k (Eq. 5.18)
    lin.Psi_f            # filter's assumed variance of one gyro sample (rad/s)^2
    lin.H_f['gps'][k]    # (m, n) measurement rows of each kind FilterModel.sensors() lists
    # with filter.odometer_quantization_model: phase, 'odo_phase' is in lin.names and the
    # analysis substitutes it after each count (sensitivity.Step.substitute)
    lin.R_f['gps']       # (m, m) filter's measurement covariance (constant over k)
    lin.period_s         # the step T

``k`` runs over the nominal samples; the last sample has no step (``Phi_f`` has
``K - 1`` entries, ``H_f`` has ``K``). The exogenous input of step ``k`` is
``u_k = omega_meas - omega_bar_k`` (Eq. 5.18), applied over ``[t_k, t_k+1)``. The
reference-side matrices (``Xi``, ``Gamma``, ``Psi`` of Eq. 5.22) involve the reference
states and are built by the sensitivity analysis from ``B``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.ekf_kernels import propagate_mean, transition_weights
from lvnav_fusion.estimator.state import KINEMATIC_STATES, POSITION, State
from lvnav_fusion.estimator.transition_basis import TransitionBasis
from lvnav_fusion.sensors import gps, odometer
from lvnav_fusion.sensors.gyro import gyro_rate_from_volts, nominal_gyro_scale_factor
from lvnav_fusion.sensors.map_matching import cross_track_covariance
from lvnav_fusion.sensors.odometer import phase_after_count
from lvnav_sim.processes import (
    ErrorProcess,
    FirstOrderGaussMarkov,
    RandomConstant,
    RandomWalk,
    SecondOrderGaussMarkov,
    StackedProcess,
)

__all__ = [
    'KINEMATIC_STATES',
    'POSITION',
    'FilterModel',
    'KinematicParams',
    'Linearization',
    'NominalTrajectory',
    'State',
    'cross_track_covariance',
    'gyro_rate_from_volts',
    'linearize',
    'nominal_gyro_scale_factor',
]

_F8 = np.dtype(np.float64)
_B_WEIGHTS = np.array([0, 1, 2, 6, 7, 8])   # B's terms of transition_weights: 1, V times w[:3]
_PX, _PY, _V, _A, _THETA, _BIAS = map(int, State)   # plain ints index faster than the enum


@dataclass(frozen=True)
class KinematicParams:
    """The filter's kinematic model, typed (schema ``filter.*``, ``run.filter_period_s``)."""

    acceleration_tau_s: float
    acceleration_psd: float
    gyro_bias_psd: float
    gyro_noise_rms_rad_s: float
    period_s: float
    initial_rms: Mapping[str, float]

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> KinematicParams:
        return cls(
            acceleration_tau_s=cfg['filter.acceleration_tau_s'],
            acceleration_psd=cfg['filter.acceleration_psd'],
            gyro_bias_psd=cfg['filter.gyro_bias_psd'],
            gyro_noise_rms_rad_s=cfg['filter.gyro_noise_rms_rad_s'],
            period_s=cfg['run.filter_period_s'],
            initial_rms={
                'px': cfg['filter.initial.position_rms_m'],
                'py': cfg['filter.initial.position_rms_m'],
                'V': cfg['filter.initial.speed_rms_m_s'],
                'a': cfg['filter.initial.acceleration_rms_m_s2'],
                'theta': cfg['filter.initial.heading_rms_rad'],
                'gyro_bias': cfg['filter.initial.gyro_bias_rms_rad_s'],
            })


@dataclass(frozen=True)
class FilterModel:
    """The filter's model built from a configuration (see the module docstring).

    ``params[sensor]`` holds each registered sensor's typed filter parameters (its
    module's ``params``), whether or not it is configured."""

    names: tuple[str, ...]
    tau_a: float
    accel: FirstOrderGaussMarkov
    gyro_bias: RandomWalk
    gyro_noise_rms_per_period: float
    period_s: float
    blocks: tuple[tuple[slice, ErrorProcess], ...]
    params: Mapping[str, Any]
    initial_rms: Mapping[str, float]
    index: Mapping[str, int] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'index', {n: i for i, n in enumerate(self.names)})
        object.__setattr__(self, '_basis', TransitionBasis(
            self.n, self.tau_a, float(self.accel.G[0, 0]), float(self.gyro_bias.G[0, 0]),
            self.gyro_noise_rms_per_period**2 * self.period_s, self.blocks))
        ops: list[tuple[int, int, Any]] = []

        def compile_ops(proc: ErrorProcess, start: int) -> None:
            if isinstance(proc, RandomWalk | RandomConstant):
                return                                   # the mean stays
            if isinstance(proc, FirstOrderGaussMarkov):
                ops.append((1, start, float(proc.tau_s)))
            elif isinstance(proc, SecondOrderGaussMarkov):
                ops.append((2, start, float(proc.beta_1_s)))
            elif isinstance(proc, StackedProcess):
                for sl, part in zip(proc.slices(), proc.parts, strict=True):
                    compile_ops(part, start + sl.start)
            else:
                ops.append((3, start, proc))

        for sl, proc in self.blocks:
            compile_ops(proc, sl.start)
        object.__setattr__(self, '_mean_ops', tuple(ops))
        table = np.array([op for op in ops if op[0] != 3], dtype=float).reshape(-1, 3)
        object.__setattr__(self, '_mean_table', table)          # propagate_mean's ops
        object.__setattr__(self, '_generic_ops', tuple((i, p) for k, i, p in ops if k == 3))

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> FilterModel:
        """Compose the state from the sensors configured (each sensor's
        ``filter_states``, in their ``Ranks.state`` order)."""
        names = list(KINEMATIC_STATES)
        blocks: list[tuple[slice, ErrorProcess]] = []
        for sensor in sensors.by_rank('state'):
            for new, proc in sensor.filter_states(cfg):
                blocks.append((slice(len(names), len(names) + len(new)), proc))
                names.extend(new)
        kin = KinematicParams.from_config(cfg)
        return cls(
            names=tuple(names),
            tau_a=kin.acceleration_tau_s,
            accel=FirstOrderGaussMarkov(tau_s=kin.acceleration_tau_s, psd=kin.acceleration_psd),
            gyro_bias=RandomWalk(psd=kin.gyro_bias_psd,
                                 initial_variance=kin.initial_rms['gyro_bias']**2),
            gyro_noise_rms_per_period=kin.gyro_noise_rms_rad_s,
            period_s=kin.period_s,
            blocks=tuple(blocks),
            params={s.name: s.params(cfg) for s in sensors.SENSORS},
            initial_rms=dict(kin.initial_rms),
        )

    @property
    def gps_mode(self) -> str | None:
        """The GPS bias model of the filter (``gps.mode``), None without GPS."""
        return self.params[gps.NAME].mode

    @property
    def odometer_phase(self) -> bool:
        """Whether the filter carries the odometer pulse phase (``odo_phase``)."""
        return self.params[odometer.NAME].phase

    # -- sizes and names -----------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.names)

    def has(self, name: str) -> bool:
        """Whether the state ``name`` is part of this filter."""
        return name in self.index

    def initial_covariance(self) -> np.ndarray:
        """P(0): diagonal kinematic choices (``filter.initial.*``) and the error blocks'
        initial covariances (GPS bias: the filter model's stationary covariance)."""
        P = np.zeros((self.n, self.n))
        for i, name in enumerate(KINEMATIC_STATES):
            P[i, i] = self.initial_rms[name] ** 2
        for sl, proc in self.blocks:
            P[sl, sl] = proc.initial_covariance
        return P

    # -- process model ---------------------------------------------------------------------
    def propagate(self, x: np.ndarray, omega_meas: float, dt: float) -> np.ndarray:
        """The nonlinear state after ``dt`` s with the gyro rate held (Eq. 5.3-5.16).

        Speed and acceleration follow the Gauss-Markov mean exactly; the position follows
        the arc of constant turn rate ``omega_meas - gyro_bias`` with the exact mean
        distance; error blocks their mean ``Phi x``. Compiled
        (:func:`lvnav_fusion.estimator.ekf_kernels.propagate_mean`, bit for bit the
        Python-float arithmetic it replaced); blocks of other process kinds here.
        """
        xs = x if (type(x) is np.ndarray and x.dtype == _F8
                   and x.flags.c_contiguous) else np.ascontiguousarray(x, dtype=float)
        if xs.shape != (len(self.names),):               # (the kernel reads unchecked)
            raise ValueError(f'state must have {self.n} entries, got shape {xs.shape}')
        out = np.empty(xs.shape[0])
        propagate_mean(xs, float(omega_meas), float(dt), float(self.tau_a), self._mean_table,
                       out)
        for i, proc in self._generic_ops:                # error blocks of other kinds
            out[i:i + proc.n_states] = (np.asarray(proc.discretize(dt)[0])
                                        @ xs[i:i + proc.n_states])
        return out

    def gyro_sample_variance(self, dt: float) -> float:
        """Variance of one gyro rate sample held ``dt`` s, (rad/s)^2 (same psd any rate)."""
        return self.gyro_noise_rms_per_period**2 * self.period_s / dt

    def _error_discrete(self, dt: float) -> tuple[np.ndarray, ...]:
        """Full-size pieces of ``Phi``, ``Q``, ``B`` over ``dt`` in the local frame, split
        by powers of ``V``: ``Phi = P0 + V P1``, ``Q = Q0 + V Q1 + V^2 Q2`` (gyro input
        noise included), ``B = b0 + V b1`` (closed forms: ``TransitionBasis.local``)."""
        M, b = self._basis.local(dt)
        return (*M, *b)

    def transition(self, x: np.ndarray, omega_meas: float,
                   dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Phi, Q, B)`` of the model linearized at ``x`` over ``dt`` s.

        Exact (equal to Van Loan) for the model with the mean speed over the step and the mid-step
        heading held; ``Q`` includes the gyro input noise ``B sigma^2(dt) B^T``.
        """
        return self.transition_at(*self.transition_point(x, omega_meas, dt), dt)

    def transition_point(self, x: np.ndarray, omega_meas: float,
                         dt: float) -> tuple[float, float]:
        """``(V, theta_mid)``: mean speed and mid-step heading, all of ``x`` and
        ``omega_meas`` that :meth:`transition` reads (:func:`linearize` caches on it)."""
        a, tau = float(x[_A]), self.tau_a
        V = float(x[_V]) + a * tau * (1.0 + tau * math.expm1(-dt / tau) / dt)
        return V, float(x[_THETA]) + 0.5 * (omega_meas - float(x[_BIAS])) * dt

    def transition_at(self, V: float, th_mid: float,
                      dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`transition` at its :meth:`transition_point` ``(V, th_mid)``."""
        phi_b, q_b, b_b = self._rotation_basis(dt)
        w = self.transition_weights(V, th_mid)
        n = self.n
        Phi = np.dot(w[:12], phi_b).reshape(n, n)
        Q = np.dot(w, q_b).reshape(n, n)
        B = np.dot(w[_B_WEIGHTS], b_b).reshape(n, 1)
        return Phi, Q, B

    @property
    def basis(self) -> TransitionBasis:
        """The discrete transition of this state layout as bases in the heading
        (:class:`TransitionBasis`; the EKF's covariance step reads its ``flat`` bases)."""
        return self._basis

    @staticmethod
    def transition_weights(V: float, th_mid: float) -> np.ndarray:
        """The coefficients of :meth:`_rotation_basis` at ``(V, th_mid)``: ``w = (1, s, c,
        s^2, s c, c^2)`` then ``V w``, ``V^2 w`` (18,): ``Phi = w[:12] . phi_b``, ``Q = w .
        q_b``, ``B = w[0, 1, 2, 6, 7, 8] . b_b`` (compiled: ``ekf_kernels.transition_weights``,
        which the EKF's covariance step calls)."""
        return transition_weights(float(V), float(th_mid))

    def _rotation_basis(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pieces of :meth:`_error_discrete` rotated to the global frame, as bases in
        ``(1, s, c, s^2, s c, c^2)`` of the mid-step heading: ``Phi``, ``Q`` and ``B`` are
        one product each of their basis with the coefficients (times powers of ``V``)
        (``TransitionBasis.rotated``: the rotation a gather, the last steps kept)."""
        return self._basis.rotated(dt)

    # -- measurement models: lookups of the kind's sensor module ---------------------------
    def measure(self, sensor: str, x: np.ndarray, **kwargs: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(h(x), H)`` of a measurement kind (its sensor module; ``kwargs`` such as
        ``pulses``, ``interval_s``, ``road_heading_rad`` go to it)."""
        spec = sensors.kind(sensor)
        if spec.measure is None:
            raise ValueError(f'measurement kind {sensor!r} is an input, not a measurement')
        return spec.measure(self, x, **kwargs)

    def phase_after_count(self, x: np.ndarray, distance_m: float, *, pulses: float,
                          interval_s: float) -> tuple[int, np.ndarray, float]:
        """The pulse phase after a count (``sensors.odometer.phase_after_count``)."""
        return phase_after_count(self, x, distance_m, pulses=pulses, interval_s=interval_s)

    def default_R(self, sensor: str) -> np.ndarray:
        """The filter's own measurement covariance of a kind (Table A.3)."""
        spec = sensors.kind(sensor)
        if spec.default_cov is None:
            raise ValueError(f'measurement kind {sensor!r} has no default covariance '
                             '(a map-matched pose carries its own)')
        return spec.default_cov(self)

    def sensors(self) -> tuple[str, ...]:
        """The measurement kinds this state supports for :func:`linearize`."""
        return tuple(k.name for k in sensors.KINDS.values()
                     if k.linearized is not None and k.linearized(self))


# The linearized filter (Section 2.4, 5.3) is :mod:`lvnav_fusion.estimator.linearization`;
# its names stay importable from here.
from lvnav_fusion.estimator.linearization import (  # noqa: E402
    Linearization,
    NominalTrajectory,
    linearize,
)
