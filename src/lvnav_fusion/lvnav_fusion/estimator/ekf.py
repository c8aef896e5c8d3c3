"""The navigation extended Kalman filter (Abbott 1997, Chapter 5, run as an EKF).

The estimator has filterpy's shape (public ``x``, ``P``, the last innovation ``y``,
its covariance ``S``, gain ``K``; ``x_prior``/``P_prior``; the residual function is where
the heading wraps) and the textbook steps:

- time update (Eq. 5.3-5.16): ``x = f(x, omega_meas, dt)`` (``FilterModel.propagate``)
  and ``P = Phi P Phi^T + Q`` with the exact ``Phi``, ``Q`` of ``FilterModel.transition``;
- innovation test before the update, one :func:`lvnav_fusion.estimator.innovation.gate` for every
  sensor; a rejected measurement leaves the state untouched;
- measurement update (Eq. 5.26-5.32): ``K = P H^T S^-1``, ``x = x + K y``, and the
  covariance in Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T``, symmetrized;
  an update that would make x or P non-finite is rolled back (reason ``'numerical'``).

Why not ``filterpy.kalman.ExtendedKalmanFilter`` itself (the first version used it):
its ``update`` always fuses (the gate needs ``S`` before deciding, so ``S`` was formed
twice), inverts ``S`` with ``scipy.linalg.inv`` and deep-copies ``z`` on every call;
with the prediction it cost about 190 us per predict+update cycle, four times the
budget of the 20,000 cycles/s aim. The mechanics here are the same equations
(filterpy's Joseph form included); filterpy still supplies the Van Loan discretization
(``filter_model``, ``lvnav_sim.processes``).

Gyro samples come faster than the other sensors: the mean is propagated at every
sample, the covariance lazily, once per interval between updates, linearized at the
state where the interval began with the interval's mean rate (same spectral density of
gyro noise; the difference to stepping P at every sample is second order in the
heading change).

Usage::

    ekf = NavigationEKF(FilterModel.from_config(cfg), x0, P0, gate_probability=0.9999)
    ekf.predict(omega_meas_rad_s, dt_s)
    rec = ekf.update('gps', z_enu_m, R, stamp=t)        # -> Innovation
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import Innovation, chi2_threshold, gate
from lvnav_fusion.estimator.state import State
from lvnav_sim.frames import wrap_angle

__all__ = ['NavigationEKF', 'residual']

_F8 = np.dtype(np.float64)
_THETA = int(State.THETA)


def _floats(a: Any, ndim: int) -> np.ndarray:
    """``a`` as a float array of at least ``ndim`` (1 or 2) dimensions; an array that is
    one already is returned as it is (no copy, as ``np.asarray``)."""
    if type(a) is np.ndarray and a.ndim == ndim and a.dtype == _F8:
        return a
    a = np.asarray(a, dtype=float)
    return np.atleast_1d(a) if ndim == 1 else np.atleast_2d(a)


def residual(sensor: str, z: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``z - h(x)``; residuals of angular kinds (headings) wrapped into [-pi, pi) (the
    one place)."""
    y = np.asarray(z, dtype=float) - np.asarray(h, dtype=float)
    if sensors.kind(sensor).angular:
        y = wrap_angle(y)
    return y


