"""Exact discretization of the filter's process model over any ``dt`` (Abbott 1997, Eq. 5.3-5.16).

Every block of Eq. 5.3-5.16 is discretized in closed form: ``Phi = exp(F dt)`` is written
out, and ``Q = int_0^dt phi(u) q phi(u)^T du`` (``phi`` the impulse response of the
driving noise) is an integral of polynomials times ``exp(-k u)``, written once as a sum of
terms ``c x^p exp(-k x)`` of the step in time constants (:class:`_ExpSums`). Those sums
cancel in their low powers for short steps, so below one time constant they are evaluated
as their Taylor series (derived from the same terms, in exact rationals), above it as
written. Both agree with the Van Loan discretization to rounding (the tests compare); a
whole step costs a few microseconds, so jittered real-world stamps cost no more than a
fixed rate. The kinematic block's local (along/cross-track) form depends only on ``dt``
and linearly on ``V``; :mod:`lvnav_fusion.estimator.transition_basis` places and rotates
it by the heading.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from lvnav_sim.processes import (
    ErrorProcess,
    FirstOrderGaussMarkov,
    RandomConstant,
    RandomWalk,
    SecondOrderGaussMarkov,
    StackedProcess,
)

__all__ = ['KINEMATIC_ENTRIES', 'KinematicDiscrete', 'block_leaves', 'discretize_block',
           'kinematic_discrete', 'kinematic_entries', 'leaf_discrete', 'leaf_function']

_TERMS = 32          # Taylor terms below x = 1: the last is below 2^32 / 32! ~ 1e-26
_RANGES = (1e-3, 1e-2, 0.1, 0.3, 1.0)   # ranges of x below 1, each with its own term count
_HORNER_TERMS = 24   # up to this many terms in all, Horner's rule in Python is the faster


class _ExpSums:
    """Functions of the step ``x`` (in time constants), each a sum of terms
    ``c x^p exp(-k x)`` (rows of ``(c, p, k)``, ``k`` in 0..2): evaluated as written for
    ``x >= 1`` and by the Taylor series of the same sum below (exact cancellation of the
    low powers, which the written form loses to rounding for short steps), over as many
    terms as the range of ``x`` needs for the tail to be below 2^-60 of the value
    (:meth:`_terms`): by Horner's rule when they are few, else one matrix product (the
    cheaper in Python)."""

    def __init__(self, *rows: tuple[tuple[Fraction | int, int, int], ...]) -> None:
        self.rows = tuple(tuple((float(c), p, k) for c, p, k in row) for row in rows)
        coeffs = [self._taylor(row) for row in rows]
        self.coeffs = np.array(coeffs)
        lead = [next(m for m, c in enumerate(row) if c != 0.0) for row in coeffs]
        self._series = []                  # per range: [(p0, reversed coeffs)] or (C, powers)
        for top in _RANGES:
            k = [self._terms(row[p0:], top) for p0, row in zip(lead, coeffs, strict=True)]
            if sum(k) <= _HORNER_TERMS:
                self._series.append([(p0, row[p0:p0 + kr][::-1])
                                     for p0, row, kr in zip(lead, coeffs, k, strict=True)])
            else:
                m = max(p0 + kr for p0, kr in zip(lead, k, strict=True))
                self._series.append((self.coeffs[:, :m].copy(), np.arange(m, dtype=float)))

    @staticmethod
    def _taylor(row: tuple[tuple[Fraction | int, int, int], ...]) -> list[float]:
        """Taylor coefficients of ``x^0 .. x^(_TERMS-1)`` of a row, in exact rationals:
        ``x^p e^{-kx} = sum_j (-k)^j x^(p+j) / j!``."""
        return [float(sum((Fraction(c) * Fraction((-k) ** (m - p), math.factorial(m - p))
                           for c, p, k in row if m >= p), Fraction(0)))
                for m in range(_TERMS)]

    @staticmethod
    def _terms(c: list[float], top: float) -> int:
        """Terms of the series ``sum c_j x^j`` whose tail over ``x <= top`` is below
        2^-60 of the smallest value on ``(0, top]``."""
        floor = min(abs(sum(cj * x**j for j, cj in enumerate(c)))
                    for x in top * np.geomspace(1e-6, 1.0, 64))
        for k in range(1, len(c)):
            if sum(abs(cj) * top**j for j, cj in enumerate(c) if j >= k) <= 2.0**-60 * floor:
                return k
        return len(c)

    def __call__(self, x: float) -> list[float]:
        if x < 1.0:
            series = self._series[bisect.bisect_right(_RANGES, x)]
            if type(series) is tuple:
                return (series[0] @ x ** series[1]).tolist()
            out = []
            for p0, rev in series:
                acc = 0.0
                for a in rev:
                    acc = acc * x + a
                out.append(acc * x**p0)
            return out
        e = (1.0, math.exp(-x), math.exp(-2.0 * x))
        return [sum(c * x**p * e[k] for c, p, k in row) for row in self.rows]


_H = Fraction(1, 2)

# The acceleration chain of Eq. 5.5-5.6 in y = u / tau: an impulse on a gives a = e^-y,
# V = tau (1 - e^-y), s = tau^2 (y - 1 + e^-y) (s the along-track distance): s / tau^2 at
# x = dt / tau (Phi's distance per unit acceleration), then the integrals of their
# products over [0, x]: (ss, sV, sa, VV, Va, aa).
_ACCEL = _ExpSums(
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
_SECOND_ORDER = _ExpSums(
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


def kinematic_entries(dt: float, tau_a: float, sqrt_qa: float, sqrt_qb: float,
                      gyro_variance: float) -> list[float]:
    """The non-zero entries of the local kinematic block over ``dt`` s, in the order of
    :data:`KINEMATIC_ENTRIES`, ``Q`` with the gyro input noise ``g B B^T``
    (``g = gyro_variance``, the variance of the rate held over the step, Eq. 5.22).

    Along-track ``s' = dV``, cross-track ``c' = V dtheta``, ``V' = a``, ``a' = -a/tau +
    u_a``, ``theta' = -b + input``, ``b' = u_b`` (Eq. 5.3-5.8 in the along/cross-track
    frame): ``Phi`` and the input column exact expressions, ``Q`` the exact integrals
    (polynomials for the ``u_b`` chain; :data:`_ACCEL` for the ``u_a`` chain, Eq. 5.6
    as Eq. 2.38-2.39 extended to the speed and distance).
    """
    tau = tau_a
    em1 = math.expm1(-dt / tau)
    qa, qb = sqrt_qa * sqrt_qa, sqrt_qb * sqrt_qb
    s_a, ss, sv, sa, vv, va, aa = _ACCEL(dt / tau)
    t2 = tau * tau
    t3 = t2 * tau
    q_ss, q_sv, q_sa = qa * (t3 * t2) * ss, qa * (t2 * t2) * sv, qa * t3 * sa
    q_vv, q_va, q_aa = qa * t3 * vv, qa * t2 * va, qa * tau * aa
    hdt2 = 0.5 * dt * dt                          # b1's cross-track entry
    q_tb = -qb * dt**2 / 2.0
    q1_ct = qb * dt**4 / 8.0 + gyro_variance * (dt * hdt2)
    q1_cb = -qb * dt**3 / 6.0
    return [1.0, 1.0, 1.0, math.exp(-dt / tau), 1.0, 1.0,
            dt, t2 * s_a, -tau * em1, -dt,
            dt, -0.5 * dt * dt,
            q_ss, q_sv, q_sv, q_sa, q_sa, q_vv, q_va, q_va,
            q_aa, qb * dt**3 / 3.0 + gyro_variance * (dt * dt), q_tb, q_tb, qb * dt,
            q1_ct, q1_ct, q1_cb, q1_cb,
            qb * dt**5 / 20.0 + gyro_variance * (hdt2 * hdt2),
            dt, hdt2]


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


def leaf_function(proc: ErrorProcess) -> Callable[[float], tuple[list[float], list[float]]]:
    """``dt -> (Phi, Q)`` of one (not stacked) error process, each row-major as a list:
    random walk (Eq. 3.9, 5.8-5.9) and random constant exactly; first-order Gauss-Markov
    (Eq. 5.10, 5.15-5.16) as Eq. 2.38-2.39, ``Phi = exp(-dt/tau)``, ``Q = psd tau / 2
    (1 - exp(-2 dt/tau))``; second-order (Eq. 5.13-5.14) ``Phi = e^{-b dt} [[1 + b dt,
    dt], [-b^2 dt, 1 - b dt]]`` and ``Q`` by :data:`_SECOND_ORDER`; any other kind by the
    process's own Van Loan. (The kind is looked up once: the EKF calls it every step.)"""
    if isinstance(proc, RandomWalk):
        psd = proc.psd
        return lambda dt: ([1.0], [psd * dt])
    if isinstance(proc, RandomConstant):
        return lambda dt: ([1.0], [0.0])
    if isinstance(proc, FirstOrderGaussMarkov):
        tau, psd = proc.tau_s, proc.psd

        def first_order(dt: float) -> tuple[list[float], list[float]]:
            x = -dt / tau
            return [math.exp(x)], [-psd * tau / 2.0 * math.expm1(2.0 * x)]
        return first_order
    if isinstance(proc, SecondOrderGaussMarkov):
        b, q = proc.beta_1_s, proc.psd / proc.beta_1_s

        def second_order(dt: float) -> tuple[list[float], list[float]]:
            eb = math.exp(-b * dt)
            xx, xy, yy = _SECOND_ORDER(b * dt)
            q_xy = q / b * xy
            return ([eb * (1.0 + b * dt), eb * dt, eb * (-b * b * dt), eb * (1.0 - b * dt)],
                    [q / (b * b) * xx, q_xy, q_xy, q * yy])
        return second_order

    def van_loan(dt: float) -> tuple[list[float], list[float]]:
        Phi, Q = proc.discretize(dt)
        return np.asarray(Phi).ravel().tolist(), np.asarray(Q).ravel().tolist()
    return van_loan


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
