"""The navigation extended Kalman filter (Abbott 1997, Chapter 5, run as an EKF).

The estimator has filterpy's shape (public ``x``, ``P``, the last innovation ``y``,
its covariance ``S``, gain ``K``; ``x_prior``/``P_prior``; the residual function is where
the heading wraps) and the textbook steps:

- time update (Eq. 5.3-5.16): ``x = f(x, omega_meas, dt)`` (``FilterModel.propagate``)
  and ``P = Phi P Phi^T + Q`` (Eq. 2.10) with the exact ``Phi``, ``Q`` of
  ``FilterModel.transition``;
- innovation test before the update, the test of :func:`lvnav_fusion.estimator.innovation.gate`
  for every sensor; a rejected measurement leaves the state untouched;
- measurement update (models Eq. 5.26-5.32): ``K = P H^T S^-1`` (Eq. 2.6), ``x = x + K y``
  (Eq. 2.8), and the covariance in Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T``,
  symmetric; an update that would make x or P non-finite is rolled back (reason
  ``'numerical'``).

The arithmetic of each step is one compiled call (:mod:`lvnav_fusion.estimator.ekf_kernels`,
numba; issue 15: ~25 numpy calls of 0.5-1 us each on 11 x 11 matrices were most of a
cycle); this class keeps the state, the lazy covariance and the records.

Why not ``filterpy.kalman.ExtendedKalmanFilter`` itself (the first version used it):
its ``update`` always fuses (the gate needs ``S`` before deciding, so ``S`` was formed
twice), inverts ``S`` with ``scipy.linalg.inv`` and deep-copies ``z`` on every call;
with the prediction it cost about 190 us per predict+update cycle, four times the
budget of the 20,000 cycles/s aim. The mechanics here are the same equations
(filterpy's Joseph form included; a test holds them to filterpy's to 1e-12); filterpy
still supplies the Van Loan discretization (``filter_model``, ``lvnav_sim.processes``).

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
from lvnav_fusion.estimator.ekf_kernels import (
    FUSED,
    GATED,
    SIZE,
    covariance_step,
    gated_update,
)
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import Innovation, chi2_threshold
from lvnav_sim.frames import wrap_angle

__all__ = ['NavigationEKF', 'residual']

_F8 = np.dtype(np.float64)
_LINEAR = np.zeros(0)                            # gated_update's h of a linear kind (H x)
_empty = np.empty
_REASONS = {FUSED: '', GATED: 'gate'}            # anything else: 'numerical'
_new = tuple.__new__                             # a NamedTuple without its __new__'s frame


def _floats(a: Any, ndim: int) -> np.ndarray:
    """``a`` as a C-contiguous float array of at least ``ndim`` (1 or 2) dimensions (the
    kernels' one layout); an array that is one already is returned as it is (no copy)."""
    if type(a) is np.ndarray and a.ndim == ndim and a.dtype == _F8 and a.flags.c_contiguous:
        return a
    a = np.ascontiguousarray(a, dtype=float)
    return np.atleast_1d(a) if ndim == 1 else np.atleast_2d(a)


def residual(sensor: str, z: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``z - h(x)``; residuals of angular kinds (headings) wrapped into [-pi, pi) (the
    rule; ``ekf_kernels.gated_update`` applies it inside the update)."""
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
        self._H: dict[str, tuple[np.ndarray, bool]] = {}   # linear kinds: H, angular
        self._R: dict[str, np.ndarray] = {}
        self._consider: dict[tuple[int, ...], np.ndarray] = {(): np.zeros(0, np.int64)}
        self._threshold: dict[int, float] = {}   # the gate's per dimension
        self._basis = model.basis
        self._nonzeros = model.basis.nonzeros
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
        """An opaque snapshot of the filter state, for :meth:`set_state` (reorder replays,
        one per record); cheap: it does not propagate the covariance and copies nothing,
        as this class replaces ``x`` and ``P`` on every change and never writes them in
        place (so a snapshot's arrays stay as they were)."""
        return (self.x, self._P, self._pending_dt, self._pending_turn, self._pending_x,
                self._pending_noise)

    def set_state(self, state: tuple) -> None:
        """Restore a state saved by :meth:`get_state` (copies: a caller writing ``x`` in
        place afterwards leaves the snapshot as it was)."""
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
        """``P = Phi P Phi^T + Q`` over the pending interval (Eq. 2.10), at the state where
        it began with its mean rate; ``Q``'s gyro term is ``sigma^2(dt) B B^T`` (Eq. 5.22),
        plus the pending extra gyro noise."""
        dt = self._pending_dt
        if self._pending_x is None or dt <= 0.0:
            return
        V, th_mid = self.model.transition_point(self._pending_x, self._pending_turn / dt, dt)
        P = _empty(self._P.shape)
        covariance_step(self._P, V, th_mid, self._basis.flat(dt), self._nonzeros,
                        self._pending_noise / (dt * dt), P)
        self._P = self.P_prior = P
        self.x_prior = self.x                # (no copy: x is replaced, never written in place)
        self._pending_x = None
        self._pending_dt = self._pending_turn = self._pending_noise = 0.0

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
        if not (type(z) is np.ndarray and z.ndim == 1 and z.dtype == _F8
                and z.flags.c_contiguous):         # (_floats' test, without its frame)
            z = _floats(z, 1)
        if R is None:
            R = self._R.get(sensor)
            if R is None:
                R = self._R[sensor] = _floats(self.model.default_R(sensor), 2)
        else:
            R = _floats(R, 2)
        if self._pending_x is not None:
            self._propagate_covariance()
        fixed = self._H.get(sensor)        # linear kinds: H does not depend on x
        if fixed is None:
            H, angular, h = self._jacobian(sensor, measure_kwargs)
        else:
            H, angular, h = fixed
        idx = self._consider.get(consider) if type(consider) is tuple else None
        if idx is None:
            idx = self._consider_index(consider)
        m = z.shape[0]
        threshold = self._threshold.get(m)
        if threshold is None:
            threshold = self._threshold[m] = chi2_threshold(self.gate_probability, m)
        n = self.x.shape[0]
        ysk, xp = _empty((1 + m + n, m)), _empty((n + 1, n))   # y, S, K and x, P: rows
        code, value = gated_update(self.x, self._P, H, R, z, h, angular, threshold, idx,
                                   ysk, xp)
        y, S = ysk[0], ysk[1:m + 1]
        if code == FUSED:
            self.x, self._P, self.y, self.S, self.K = xp[0], xp[1:], y, S, ysk[m + 1:]
        elif code == SIZE:                 # (the kernel checks the sizes before it reads)
            raise ValueError(f'{sensor}: a {m}-vector z needs H {m}x{n} and R {m}x{m}, got '
                             f'H {H.shape}, R {R.shape}')
        rec = _new(Innovation, (sensor, float(stamp), z, R, y, S, value, threshold,
                                code == FUSED, _REASONS.get(code, 'numerical')))
        self.last[sensor] = rec
        return rec

    def _jacobian(self, sensor: str, measure_kwargs: dict[str, Any]
                  ) -> tuple[np.ndarray, bool, np.ndarray]:
        """``(H, angular, h)`` of a kind at the current state (``h`` empty: ``H x``, formed
        in the update); kept for a kind whose ``H`` does not depend on ``x``."""
        spec = sensors.kind(sensor)
        if spec.rows is not None:          # h(x) = H x: the update forms it
            H = _floats(spec.rows(self.model, self.x, **measure_kwargs), 2)
            return H, spec.angular, _LINEAR
        h, H = self.model.measure(sensor, self.x, **measure_kwargs)
        h, H = _floats(h, 1), _floats(H, 2)
        if spec.fixed_jacobian:
            self._H[sensor] = (H, spec.angular, _LINEAR)
        return H, spec.angular, h

    def _consider_index(self, consider: Any) -> np.ndarray:
        """The consider states as the kernel's index array (checked, kept per tuple)."""
        key = tuple(consider)
        idx = self._consider.get(key)
        if idx is None:
            if not all(0 <= i < self.model.n for i in key):
                raise ValueError(f'consider states must be state indices 0..'
                                 f'{self.model.n - 1}, got {key}')
            idx = self._consider[key] = np.array(key, dtype=np.int64)
        return idx
