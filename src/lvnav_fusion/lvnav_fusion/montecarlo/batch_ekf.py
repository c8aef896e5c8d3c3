"""The navigation EKF vectorized over Monte Carlo runs (Abbott 1997, Eq. 5.3-5.16, 5.26-5.32).

:class:`BatchEKF` is :class:`lvnav_fusion.estimator.ekf.NavigationEKF` for ``N`` runs at
once: states ``x`` (N, n), covariances ``P`` (N, n, n), one numpy call per step for all
runs instead of a Python loop over filters. The equations, their order and the lazy
covariance propagation are the single filter's, step for step (a test runs K runs both
ways and compares every estimate to 1e-9):

- time update: the mean at every gyro sample (:func:`propagate`, ``FilterModel.propagate``
  with arrays), the covariance once per interval between updates at the state where the
  interval began with the interval's mean rate (:func:`transition`,
  ``FilterModel.transition``: ``Phi``, ``Q`` one product each of the model's per-dt basis
  with the coefficients of every run);
- gated update: ``S = H P H^T + R`` with the closed forms of the 1x1 and 2x2 innovation
  covariances (the gate's NIS and the gain ``K = P H^T S^-1``), the innovation test per
  run (``innovation.gate``'s rule), Joseph form, symmetrized, a run whose update would be
  non-finite keeps its state (``'numerical'``), consider states' gain rows zeroed per run;
- the odometer pulse phase after a count (``NavigationEKF.substitute``, ``restart_state``)
  for the runs selected.

Runs differ only in their values: the time steps (``dt``) are common, which is what makes
one call serve all of them (:mod:`.batch_fusion` checks the record schedules agree).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from lvnav_fusion.estimator.ekf import NavigationEKF
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.innovation import chi2_threshold
from lvnav_fusion.estimator.state import KINEMATIC_STATES, State
from lvnav_sim.frames import wrap_angle

__all__ = ['BatchEKF', 'BatchUpdate', 'error_means', 'propagate', 'transition']


def propagate(model: FilterModel, x: np.ndarray, omega: np.ndarray, dt: float,
              errors: np.ndarray | None = None) -> np.ndarray:
    """``FilterModel.propagate`` for every row of ``x`` (N, n) with the held rates ``omega``
    (N,): speed and acceleration the Gauss-Markov mean, position the arc of constant turn
    rate ``omega - gyro_bias`` (exact mean distance), error blocks their mean ``Phi x``
    (``errors``: :func:`error_means` of ``dt``, one product for all blocks)."""
    out = x.copy()
    V, a, th = x[:, State.V], x[:, State.A], x[:, State.THETA]
    tau = model.tau_a
    em1 = math.expm1(-dt / tau)
    out[:, State.A] = a * (1.0 + em1)
    out[:, State.V] = V - a * tau * em1
    dist = V * dt + a * tau * (dt + tau * em1)
    half = 0.5 * (omega - x[:, State.GYRO_BIAS]) * dt
    small = np.abs(half) <= 1e-9
    if small.any():                            # sin(half) / half -> its series at 0
        safe = np.where(small, 1.0, half)
        ratio = np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    else:
        ratio = np.sin(half) / half
    chord = dist * ratio
    mid = th + half
    out[:, State.PX] += chord * np.sin(mid)
    out[:, State.PY] += chord * np.cos(mid)
    out[:, State.THETA] = wrap_angle(th + 2.0 * half)
    M = error_means(model, dt) if errors is None else errors
    if M.size:
        k = len(KINEMATIC_STATES)
        out[:, k:] = x[:, k:] @ M.T
    return out


def error_means(model: FilterModel, dt: float) -> np.ndarray:
    """The mean transition of the error states over ``dt`` (after the kinematic ones):
    ``FilterModel.propagate``'s closed forms per block (first-order Gauss-Markov
    ``e^{-dt/tau}``, second-order Gauss-Markov Eq. 5.13-5.14, random walks and constants 1,
    other processes their discretization) as one block-diagonal matrix."""
    k = len(KINEMATIC_STATES)
    M = np.eye(model.n - k)
    for op, i, par in model._mean_ops:         # the model's compiled error-block means
        j = i - k
        if op == 1:                            # first-order Gauss-Markov
            M[j, j] = math.exp(-dt / par)
        elif op == 2:                          # second-order Gauss-Markov
            e = math.exp(-par * dt)
            M[j:j + 2, j:j + 2] = [[e * (1.0 + par * dt), e * dt],
                                   [-e * par * par * dt, e * (1.0 - par * dt)]]
        else:                                  # anything else
            m = par.n_states
            M[j:j + m, j:j + m] = np.asarray(par.discretize(dt)[0])
    return M


def transition(model: FilterModel, x: np.ndarray, omega: np.ndarray,
               dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Q)`` (N, n, n) of ``FilterModel.transition`` for every row of ``x``: the
    model linearized at the mean speed over the step and the mid-step heading, ``Q`` with
    the gyro input noise; one product of the model's basis in ``(1, s, c, s^2, s c, c^2)``
    (times powers of ``V``) with all runs' coefficients."""
    phi_b, q_b, _ = model._rotation_basis(dt)
    a, tau = x[:, State.A], model.tau_a
    V = x[:, State.V] + a * tau * (1.0 + tau * math.expm1(-dt / tau) / dt)
    th_mid = x[:, State.THETA] + 0.5 * (omega - x[:, State.GYRO_BIAS]) * dt
    s, c = np.sin(th_mid), np.cos(th_mid)
    w = np.stack([np.ones_like(s), s, c, s * s, s * c, c * c], axis=1)
    wv = np.concatenate([w, V[:, None] * w], axis=1)
    n, N = model.n, x.shape[0]
    Phi = (wv @ phi_b).reshape(N, n, n)
    Q = (np.concatenate([wv, (V * V)[:, None] * w], axis=1) @ q_b).reshape(N, n, n)
    return Phi, Q


