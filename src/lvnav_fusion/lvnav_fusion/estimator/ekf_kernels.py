"""Compiled kernels of the navigation EKF's hot path (numba; issue 15).

Plain functions of arrays and floats, no state: :class:`~lvnav_fusion.estimator.ekf.NavigationEKF`
and :meth:`FilterModel.propagate <lvnav_fusion.estimator.filter_model.FilterModel.propagate>`
call them. What a cycle cost in numpy was ~25 calls of 0.5-1 us on 11 x 11 matrices;
here each step is one call.

- :func:`propagate_mean`: the nonlinear mean over ``dt`` with the gyro rate held
  (Eq. 5.3-5.16): the Gauss-Markov mean of speed and acceleration, the arc of constant
  turn rate, the error blocks' mean ``Phi x``. The same scalar operations in the same
  order as Python floats (no fused multiply-adds), so it equals them bit for bit.
- :func:`covariance_step`: ``P = Phi P Phi^T + Q`` (Eq. 2.10) with ``Phi`` and ``Q`` of
  the model of Eq. 5.3-5.16 assembled from :meth:`FilterModel.transition_at`'s rotation
  bases and :func:`transition_weights` (which ``FilterModel.transition_weights`` calls),
  and an extra gyro-noise term ``c B B^T`` (``B Psi B^T`` of Eq. 2.28, the gyro noise of
  Eq. 5.22) when asked for.
- :func:`gated_update`: residual (headings wrapped), ``S = H P H^T + R``, the NIS gate of
  :func:`lvnav_fusion.estimator.innovation.gate` (Section 3.3.2; its NIS is
  :func:`nis_and_inverse`: 1- and 2-D in closed form, larger by Cholesky), the gain
  ``K = P H^T S^-1`` (Eq. 2.6), ``x + K y`` (Eq. 2.8) and the covariance in Joseph form
  ``(I - K H) P (I - K H)^T + K R K^T`` (Eq. 2.7 written as Eq. 2.29 is), symmetric, the
  non-finite rollback, the heading wrap.

The products are loops, not BLAS: they agree with numpy's to rounding (a test holds them
to 1e-12 relative), not bit for bit. Compiled on first use and cached on disk
(``cache=True``: ``__pycache__`` beside this file, or numba's user-wide cache directory
when that is not writable; without any writable place they compile in every process).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lvnav_fusion.estimator.state import State

__all__ = ['FUSED', 'GATED', 'NUMERICAL', 'SIZE', 'compiled', 'covariance_step', 'gated_update',
           'nis_and_inverse', 'propagate_mean', 'transition_weights', 'wrap']

# Literals, not State lookups: a compiled kernel freezes its globals, and its disk cache
# is invalidated by this file only (checked against State at import).
_PX, _PY, _V, _A, _THETA, _BIAS = 0, 1, 2, 3, 4, 5
assert tuple(map(int, State)) == (_PX, _PY, _V, _A, _THETA, _BIAS)

#: :func:`gated_update`'s outcome codes (``SIZE``: the arrays' sizes do not match).
FUSED, GATED, NUMERICAL, SIZE = 0, 1, 2, 3

_TWO_PI = 2.0 * math.pi


def compiled(fn):
    """``numba.njit(cache=True)``; without a writable cache location (numba finds none at
    decoration) compiled in each process instead."""
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError:
        return numba.njit(fn)


@compiled
def wrap(angle: float) -> float:
    """``lvnav_sim.frames.wrap_angle`` of a float: ``(a + pi) mod 2 pi - pi`` (Python's
    modulo, the result's sign the divisor's)."""
    return (angle + math.pi) % _TWO_PI - math.pi


@compiled
def propagate_mean(x: np.ndarray, omega_meas: float, dt: float, tau_a: float,
                   ops: np.ndarray, out: np.ndarray) -> None:
    """``out`` = the state after ``dt`` s with the gyro rate ``omega_meas`` held (Eq.
    5.3-5.16); ``out`` (n,) the caller's (a returned array costs ~0.5 us to box).

    ``x`` (n,) contiguous; ``tau_a`` the acceleration's time constant (Eq. 5.5-5.6);
    ``ops`` (k, 3) rows ``(kind, index, parameter)`` of the error blocks' means: kind 1 a
    first-order Gauss-Markov state at ``index`` (parameter tau, s), kind 2 a second-order
    one at ``index, index + 1`` (parameter beta, 1/s; Eq. 5.13-5.14); states without a
    row keep their mean (random walks and constants).
    """
    out[:] = x
    V, a, th = x[_V], x[_A], x[_THETA]
    em1 = math.expm1(-dt / tau_a)                # e - 1, accurate for small dt
    out[_A] = a * (1.0 + em1)
    out[_V] = V - a * tau_a * em1
    dist = V * dt + a * tau_a * (dt + tau_a * em1)
    half = 0.5 * (omega_meas - x[_BIAS]) * dt
    if abs(half) > 1e-9:
        chord = dist * (math.sin(half) / half)
    else:
        chord = dist * (1.0 - half * half / 6.0)
    out[_PX] = x[_PX] + chord * math.sin(th + half)
    out[_PY] = x[_PY] + chord * math.cos(th + half)
    out[_THETA] = wrap(th + 2.0 * half)
    for r in range(ops.shape[0]):
        i, par = int(ops[r, 1]), ops[r, 2]
        if ops[r, 0] == 1.0:                     # first-order Gauss-Markov
            out[i] = out[i] * math.exp(-dt / par)
        elif ops[r, 0] == 2.0:                   # second-order Gauss-Markov
            lam, xi = out[i], out[i + 1]
            e = math.exp(-par * dt)
            out[i] = e * ((1.0 + par * dt) * lam + dt * xi)
            out[i + 1] = e * (-par * par * dt * lam + (1.0 - par * dt) * xi)


@compiled
def transition_weights(V: float, th_mid: float) -> np.ndarray:
    """The coefficients of ``FilterModel._rotation_basis`` at the mean speed ``V`` and the
    mid-step heading ``th_mid``: ``w = (1, s, c, s^2, s c, c^2)`` then ``V w``, ``V^2 w``
    (18,), ``s, c = sin, cos(th_mid)`` (:meth:`FilterModel.transition_weights` is this)."""
    s, c = math.sin(th_mid), math.cos(th_mid)
    ss, sc, cc = s * s, s * c, c * c
    V2 = V * V
    w = np.empty(18)
    w[0], w[1], w[2], w[3], w[4], w[5] = 1.0, s, c, ss, sc, cc
    w[6], w[7], w[8], w[9], w[10], w[11] = V, V * s, V * c, V * ss, V * sc, V * cc
    w[12], w[13], w[14], w[15], w[16], w[17] = V2, V2 * s, V2 * c, V2 * ss, V2 * sc, V2 * cc
    return w


@compiled
def covariance_step(P: np.ndarray, V: float, th_mid: float, bases: np.ndarray,
                    nonzeros: np.ndarray, noise: float, out: np.ndarray) -> None:
    """``out = Phi P Phi^T + Q`` over one interval (Eq. 2.10), symmetric (one triangle
    computed, ``Q``'s symmetric part); ``out`` (n, n) the caller's (cheaper than a new
    array returned).

    ``Phi = w[:12] . phi_b``, ``Q = w . q_b`` (+ ``noise B B^T`` with ``B = w[0, 1, 2,
    6, 7, 8] . b_b`` when ``noise`` is not 0: a gyro noise beyond the model's, the ``B Psi
    B^T`` of Eq. 2.28), ``w`` the :func:`transition_weights` at ``(V, th_mid)`` (the
    ``FilterModel.transition_point``) and the bases of ``FilterModel._rotation_basis``:
    :meth:`FilterModel.transition_at`'s products; ``P`` (n, n). ``bases`` is the three
    bases one after the other, flat (``phi_b`` (12, n^2), ``q_b`` (18, n^2), ``b_b``
    (6, n): ``TransitionBasis.flat``), ``nonzeros`` the ascending flat indices of its
    entries that can be non-zero (``TransitionBasis.nonzeros``: ~70 of ~4,400 at n = 12;
    every other entry is zero): the sums add the same terms in the same order as the
    dense products, without the exact zeros (and without reading ~35 kB of them).
    """
    w = transition_weights(V, th_mid)
    n = P.shape[0]
    nn = n * n
    e1, e2 = 12 * nn, 30 * nn                    # where q_b and b_b begin
    phi = np.zeros(nn)
    q = np.zeros(nn)
    B = np.zeros(n)
    for r in range(nonzeros.shape[0]):
        t = nonzeros[r]
        if t < e1:
            phi[t % nn] += w[t // nn] * bases[t]
        elif t < e2:
            q[(t - e1) % nn] += w[(t - e1) // nn] * bases[t]
        elif noise != 0.0:                       # B's weights: w[0, 1, 2, 6, 7, 8]
            k = (t - e2) // n
            B[(t - e2) % n] += w[k if k < 3 else k + 3] * bases[t]
    Phi = phi.reshape((n, n))
    Q = q.reshape((n, n))
    if noise != 0.0:
        for i in range(n):
            for j in range(n):
                Q[i, j] += noise * (B[i] * B[j])
    T = _times(Phi, P)
    for i in range(n):                           # (Phi P) Phi^T + Q, one triangle
        for j in range(i, n):
            s = 0.0
            for k in range(n):
                f = Phi[j, k]
                if f != 0.0:
                    s += T[i, k] * f
            out[i, j] = out[j, i] = s + 0.5 * (Q[i, j] + Q[j, i])


@compiled
def nis_and_inverse(y: np.ndarray, S: np.ndarray) -> tuple[float, np.ndarray]:
    """``(y^T S^-1 y, S^-1)``, the normalized innovation squared of the gate (Section
    3.3.2; ``innovation.nis`` is this); ``(inf, -)`` when ``S`` (m, m) is not positive
    definite. 1- and 2-D in closed form, larger by Cholesky."""
    m = y.shape[0]
    Si = np.zeros((m, m))
    if m == 1:
        s = S[0, 0]
        if not s > 0.0:
            return np.inf, Si
        Si[0, 0] = 1.0 / s
        return y[0] * y[0] / s, Si
    if m == 2:
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        if not (a > 0.0 and det > 0.0):
            return np.inf, Si
        Si[0, 0], Si[0, 1], Si[1, 0], Si[1, 1] = d / det, -b / det, -c / det, a / det
        y0, y1 = y[0], y[1]
        return (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det, Si
    L = np.zeros((m, m))                         # S = L L^T
    for j in range(m):
        s = S[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return np.inf, Si
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, m):
            s = S[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    Li = np.zeros((m, m))                        # L^-1 (lower), then S^-1 = L^-T L^-1
    for c in range(m):
        for i in range(c, m):
            s = 1.0 if i == c else 0.0
            for k in range(c, i):
                s -= L[i, k] * Li[k, c]
            Li[i, c] = s / L[i, i]
    value = 0.0
    for i in range(m):
        s = 0.0
        for k in range(i + 1):
            s += Li[i, k] * y[k]
        value += s * s
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(max(i, j), m):
                s += Li[k, i] * Li[k, j]
            Si[i, j] = s
    return value, Si


@compiled
def gated_update(x: np.ndarray, P: np.ndarray, H: np.ndarray, R: np.ndarray,
                 z: np.ndarray, h: np.ndarray, angular: bool, threshold: float,
                 consider: np.ndarray, ysk: np.ndarray, xp: np.ndarray) -> tuple[int, float]:
    """One gated measurement update: ``(code, nis)``, the arrays written into the rows of
    ``ysk`` (1 + m + n, m): ``y`` (row 0), ``S`` (rows 1..m), ``K`` (the last n), and of
    ``xp`` (n + 1, n): ``x_new`` (row 0), ``P_new`` (the last n) (the caller's: a compiled
    function returning five new arrays costs more than the update itself, and two
    arguments type-check faster than five).

    ``y = z - h`` (``h`` = ``h(x)``; an empty ``h`` means a linear kind, ``h = H x``),
    wrapped into [-pi, pi) when ``angular``; ``S = H P H^T + R``; the gate (Section
    3.3.2): fused only if ``nis <= threshold`` and finite (``code`` :data:`GATED`
    otherwise: ``K``, ``x_new``, ``P_new`` not written). Fused: ``K = P H^T S^-1``
    (Eq. 2.6) with the rows in ``consider`` (int indices) zero (Schmidt-Kalman consider
    states), ``x + K y`` (Eq. 2.8, its heading wrapped), the Joseph form ``(I - K H) P
    (I - K H)^T + K R K^T`` (Eq. 2.29's form of Eq. 2.7), one triangle computed;
    :data:`NUMERICAL` if the new ``x`` or ``P`` is not finite (``x_new``, ``P_new`` then
    hold them: the caller keeps its own); :data:`SIZE` (nothing read or written) unless
    ``H`` is (m, n), ``R`` (m, m), ``h`` (m,) or empty, ``P`` (n, n) and the outputs
    theirs, ``m, n`` the sizes of ``z`` and ``x``.
    """
    n, m = x.shape[0], z.shape[0]
    if not (H.shape[0] == m and H.shape[1] == n and R.shape[0] == m and R.shape[1] == m
            and (h.shape[0] == 0 or h.shape[0] == m) and P.shape[0] == n
            and P.shape[1] == n and ysk.shape[0] == 1 + m + n and ysk.shape[1] == m
            and xp.shape[0] == n + 1 and xp.shape[1] == n):
        return SIZE, math.nan
    y, S, K = ysk[0], ysk[1:m + 1], ysk[m + 1:]
    x_new, P_new = xp[0], xp[1:]
    _residual(x, H, z, h, angular, y)
    PHT = _times_HT(P, H)
    for r in range(m):                           # H P H^T + R
        for c in range(m):
            s = R[r, c]
            for k in range(n):
                if H[r, k] != 0.0:
                    s += H[r, k] * PHT[k, c]
            S[r, c] = s
    value, Si = nis_and_inverse(y, S)
    if not (value <= threshold and math.isfinite(value)):
        return GATED, value
    for i in range(n):                           # Kalman gain P H^T S^-1
        for c in range(m):
            s = 0.0
            for r in range(m):
                s += PHT[i, r] * Si[r, c]
            K[i, c] = s
    for i in consider:
        K[i, :] = 0.0
    for i in range(n):
        s = x[i]
        for r in range(m):
            s += K[i, r] * y[r]
        x_new[i] = s
    _joseph(P, H, R, K, P_new)
    for i in range(n):                           # finite (loops: no temporary arrays)
        if not math.isfinite(x_new[i]):
            return NUMERICAL, value
        for j in range(n):
            if not math.isfinite(P_new[i, j]):
                return NUMERICAL, value
    x_new[_THETA] = wrap(x_new[_THETA])
    return FUSED, value


@compiled
def _residual(x: np.ndarray, H: np.ndarray, z: np.ndarray, h: np.ndarray, angular: bool,
              y: np.ndarray) -> None:
    """``y = z - h`` (an empty ``h``: ``H x``), wrapped into [-pi, pi) if ``angular``."""
    for r in range(z.shape[0]):
        if h.shape[0] == 0:
            s = 0.0
            for k in range(x.shape[0]):
                if H[r, k] != 0.0:
                    s += H[r, k] * x[k]
            y[r] = z[r] - s
        else:
            y[r] = z[r] - h[r]
        if angular:
            y[r] = wrap(y[r])


@compiled
def _times(A: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``A M``, skipping ``A``'s zeros (``Phi``, ``H``: sparse)."""
    out = np.zeros((A.shape[0], M.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            f = A[i, k]
            if f != 0.0:
                for j in range(M.shape[1]):
                    out[i, j] += f * M[k, j]
    return out


@compiled
def _times_HT(M: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``M H^T`` (n, m), skipping ``H``'s zeros."""
    n, m = M.shape[0], H.shape[0]
    out = np.zeros((n, m))
    for r in range(m):
        for k in range(H.shape[1]):
            f = H[r, k]
            if f != 0.0:
                for i in range(n):
                    out[i, r] += M[i, k] * f
    return out


@compiled
def _joseph(P: np.ndarray, H: np.ndarray, R: np.ndarray, K: np.ndarray,
            out: np.ndarray) -> None:
    """``out = (I - K H) P (I - K H)^T + K R K^T`` (Eq. 2.29's form of Eq. 2.7), one
    triangle computed, the products distributed over ``I - K H`` (m << n, H sparse):
    ``A P = P - K (H P)``, ``(A P) A^T = A P - (A P H^T) K^T``; ``R``'s symmetric part."""
    n, m = P.shape[0], H.shape[0]
    HP = _times(H, P)
    AP = P.copy()
    for i in range(n):
        for r in range(m):
            f = K[i, r]
            if f != 0.0:
                for j in range(n):
                    AP[i, j] -= f * HP[r, j]
    APHT = _times_HT(AP, H)
    KR = np.zeros((n, m))
    for i in range(n):
        for c in range(m):
            for r in range(m):
                KR[i, c] += K[i, r] * (0.5 * (R[r, c] + R[c, r]))
    for i in range(n):
        for j in range(i, n):
            s = AP[i, j]
            for r in range(m):
                s += (KR[i, r] - APHT[i, r]) * K[j, r]
            out[i, j] = out[j, i] = s


def warm() -> None:
    """Compile every kernel (or load it from the disk cache) for the argument types the
    filter passes, and ``discretize.warm``'s: ``make setup`` runs this once, so that the
    first processes of a fresh clone (two test workers, a node's first message) load
    instead of compiling."""
    n = 6
    x, P, none = np.zeros(n), np.eye(n), np.zeros(0)
    propagate_mean(x, 0.0, 0.1, 1.0, np.zeros((0, 3)), np.empty(n))
    transition_weights(1.0, 0.0)                 # FilterModel.transition_weights' entry
    nis_and_inverse(np.zeros(1), np.eye(1))      # innovation.nis' entry
    covariance_step(P, 1.0, 0.0, np.zeros(30 * n * n + 6 * n), np.zeros(0, np.int64), 0.0,
                    np.empty((n, n)))
    gated_update(x, P, np.eye(1, n), np.eye(1), np.zeros(1), none, False, math.inf,
                 np.zeros(0, np.int64), np.empty((2 + n, 1)), np.empty((n + 1, n)))
    from lvnav_fusion.estimator import discretize  # (it imports this module: here, not above)
    discretize.warm()                            # a new step's discretization
