"""Exact discretization of the filter's process model over any ``dt`` (Abbott 1997, Eq. 5.3-5.16).

Every block of Eq. 5.3-5.16 is discretized in closed form: ``Phi = exp(F dt)`` is written
out, and ``Q = int_0^dt phi(u) q phi(u)^T du`` (``phi`` the impulse response of the
driving noise) is an integral of polynomials times ``exp(-k u)``, written once as a sum of
terms ``c x^p exp(-k x)`` of the step in time constants (:func:`_exp_sum_tables`). Those
sums cancel in their low powers for short steps, so below one time constant they are
evaluated as their Taylor series (derived from the same terms, in exact rationals), above
it as written. Both agree with the Van Loan discretization to rounding (the tests
compare). The kinematic block's local (along/cross-track) form depends only on ``dt`` and
linearly on ``V``; :mod:`lvnav_fusion.estimator.transition_basis` places and rotates it by
the heading.

The closed forms are defined once, as compiled kernels (numba, ``ekf_kernels``' style:
plain floats and arrays, the tables built once per layout in Python): jittered real-world
stamps make every step a new one, and the whole of it (:func:`rotated_bases`: the entries
of every block, then the gather of ``transition_basis``) is one call of 2-4 us. The same
kernels run by the interpreter (``NUMBA_DISABLE_JIT=1``) give the same numbers bit for bit
(``test_discretize_compiled.py``): no ``pow``, no reordering by the compiler.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from lvnav_fusion.estimator.ekf_kernels import compiled
from lvnav_sim.processes import (
    ErrorProcess,
    FirstOrderGaussMarkov,
    RandomConstant,
    RandomWalk,
    SecondOrderGaussMarkov,
    StackedProcess,
)

__all__ = ['KINEMATIC_ENTRIES', 'KinematicDiscrete', 'block_leaves', 'discretize_block',
           'kinematic_discrete', 'kinematic_entries', 'kinematic_values', 'leaf_discrete',
           'leaf_function', 'leaf_row', 'leaf_values', 'rotated_bases', 'scatter',
           'step_values', 'warm']

_TERMS = 32          # Taylor terms below x = 1: the last is below 2^32 / 32! ~ 1e-26
_RANGES = (1e-3, 1e-2, 0.1, 0.3, 1.0)   # ranges of x below 1, each with its own term count
_RANGE_TOPS = np.array(_RANGES)


def _taylor(row: tuple[tuple[Fraction | int, int, int], ...]) -> list[float]:
    """Taylor coefficients of ``x^0 .. x^(_TERMS-1)`` of a row, in exact rationals:
    ``x^p e^{-kx} = sum_j (-k)^j x^(p+j) / j!``."""
    return [float(sum((Fraction(c) * Fraction((-k) ** (m - p), math.factorial(m - p))
                       for c, p, k in row if m >= p), Fraction(0)))
            for m in range(_TERMS)]


def _terms(c: list[float], top: float) -> int:
    """Terms of the series ``sum c_j x^j`` whose tail over ``x <= top`` is below
    2^-60 of the smallest value on ``(0, top]``."""
    floor = min(abs(sum(cj * x**j for j, cj in enumerate(c)))
                for x in top * np.geomspace(1e-6, 1.0, 64))
    for k in range(1, len(c)):
        if sum(abs(cj) * top**j for j, cj in enumerate(c) if j >= k) <= 2.0**-60 * floor:
            return k
    return len(c)


def _exp_sum_tables(*rows: tuple[tuple[Fraction | int, int, int], ...]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Functions of the step ``x`` (in time constants), each a sum of terms ``c x^p
    exp(-k x)`` (rows of ``(c, p, k)``, ``k`` in 0..2), as the tables :func:`_exp_sums`
    evaluates: ``written`` (R, W, 3) the terms (padded with zero ones), ``coeffs`` (R,
    _TERMS) the Taylor series of each sum (exact cancellation of the low powers, which
    the written form loses to rounding for short steps), ``series`` (len(_RANGES), R, 2)
    the first non-zero power and the number of terms each range of ``x`` below 1 needs
    for the tail to be below 2^-60 of the value (:func:`_terms`)."""
    written = np.zeros((len(rows), max(map(len, rows)), 3))
    for i, row in enumerate(rows):
        written[i, :len(row)] = [(float(c), p, k) for c, p, k in row]
    coeffs = [_taylor(row) for row in rows]
    lead = [next(m for m, c in enumerate(row) if c != 0.0) for row in coeffs]
    series = np.array([[(p0, _terms(row[p0:], top)) for p0, row in zip(lead, coeffs, strict=True)]
                       for top in _RANGES], dtype=np.int64)
    return written, np.array(coeffs), series