class BatchUpdate(NamedTuple):
    """The outcome of one update of every run: NIS, the gate's threshold, fused or not,
    rejected by the gate (the rest of the not fused: ``'numerical'``), and ``H`` (N, m, n)."""

    nis: np.ndarray
    threshold: float
    accepted: np.ndarray
    gated: np.ndarray
    H: np.ndarray


class BatchEKF:
    """``NavigationEKF`` over ``N`` runs (module docstring); ``x`` (N, n), ``P`` (N, n, n)."""

    def __init__(self, model: FilterModel, x: np.ndarray, P: np.ndarray,
                 gate_probability: float = 0.9999) -> None:
        self.model = model
        self.gate_probability = float(gate_probability)
        self.x = np.array(x, dtype=float)
        self._P = np.array(P, dtype=float)
        self._I = np.eye(model.n)
        self._pending_dt = 0.0
        self._pending_turn = np.zeros(self.x.shape[0])
        self._pending_x: np.ndarray | None = None
        self._means: dict[float, np.ndarray] = {}

    @classmethod
    def stack(cls, filters: Sequence[NavigationEKF]) -> BatchEKF:
        """The runs of single filters (same model, no covariance propagation pending)."""
        if any(f._pending_x is not None for f in filters):
            raise ValueError('a filter has a covariance propagation pending')
        first = filters[0]
        return cls(first.model, np.array([f.x for f in filters]),
                   np.array([f._P for f in filters]), first.gate_probability)

    @property
    def runs(self) -> int:
        """Number of runs ``N``."""
        return self.x.shape[0]

    @property
    def P(self) -> np.ndarray:
        """The covariances (N, n, n), propagated up to the current time."""
        self._propagate_covariance()
        return self._P

    # -- time update ---------------------------------------------------------------------
    def predict(self, omega: np.ndarray, dt: float) -> None:
        """Propagate every run ``dt`` s with its measured heading rate held (rad/s)."""
        if not dt > 0.0:
            return
        if self._pending_x is None:
            self._pending_x = self.x
        self._pending_dt += dt
        self._pending_turn = self._pending_turn + omega * dt
        M = self._means.get(dt)
        if M is None:
            if len(self._means) > 256:
                self._means.clear()
            M = self._means[dt] = error_means(self.model, dt)
        self.x = propagate(self.model, self.x, omega, dt, M)

    def _propagate_covariance(self) -> None:
        dt = self._pending_dt
        if self._pending_x is None or dt <= 0.0:
            return
        Phi, Q = transition(self.model, self._pending_x, self._pending_turn / dt, dt)
        P = Phi @ self._P @ Phi.transpose(0, 2, 1) + Q
        self._P = 0.5 * (P + P.transpose(0, 2, 1))
        self._pending_x = None
        self._pending_dt = 0.0
        self._pending_turn = np.zeros(self.runs)

    # -- measurement update -------------------------------------------------------------
    def update(self, z: np.ndarray, H: np.ndarray, R: np.ndarray, angular: bool = False,
               consider: np.ndarray | None = None,
               consider_states: tuple[int, ...] = ()) -> BatchUpdate:
        """Gate and fuse one measurement ``z`` (N, m) of every run: ``H`` (m, n) common or
        (N, m, n), ``R`` (m, m); ``angular``: the residual is wrapped; ``consider`` (N,)
        bool: the runs whose ``consider_states`` this update must leave unchanged."""
        P = self.P
        x = self.x
        if H.ndim == 2:                                 # the same rows for every run
            y = z - x @ H.T
            PHT = P @ H.T
        else:
            y = z - (H @ x[:, :, None])[:, :, 0]
            PHT = P @ H.transpose(0, 2, 1)
        if angular:
            y = wrap_angle(y)
        S = H @ PHT + R                                 # innovation covariance
        with np.errstate(all='ignore'):
            nis, K, solvable = _gain(y, S, PHT)         # NIS and K = P H^T S^-1
            threshold = chi2_threshold(self.gate_probability, y.shape[1])
            ok = np.isfinite(nis) & (nis <= threshold)
            if consider is not None and consider_states and consider.any():
                rows = np.flatnonzero(consider)
                K[rows[:, None], list(consider_states), :] = 0.0
            x_new = x + (K @ y[:, :, None])[:, :, 0]
            A = self._I - K @ H
            P_new = A @ self._P @ A.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
            P_new = 0.5 * (P_new + P_new.transpose(0, 2, 1))      # Joseph form, symmetric
            finite = np.isfinite(x_new.sum(axis=1) + P_new.sum(axis=(1, 2)))
        accepted = ok & solvable & finite
        x_new[:, State.THETA] = wrap_angle(x_new[:, State.THETA])
        if accepted.all():
            self.x, self._P = x_new, P_new
        else:
            self.x = np.where(accepted[:, None], x_new, x)
            self._P = np.where(accepted[:, None, None], P_new, self._P)
        return BatchUpdate(nis, threshold, accepted, ~ok,
                           H if H.ndim == 3 else np.broadcast_to(H, (self.runs, *H.shape)))

    def substitute(self, i: int, rows: np.ndarray, offsets: np.ndarray,
                   runs: np.ndarray) -> None:
        """``NavigationEKF.substitute`` for the runs selected by ``runs`` (N,) bool: state
        ``i`` becomes ``rows[k] @ x + offsets[k]``, ``P = A P A^T`` with ``A`` the identity
        whose row ``i`` is ``rows[k]``."""
        if not runs.any():
            return
        P = self.P
        A = np.broadcast_to(self._I, P.shape).copy()
        A[:, i, :] = rows
        x = self.x.copy()
        x[:, i] = np.einsum('kn,kn->k', rows, self.x) + offsets
        P_new = A @ P @ A.transpose(0, 2, 1)
        P_new = 0.5 * (P_new + P_new.transpose(0, 2, 1))
        self.x = np.where(runs[:, None], x, self.x)
        self._P = np.where(runs[:, None, None], P_new, P)

    def restart_state(self, i: int, variance: float, runs: np.ndarray) -> None:
        """``NavigationEKF.restart_state`` for the runs selected by ``runs`` (N,) bool:
        state ``i`` a fresh draw of mean 0 and ``variance``, uncorrelated."""
        if not runs.any():
            return
        P = self.P.copy()
        P[runs, i, :] = 0.0
        P[runs, :, i] = 0.0
        P[runs, i, i] = variance
        x = self.x.copy()
        x[runs, i] = 0.0
        self.x, self._P = x, P

    def set_run(self, k: int, x: np.ndarray, P: np.ndarray) -> None:
        """Replace run ``k``'s state and covariance (a position reset)."""
        self._propagate_covariance()
        self.x = self.x.copy()
        self.x[k] = x
        self._P = self._P.copy()
        self._P[k] = P


def _gain(y: np.ndarray, S: np.ndarray, PHT: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(nis, K, solvable)`` for innovations ``y`` (N, m) of covariance ``S`` (N, m, m):
    ``innovation.nis`` and the gain of ``NavigationEKF._fuse``, with the closed forms of
    the 1x1 and 2x2 ``S`` (NIS ``inf`` and ``solvable`` False where ``S`` is not positive
    definite)."""
    m = y.shape[1]
    if m == 1:
        s = S[:, 0, 0]
        nis = np.where(s > 0.0, y[:, 0] * y[:, 0] / s, np.inf)
        return nis, PHT / s[:, None, None], np.ones(len(s), bool)
    if m == 2:
        a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
        det = a * d - b * c
        y0, y1 = y[:, 0], y[:, 1]
        nis = np.where((a > 0.0) & (det > 0.0),
                       (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det, np.inf)
        inv = np.stack([np.stack([d, -b], axis=1), np.stack([-c, a], axis=1)], axis=1)
        return nis, PHT @ (inv / det[:, None, None]), det > 0.0
    raise ValueError(f'batched updates of dimension {m} are not implemented (1 or 2)')