class NavigationEKF:
    """The EKF over a :class:`FilterModel`: predict with the gyro input, gated updates."""

    def __init__(self, model: FilterModel, x0: np.ndarray | None = None,
                 P0: np.ndarray | None = None, gate_probability: float = 0.9999) -> None:
        self.model = model
        chi2_threshold(gate_probability, 1)      # validates the probability
        self.gate_probability = float(gate_probability)
        self._I = np.eye(model.n)
        self._H: dict[str, tuple[np.ndarray, np.ndarray, bool]] = {}   # H, H^T, angular
        self._R: dict[str, np.ndarray] = {}
        self._S_inv = np.empty((2, 2))           # scratch of the 2 x 2 gain (never kept)
        self.reset(x0, P0)

    # -- state --------------------------------------------------------------------------
    def reset(self, x0: np.ndarray | None = None, P0: np.ndarray | None = None) -> None:
        """Start again from ``x0``/``P0`` (defaults: zeros and the model's P(0))."""
        n = self.model.n
        x = np.zeros(n) if x0 is None else np.array(x0, dtype=float).reshape(n)
        P = self.model.initial_covariance() if P0 is None else np.array(P0, dtype=float)
        if P.shape != (n, n) or not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            raise ValueError(f'initial state and covariance must be finite, sizes {n} '
                             f'and {n}x{n}')
        self.x = x
        self._P = 0.5 * (P + P.T)
        self.x_prior, self.P_prior = x.copy(), self._P.copy()
        self.y = np.zeros(0)
        self.S = np.zeros((0, 0))
        self.K = np.zeros((n, 0))
        self.last: dict[str, Innovation] = {}
        self._pending_dt = 0.0                   # covariance not yet propagated over this
        self._pending_turn = 0.0                 # integral of omega over it (rad)
        self._pending_x: np.ndarray | None = None
        self._pending_noise = 0.0                # heading noise beyond the model's (rad^2)

    @property
    def P(self) -> np.ndarray:
        """State covariance (propagated up to the current time)."""
        self._propagate_covariance()
        return self._P

    def std(self, name: str) -> float:
        """Standard deviation of one state."""
        i = self.model.index[name]
        return float(math.sqrt(max(self.P[i, i], 0.0)))

    def get_state(self) -> tuple:
        """An opaque copy of the filter state, for :meth:`set_state` (reorder replays);
        cheap: it does not propagate the covariance."""
        return (self.x.copy(), self._P.copy(), self._pending_dt, self._pending_turn,
                None if self._pending_x is None else self._pending_x.copy(),
                self._pending_noise)

    def set_state(self, state: tuple) -> None:
        """Restore a state saved by :meth:`get_state`."""
        x, P, dt, turn, px, *noise = state      # (a 5-tuple: no extra gyro noise pending)
        noise = noise[0] if noise else 0.0
        self.x, self._P = x.copy(), P.copy()
        self._pending_dt, self._pending_turn, self._pending_noise = dt, turn, noise
        self._pending_x = None if px is None else px.copy()

    def substitute(self, i: int, row: np.ndarray, offset: float) -> None:
        """Replace state ``i`` by ``row @ x + offset`` (a linear function of the state, its
        own old value included): ``x_i = row x + offset``, ``P = A P A^T`` with ``A`` the
        identity whose row ``i`` is ``row``. Exact; the odometer phase after a count."""
        P = self.P
        A = self._I.copy()
        A[i] = row
        x = self.x.copy()
        x[i] = float(row @ self.x) + offset
        P = A @ P @ A.T
        self.x, self._P = x, 0.5 * (P + P.T)

    def restart_state(self, i: int, variance: float) -> None:
        """Make state ``i`` a fresh, independent draw: mean 0, ``variance``, no
        correlation (the odometer phase after a count the filter did not use)."""
        P = self.P.copy()
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = variance
        self.x = self.x.copy()
        self.x[i] = 0.0
        self._P = P

    # -- time update -------------------------------------------------------------------------
    def predict(self, omega_meas: float, dt: float, rate_psd: float | None = None) -> None:
        """Propagate ``dt`` s with the measured heading rate held (rad/s, clockwise +);
        ``rate_psd``: its white noise as a spectral density ((rad/s)^2 s, a message's
        variance times its sample interval) instead of the model's ``sigma_T^2 T``."""
        if not dt > 0.0:
            return
        if not math.isfinite(omega_meas):
            raise ValueError(f'gyro rate must be finite, got {omega_meas!r}')
        if self._pending_x is None:
            self._pending_x = self.x
        self._pending_dt += dt
        self._pending_turn += omega_meas * dt
        if rate_psd is not None:           # heading variance psd dt, the model's sigma_T^2 T dt
            self._pending_noise += (rate_psd - self.model.gyro_sample_variance(dt) * dt) * dt
        self.x = self.model.propagate(self.x, omega_meas, dt)

    def _propagate_covariance(self) -> None:
        dt = self._pending_dt
        if self._pending_x is None or dt <= 0.0:
            return
        omega = self._pending_turn / dt
        if self._pending_noise:            # Q's gyro term is sigma^2(dt) B B^T (Eq. 5.22)
            Phi, Q, B = self.model.transition(self._pending_x, omega, dt)
            Q = Q + (self._pending_noise / (dt * dt)) * (B @ B.T)
        else:
            Phi, Q = self._transition(omega, dt)
        self.P_prior = P = Phi @ self._P @ Phi.T + Q
        self._P = 0.5 * (P + P.T)
        self.x_prior = self.x.copy()
        self._pending_x = None
        self._pending_dt = self._pending_turn = self._pending_noise = 0.0

    def _transition(self, omega: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``FilterModel.transition``'s ``Phi``, ``Q`` (the same products, bit for bit) at
        the pending interval's start, without its ``B``."""
        model, n = self.model, self._I.shape[0]
        phi_b, q_b, _ = model._rotation_basis(dt)
        w = model.transition_weights(*model.transition_point(self._pending_x, omega, dt))
        return np.dot(w[:12], phi_b).reshape(n, n), np.dot(w, q_b).reshape(n, n)

    # -- measurement update -------------------------------------------------------------------
    def update(self, sensor: str, z: np.ndarray | float, R: np.ndarray | None = None,
               stamp: float = 0.0, consider: tuple[int, ...] = (),
               **measure_kwargs: Any) -> Innovation:
        """Gate and (if accepted) fuse one measurement; returns its :class:`Innovation`.

        ``R`` defaults to the filter's own covariance of that kind (Table A.3);
        ``measure_kwargs`` go to :meth:`FilterModel.measure` (``pulses``, ``interval_s``).
        ``consider``: indices of states this update must not change (Schmidt-Kalman
        consider states: their rows of the gain are zero; the Joseph form gives the exact
        covariance for any gain, so their variance and correlations stay right).
        """
        z = _floats(z, 1)
        if R is None:
            R = self._R.get(sensor)
            if R is None:
                R = self._R[sensor] = self.model.default_R(sensor)
        else:
            R = _floats(R, 2)
        if self._pending_x is not None:
            self._propagate_covariance()
        fixed = self._H.get(sensor)        # linear kinds: H does not depend on x
        if fixed is None:
            h, H = self.model.measure(sensor, self.x, **measure_kwargs)
            y = residual(sensor, z, h)
            HT = H.T
            if sensors.kind(sensor).fixed_jacobian:
                self._H[sensor] = (H, HT, sensors.kind(sensor).angular)
        else:
            H, HT, angular = fixed
            y = z - H @ self.x             # residual() without its lookups
            if angular:
                y = wrap_angle(y)
        PHT = self._P @ HT
        S = H @ PHT + R
        value, threshold, ok = gate(y, S, self.gate_probability)
        reason = '' if ok else 'gate'
        if ok:
            reason = self._fuse(y, H, R, PHT, S, consider)
            ok = reason == ''
        rec = Innovation(sensor, float(stamp), z, R, y, S, value, threshold, ok, reason)
        self.last[sensor] = rec
        return rec

    def _fuse(self, y: np.ndarray, H: np.ndarray, R: np.ndarray, PHT: np.ndarray,
              S: np.ndarray, consider: tuple[int, ...] = ()) -> str:
        m = S.shape[0]
        if m == 1:
            K = PHT / S[0, 0]                                   # Kalman gain
        elif m == 2:                                            # S^-1 on Python floats
            (a, b), (c, d) = S.tolist()
            det = a * d - b * c
            if not det > 0.0:
                return 'numerical'
            Si = self._S_inv
            Si[0, 0], Si[0, 1], Si[1, 0], Si[1, 1] = d / det, -b / det, -c / det, a / det
            K = PHT @ Si
        else:
            try:
                K = np.linalg.solve(S, PHT.T).T
            except np.linalg.LinAlgError:
                return 'numerical'
        if consider:                                            # K is a new array here
            K[list(consider), :] = 0.0
        x = self.x + K @ y
        A = self._I - K @ H
        P = A @ self._P @ A.T + K @ R @ K.T                     # Joseph form
        P = 0.5 * (P + P.T)
        if not math.isfinite(x.sum() + P.sum()):                # any NaN/inf in x or P
            return 'numerical'
        x[_THETA] = wrap_angle(x.item(_THETA))
        self.x, self._P, self.y, self.S, self.K = x, P, y, S, K
        return ''