@compiled
def _power(x: float, p: int) -> float:
    """``x^p`` as ``p`` products (cheaper than ``pow``, the same compiled and interpreted)."""
    out = 1.0
    for _ in range(p):
        out *= x
    return out


@compiled
def _exp_sums(x: float, written: np.ndarray, coeffs: np.ndarray, series: np.ndarray,
              out: np.ndarray) -> None:
    """``out[i]`` = sum ``i`` of :func:`_exp_sum_tables`' at ``x``: as written for ``x >=
    1``, below by Horner's rule over the terms of the range of ``x``."""
    if x < 1.0:
        r = 0
        for top in _RANGE_TOPS:                  # bisect_right(_RANGES, x)
            if top <= x:
                r += 1
        for i in range(out.shape[0]):
            p0, k = series[r, i, 0], series[r, i, 1]
            acc = 0.0
            for j in range(p0 + k - 1, p0 - 1, -1):
                acc = acc * x + coeffs[i, j]
            out[i] = acc * _power(x, p0)
        return
    e1, e2 = math.exp(-x), math.exp(-2.0 * x)
    for i in range(out.shape[0]):
        acc = 0.0
        for t in range(written.shape[1]):
            c, p, k = written[i, t, 0], written[i, t, 1], written[i, t, 2]
            acc += c * _power(x, int(p)) * (1.0 if k == 0.0 else (e1 if k == 1.0 else e2))
        out[i] = acc


_H = Fraction(1, 2)

# The acceleration chain of Eq. 5.5-5.6 in y = u / tau: an impulse on a gives a = e^-y,
# V = tau (1 - e^-y), s = tau^2 (y - 1 + e^-y) (s the along-track distance): s / tau^2 at
# x = dt / tau (Phi's distance per unit acceleration), then the integrals of their
# products over [0, x]: (ss, sV, sa, VV, Va, aa).
_ACCEL_W, _ACCEL_C, _ACCEL_S = _exp_sum_tables(
    ((1, 1, 0), (-1, 0, 0), (1, 0, 1)),
    ((Fraction(1, 3), 3, 0), (-1, 2, 0), (1, 1, 0), (_H, 0, 0), (-_H, 0, 2), (-2, 1, 1)),
    ((_H, 2, 0), (-1, 1, 0), (_H, 0, 0), (-1, 0, 1), (1, 1, 1), (_H, 0, 2)),
    ((_H, 0, 0), (-_H, 0, 2), (-1, 1, 1)),
    ((1, 1, 0), (Fraction(-3, 2), 0, 0), (2, 0, 1), (-_H, 0, 2)),
    ((_H, 0, 0), (-1, 0, 1), (_H, 0, 2)),
    ((_H, 0, 0), (-_H, 0, 2)),
)
# The second-order Gauss-Markov process of Eq. 5.13-5.14 (3.34-3.35) in z = beta u: an
# impulse on xi gives lambda = z e^-z / beta, xi = (1 - z) e^-z; integrals over
# [0, x = beta dt] of z^2 e^-2z, (z - z^2) e^-2z, (1 - z)^2 e^-2z.
_SO_W, _SO_C, _SO_S = _exp_sum_tables(
    ((Fraction(1, 4), 0, 0), (-_H, 2, 2), (-_H, 1, 2), (Fraction(-1, 4), 0, 2)),
    ((_H, 2, 2),),
    ((Fraction(1, 4), 0, 0), (Fraction(-1, 4), 0, 2), (_H, 1, 2), (-_H, 2, 2)),
)

#: ``(piece, row, column)`` of each value :func:`kinematic_entries` returns, in the local
#: order (s, c, V, a, theta, b) of the kinematic block: pieces 0-4 are ``P0, P1, Q0, Q1,
#: Q2`` (``Phi = P0 + V P1``, ``Q = Q0 + V Q1 + V^2 Q2``), 5 and 6 the input ``b0, b1``
#: (``B = b0 + V b1``; their column index 0).
KINEMATIC_ENTRIES: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0), (0, 1, 1), (0, 2, 2), (0, 3, 3), (0, 4, 4), (0, 5, 5),
    (0, 0, 2), (0, 0, 3), (0, 2, 3), (0, 4, 5),
    (1, 1, 4), (1, 1, 5),
    (2, 0, 0), (2, 0, 2), (2, 2, 0), (2, 0, 3), (2, 3, 0), (2, 2, 2), (2, 2, 3), (2, 3, 2),
    (2, 3, 3), (2, 4, 4), (2, 4, 5), (2, 5, 4), (2, 5, 5),
    (3, 1, 4), (3, 4, 1), (3, 1, 5), (3, 5, 1),
    (4, 1, 1),
    (5, 4, 0), (6, 1, 0),
)


