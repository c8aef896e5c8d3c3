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

import math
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
           'kinematic_discrete', 'kinematic_entries', 'leaf_discrete']

_TERMS = 32          # Taylor terms below x = 1: the last is below 2^32 / 32! ~ 1e-26


class _ExpSums:
    """Functions of the step ``x`` (in time constants), each a sum of terms
    ``c x^p exp(-k x)`` (rows of ``(c, p, k)``, ``k`` in 0..2): evaluated as written for
    ``x >= 1`` and by the Taylor series of the same sum below (exact cancellation of the
    low powers, which the written form loses to rounding for short steps)."""

    def __init__(self, *rows: tuple[tuple[Fraction | int, int, int], ...]) -> None:
        self.rows = tuple(tuple((float(c), p, k) for c, p, k in row) for row in rows)
        coeffs = np.zeros((len(rows), _TERMS))
        for r, row in enumerate(rows):
            for m in range(_TERMS):                  # x^p e^{-kx} = sum (-k)^j x^{p+j} / j!
                coeffs[r, m] = float(sum((Fraction(c) * Fraction((-k) ** (m - p),
                                                                 math.factorial(m - p))
                                          for c, p, k in row if m >= p), Fraction(0)))
        self.coeffs = coeffs

    def __call__(self, x: float) -> list[float]:
        if x < 1.0:
            return (self.coeffs @ x ** _POWERS).tolist()
        e = (1.0, math.exp(-x), math.exp(-2.0 * x))
        return [sum(c * x**p * e[k] for c, p, k in row) for row in self.rows]


_POWERS = np.arange(_TERMS, dtype=float)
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


def leaf_discrete(proc: ErrorProcess, dt: float) -> tuple[list[float], list[float]]:
    """``(Phi, Q)`` of one (not stacked) error process over ``dt``, each row-major as a
    list: random walk (Eq. 3.9, 5.8-5.9) and random constant exactly; first-order
    Gauss-Markov (Eq. 5.10, 5.15-5.16) as Eq. 2.38-2.39, ``Phi = exp(-dt/tau)``, ``Q =
    psd tau / 2 (1 - exp(-2 dt/tau))``; second-order (Eq. 5.13-5.14) ``Phi = e^{-b dt}
    [[1 + b dt, dt], [-b^2 dt, 1 - b dt]]`` and ``Q`` by :data:`_SECOND_ORDER`; any other
    kind by the process's own Van Loan."""
    if isinstance(proc, RandomWalk):
        return [1.0], [proc.psd * dt]
    if isinstance(proc, RandomConstant):
        return [1.0], [0.0]
    if isinstance(proc, FirstOrderGaussMarkov):
        x = -dt / proc.tau_s
        return [math.exp(x)], [-proc.psd * proc.tau_s / 2.0 * math.expm1(2.0 * x)]
    if isinstance(proc, SecondOrderGaussMarkov):
        b = proc.beta_1_s
        eb = math.exp(-b * dt)
        xx, xy, yy = _SECOND_ORDER(b * dt)
        q = proc.psd / b
        q_xy = q / b * xy
        return ([eb * (1.0 + b * dt), eb * dt, eb * (-b * b * dt), eb * (1.0 - b * dt)],
                [q / (b * b) * xx, q_xy, q_xy, q * yy])
    Phi, Q = proc.discretize(dt)
    return np.asarray(Phi).ravel().tolist(), np.asarray(Q).ravel().tolist()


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