@compiled
def kinematic_values(dt: float, tau: float, sqrt_qa: float, sqrt_qb: float, g: float,
                     v: np.ndarray) -> None:
    """``v[:32]`` = the non-zero entries of the local kinematic block over ``dt`` s, in the
    order of :data:`KINEMATIC_ENTRIES`, ``Q`` with the gyro input noise ``g B B^T`` (``g``
    the variance of the rate held over the step, Eq. 5.22); ``tau`` the acceleration's
    time constant, ``sqrt_qa``, ``sqrt_qb`` the square roots of the acceleration's and the
    gyro bias's psd.

    Along-track ``s' = dV``, cross-track ``c' = V dtheta``, ``V' = a``, ``a' = -a/tau +
    u_a``, ``theta' = -b + input``, ``b' = u_b`` (Eq. 5.3-5.8 in the along/cross-track
    frame): ``Phi`` and the input column exact expressions, ``Q`` the exact integrals
    (polynomials for the ``u_b`` chain; the ``_ACCEL`` sums for the ``u_a`` chain, Eq.
    5.6 as Eq. 2.38-2.39 extended to the speed and distance).
    """
    em1 = math.expm1(-dt / tau)
    qa, qb = sqrt_qa * sqrt_qa, sqrt_qb * sqrt_qb
    acc = np.empty(7)
    _exp_sums(dt / tau, _ACCEL_W, _ACCEL_C, _ACCEL_S, acc)
    s_a, ss, sv, sa, vv, va, aa = acc[0], acc[1], acc[2], acc[3], acc[4], acc[5], acc[6]
    t2 = tau * tau
    t3 = t2 * tau
    q_sv, q_sa, q_va = qa * (t2 * t2) * sv, qa * t3 * sa, qa * t2 * va
    hdt2 = 0.5 * dt * dt                          # b1's cross-track entry
    dt2 = dt * dt
    dt3, dt4 = dt2 * dt, dt2 * dt2
    q_tb = -qb * dt2 / 2.0
    q1_ct = qb * dt4 / 8.0 + g * (dt * hdt2)
    q1_cb = -qb * dt3 / 6.0
    v[0], v[1], v[2], v[3], v[4], v[5] = 1.0, 1.0, 1.0, math.exp(-dt / tau), 1.0, 1.0
    v[6], v[7], v[8], v[9], v[10], v[11] = dt, t2 * s_a, -tau * em1, -dt, dt, -0.5 * dt * dt
    v[12], v[13], v[14], v[15], v[16] = qa * (t3 * t2) * ss, q_sv, q_sv, q_sa, q_sa
    v[17], v[18], v[19], v[20] = qa * t3 * vv, q_va, q_va, qa * tau * aa
    v[21], v[22], v[23] = qb * dt3 / 3.0 + g * dt2, q_tb, q_tb
    v[24], v[25], v[26], v[27], v[28] = qb * dt, q1_ct, q1_ct, q1_cb, q1_cb
    v[29] = qb * (dt4 * dt) / 20.0 + g * (hdt2 * hdt2)
    v[30], v[31] = dt, hdt2


def kinematic_entries(dt: float, tau_a: float, sqrt_qa: float, sqrt_qb: float,
                      gyro_variance: float) -> list[float]:
    """:func:`kinematic_values` as a list."""
    v = np.empty(len(KINEMATIC_ENTRIES))
    kinematic_values(float(dt), float(tau_a), float(sqrt_qa), float(sqrt_qb),
                     float(gyro_variance), v)
    return v.tolist()


@dataclass(frozen=True)
class KinematicDiscrete:
    """Local-frame (along s, cross c) kinematic block over one dt, split by powers of V.

    Phi_local(V) = P0 + V P1;  Q_local(V) = Q0 + V Q1 + V^2 Q2;  B_local(V) = b0 + V b1.
    """

    P0: np.ndarray
    P1: np.ndarray
    Q0: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    b0: np.ndarray
    b1: np.ndarray


def kinematic_discrete(dt: float, tau_a: float, sqrt_qa: float, sqrt_qb: float,
                       gyro_variance: float = 0.0) -> KinematicDiscrete:
    """:func:`kinematic_entries` as 6x6 matrices and 6-vectors (``Q`` without the gyro
    input noise unless ``gyro_variance`` is given)."""
    out = np.zeros((7, 6, 6))
    for (piece, i, j), v in zip(KINEMATIC_ENTRIES,
                                kinematic_entries(dt, tau_a, sqrt_qa, sqrt_qb, gyro_variance),
                                strict=True):
        out[piece, i, j] = v
    return KinematicDiscrete(*out[:5], out[5, :, 0], out[6, :, 0])


def block_leaves(proc: ErrorProcess, start: int = 0) -> list[tuple[int, ErrorProcess]]:
    """``(first state, process)`` of each process in ``proc`` (a stacked process's parts,
    recursively), what :func:`leaf_discrete` discretizes."""
    if isinstance(proc, StackedProcess):
        return [leaf for sl, part in zip(proc.slices(), proc.parts, strict=True)
                for leaf in block_leaves(part, start + sl.start)]
    return [(start, proc)]


#: :func:`leaf_row`'s kinds: the four with closed forms, and any other (Van Loan).
_WALK, _CONSTANT, _FIRST, _SECOND, OTHER = 0.0, 1.0, 2.0, 3.0, 4.0


def leaf_row(proc: ErrorProcess) -> tuple[float, float, float, float]:
    """``(kind, a, b, states)`` of one (not stacked) error process, a row of the table
    :func:`leaf_values` reads: random walk ``a = psd``; random constant; first-order
    Gauss-Markov ``a = tau, b = psd``; second-order ``a = beta, b = psd / beta``; any
    other kind :data:`OTHER` (left to the caller)."""
    if isinstance(proc, RandomWalk):
        return _WALK, float(proc.psd), 0.0, 1.0
    if isinstance(proc, RandomConstant):
        return _CONSTANT, 0.0, 0.0, 1.0
    if isinstance(proc, FirstOrderGaussMarkov):
        return _FIRST, float(proc.tau_s), float(proc.psd), 1.0
    if isinstance(proc, SecondOrderGaussMarkov):
        return _SECOND, float(proc.beta_1_s), float(proc.psd / proc.beta_1_s), 2.0
    return OTHER, 0.0, 0.0, float(proc.n_states)


@compiled
def leaf_values(dt: float, leaves: np.ndarray, v: np.ndarray, o: int) -> int:
    """``(Phi, Q)`` over ``dt`` of each process of ``leaves`` ((L, 4) :func:`leaf_row`
    rows), row-major one after the other into ``v`` from ``o`` (``2 m^2`` values a
    process of ``m`` states; :data:`OTHER` rows skipped); returns the end. Random walk
    (Eq. 3.9, 5.8-5.9) and random constant exactly; first-order Gauss-Markov (Eq. 5.10,
    5.15-5.16) as Eq. 2.38-2.39, ``Phi = exp(-dt/tau)``, ``Q = psd tau / 2 (1 -
    exp(-2 dt/tau))``; second-order (Eq. 5.13-5.14) ``Phi = e^{-b dt} [[1 + b dt, dt],
    [-b^2 dt, 1 - b dt]]`` and ``Q`` by the ``_SO`` sums."""
    sums = np.empty(3)
    for r in range(leaves.shape[0]):
        kind, a, b, m = leaves[r, 0], leaves[r, 1], leaves[r, 2], int(leaves[r, 3])
        if kind == _WALK:
            v[o], v[o + 1] = 1.0, a * dt
        elif kind == _CONSTANT:
            v[o], v[o + 1] = 1.0, 0.0
        elif kind == _FIRST:
            x = -dt / a
            v[o], v[o + 1] = math.exp(x), -b * a / 2.0 * math.expm1(2.0 * x)
        elif kind == _SECOND:
            eb = math.exp(-a * dt)
            _exp_sums(a * dt, _SO_W, _SO_C, _SO_S, sums)
            q_xy = b / a * sums[1]
            v[o], v[o + 1] = eb * (1.0 + a * dt), eb * dt
            v[o + 2], v[o + 3] = eb * (-a * a * dt), eb * (1.0 - a * dt)
            v[o + 4], v[o + 5], v[o + 6], v[o + 7] = b / (a * a) * sums[0], q_xy, q_xy, b * sums[2]
        o += 2 * m * m
    return o


@compiled
def step_values(dt: float, kin: np.ndarray, leaves: np.ndarray) -> np.ndarray:
    """Every closed-form entry of a layout over ``dt``: :func:`kinematic_values` (``kin =
    (tau_a, sqrt_qa, sqrt_qb, gyro_psd)``, the rate's variance ``gyro_psd / dt``), then
    :func:`leaf_values` of ``leaves`` (zeros where a row is :data:`OTHER`)."""
    size = 32
    for r in range(leaves.shape[0]):
        size += 2 * int(leaves[r, 3]) ** 2
    v = np.zeros(size)
    kinematic_values(dt, kin[0], kin[1], kin[2], kin[3] / dt, v)
    leaf_values(dt, leaves, v, 32)
    return v


@compiled
def scatter(v: np.ndarray, moves: np.ndarray, out: np.ndarray) -> None:
    """``out[t] += sign * v[e]`` for each row ``(t, e, sign)`` of ``moves`` in order, from
    ``out[t] = 0`` (``TransitionBasis``' rotation of the entries; ``out`` zero elsewhere
    already, a buffer of the same layout's earlier step or new zeros)."""
    for r in range(moves.shape[0]):
        out[moves[r, 0]] = 0.0
    for r in range(moves.shape[0]):
        out[moves[r, 0]] += moves[r, 2] * v[moves[r, 1]]


@compiled
def rotated_bases(dt: float, kin: np.ndarray, leaves: np.ndarray, moves: np.ndarray,
                  out: np.ndarray) -> None:
    """:func:`scatter` of :func:`step_values` into ``out``: a new step's bases in one
    call (a layout without :data:`OTHER` rows)."""
    scatter(step_values(dt, kin, leaves), moves, out)


def leaf_function(proc: ErrorProcess) -> Callable[[float], tuple[list[float], list[float]]]:
    """``dt -> (Phi, Q)`` of one (not stacked) error process, each row-major as a list:
    :func:`leaf_values` of its :func:`leaf_row`, any other kind by the process's own Van
    Loan."""
    row = leaf_row(proc)
    if row[0] == OTHER:
        def van_loan(dt: float) -> tuple[list[float], list[float]]:
            Phi, Q = proc.discretize(dt)
            return np.asarray(Phi).ravel().tolist(), np.asarray(Q).ravel().tolist()
        return van_loan
    table, mm = np.array([row]), int(row[3]) ** 2

    def closed_form(dt: float) -> tuple[list[float], list[float]]:
        v = np.empty(2 * mm)
        leaf_values(float(dt), table, v, 0)
        return v[:mm].tolist(), v[mm:].tolist()
    return closed_form


def leaf_discrete(proc: ErrorProcess, dt: float) -> tuple[list[float], list[float]]:
    """``(Phi, Q)`` of one (not stacked) error process over ``dt`` (:func:`leaf_function`)."""
    return leaf_function(proc)(dt)


def discretize_block(proc: ErrorProcess, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(Phi, Q)`` of one error process over ``dt`` (a stacked process block-
    diagonal of its parts', each by :func:`leaf_discrete`)."""
    n = proc.n_states
    Phi, Q = np.zeros((n, n)), np.zeros((n, n))
    for start, leaf in block_leaves(proc):
        m = leaf.n_states
        phi, q = leaf_discrete(leaf, dt)
        Phi[start:start + m, start:start + m] = np.reshape(phi, (m, m))
        Q[start:start + m, start:start + m] = np.reshape(q, (m, m))
    return Phi, Q


def warm() -> None:
    """Compile the kernels (or load them from the disk cache) for the argument types
    ``TransitionBasis`` and the functions above pass (``ekf_kernels.warm`` calls this)."""
    leaves = np.array([leaf_row(SecondOrderGaussMarkov(beta_1_s=0.5, psd=1.0))])
    kin = np.ones(4)
    moves = np.zeros((1, 3), dtype=np.int64)
    kinematic_values(0.1, 1.0, 1.0, 1.0, 0.0, np.empty(len(KINEMATIC_ENTRIES)))
    leaf_values(0.1, leaves, np.empty(8), 0)
    scatter(step_values(0.1, kin, leaves), moves, np.zeros(1))
    rotated_bases(0.1, kin, leaves, moves, np.zeros(1))
