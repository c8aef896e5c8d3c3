"""The filter's discrete transition over any ``dt`` as bases in the heading (Abbott 1997,
Eq. 5.3-5.16 discretized; the ``Phi_f,k``, ``Q_f,k``, ``B_k`` of Eq. 2.49 and 2.10).

:class:`TransitionBasis` holds one state layout (the kinematic block, then the error
blocks) and gives, for a step ``dt``:

- :meth:`~TransitionBasis.local`: the full-size local-frame pieces ``Phi = P0 + V P1``,
  ``Q = Q0 + V Q1 + V^2 Q2`` (gyro input noise included), ``B = b0 + V b1``, placed by
  one scatter of the closed-form entries (:mod:`lvnav_fusion.estimator.discretize`);
- :meth:`~TransitionBasis.rotated`: those pieces rotated to the global frame as bases in
  ``(1, s, c, s^2, s c, c^2)`` of the mid-step heading (what
  ``FilterModel._rotation_basis`` returns and ``ekf_kernels.covariance_step`` reads).

The rotation is ``T~ = D + s E1 + c E2`` (``D`` the identity without the position block,
``E1 = diag(1, -1)``, ``E2 = [[0, 1], [1, 0]]`` on it), so ``T~ M T~ = D M D + s (E1 M D
+ D M E1) + c (E2 M D + D M E2) + s^2 E1 M E1 + s c (E1 M E2 + E2 M E1) + c^2 E2 M E2``.
Each of ``D``, ``E1``, ``E2`` has at most one non-zero (+-1) per row, so ``(A M B)[i, j]
= a_i b_j M[sigma_A(i), sigma_B(j)]``: every term is a gather of ``M`` with signs
(:func:`rotation_gather`), the same numbers as the matrix products (which add only exact
zeros) without their ``n^3`` work. A step not seen yet is one compiled call (the closed
forms and the gather: ``discretize.rotated_bases``, a few microseconds); the last
:data:`CACHE_SIZE` steps are kept.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from lvnav_fusion.estimator.discretize import (
    KINEMATIC_ENTRIES,
    OTHER,
    block_leaves,
    leaf_function,
    leaf_row,
    rotated_bases,
    scatter,
    step_values,
)
from lvnav_fusion.estimator.state import State
from lvnav_sim.processes import ErrorProcess

__all__ = ['CACHE_SIZE', 'TransitionBasis', 'rotation_gather']

#: Steps whose bases are kept (a fixed rate needs one; jittered stamps never repeat). Few:
#: a new step costs a few microseconds, and the covariance step reads ~30 kB of bases
#: faster from eight arrays written over in turn (in the processor's cache) than from 128.
CACHE_SIZE = 8
_PIECES = 5                          # P0, P1, Q0, Q1, Q2
_P0, _Q0 = 0, 2
_POS = (int(State.PX), int(State.PY))


def _side(kind: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma, a)`` of ``D``, ``E1`` or ``E2`` (n x n): row ``i`` holds ``a[i]`` in
    column ``sigma[i]`` (all three are symmetric, so the same on the right)."""
    sigma, a = np.arange(n), np.zeros(n)
    p, q = _POS
    if kind == 'D':
        a[:] = 1.0
        a[[p, q]] = 0.0
    elif kind == 'E1':
        a[p], a[q] = 1.0, -1.0
    else:                                                  # E2: the swap
        sigma[p], sigma[q] = q, p
        a[p] = a[q] = 1.0
    return sigma, a


#: The six terms of ``T~ M T~`` (module docstring), each one or two products ``A M B``.
_TERMS = ((('D', 'D'),), (('E1', 'D'), ('D', 'E1')), (('E2', 'D'), ('D', 'E2')),
          (('E1', 'E1'),), (('E1', 'E2'), ('E2', 'E1')), (('E2', 'E2'),))


def rotation_gather(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray, np.ndarray]:
    """Flat gather indices and signs of the six terms: term ``k`` of ``M`` (n x n) is
    ``(S1[k] * M.flat[G1[k]] + S2[k] * M.flat[G2[k]])`` (``G``, ``S``: (6, n^2); the
    second product zero where a term has one), and of ``D b``, ``E1 b``, ``E2 b`` of a
    vector: ``Sb * b[Gb]`` ((3, n))."""
    G, S = np.zeros((2, 6, n * n), dtype=np.intp), np.zeros((2, 6, n * n))
    for k, products in enumerate(_TERMS):
        for r, (left, right) in enumerate(products):
            (sl, al), (sr, ar) = _side(left, n), _side(right, n)
            G[r, k] = (sl[:, None] * n + sr[None, :]).ravel()
            S[r, k] = (al[:, None] * ar[None, :]).ravel()
    sides = [_side(kind, n) for kind in ('D', 'E1', 'E2')]
    Gb = np.array([sigma for sigma, _ in sides])
    Sb = np.array([a for _, a in sides])
    return G[0], S[0], G[1], S[1], Gb, Sb


def _unheld(bases: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
    """Whether nothing but the caller's one name holds ``bases``, its arrays or any view
    of their memory (CPython reference counts: the tuple's, that name, this parameter and
    ``getrefcount``'s argument; an array's, the tuple and the argument; the buffer's, the
    three arrays (every view's ``base``) and the argument)."""
    return (sys.getrefcount(bases) == 3 and sys.getrefcount(bases[0])
            == sys.getrefcount(bases[1]) == sys.getrefcount(bases[2]) == 2
            and sys.getrefcount(bases[0].base) == 4)


class TransitionBasis:
    """The discrete transition of one state layout (module docstring).

    ``n`` states; the kinematic block (``KINEMATIC_STATES``) first, its acceleration
    (time constant ``tau_a`` s, ``sqrt_qa`` the square root of its psd) and gyro-bias
    (``sqrt_qb``) noise; ``blocks`` the error processes and their state slices;
    ``gyro_psd`` the gyro white noise as ``sigma^2 T`` ((rad/s)^2 s: a rate held ``dt`` s
    has variance ``gyro_psd / dt``).
    """

    def __init__(self, n: int, tau_a: float, sqrt_qa: float, sqrt_qb: float,
                 gyro_psd: float, blocks: Sequence[tuple[slice, ErrorProcess]]) -> None:
        self.n = n
        leaves = [leaf for sl, proc in blocks for leaf in block_leaves(proc, sl.start)]
        self._kin = np.array([tau_a, sqrt_qa, sqrt_qb, gyro_psd], dtype=float)
        self._leaves = np.array([leaf_row(proc) for _, proc in leaves],
                                dtype=float).reshape(-1, 4)
        nn = n * n
        # where each value of _values goes in the local vector: (P0, P1, Q0, Q1, Q2, b0, b1)
        pos = [piece * nn + i * n + j if piece < _PIECES else _PIECES * nn + (piece - _PIECES)
               * n + i for piece, i, j in KINEMATIC_ENTRIES]
        other = []                                     # kinds without a closed form
        for start, leaf in leaves:                        # Phi into P0, then Q into Q0
            m = leaf.n_states
            if leaf_row(leaf)[0] == OTHER:
                other.append((len(pos), m * m, leaf_function(leaf)))
            block = [(start + i) * n + start + j for i in range(m) for j in range(m)]
            pos += [_P0 * nn + f for f in block] + [_Q0 * nn + f for f in block]
        self._other = tuple(other)
        self._pos = np.array(pos, dtype=np.intp)
        self._gather = rotation_gather(n)
        self._moves = self._sparse_moves()
        #: the entries of :meth:`flat` that can be non-zero, ascending (``covariance_step``
        #: sums those only; every other entry of every step's bases is zero)
        self.nonzeros = np.unique(self._moves[:, 0])
        self._ends = (12 * nn, 30 * nn, 30 * nn + 6 * n)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _values(self, dt: float) -> np.ndarray:
        """The closed-form entries over ``dt``, in the order of ``_pos``
        (``discretize.step_values``, the kinds without a closed form by their Van Loan)."""
        v = step_values(float(dt), self._kin, self._leaves)
        for o, mm, fn in self._other:
            phi, q = fn(dt)
            v[o:o + mm], v[o + mm:o + 2 * mm] = phi, q
        return v

    def local(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(M, b)``: the pieces ``P0, P1, Q0, Q1, Q2`` (5, n, n) and ``b0, b1`` (2, n)
        over ``dt`` s in the local frame (along/cross-track position)."""
        n = self.n
        out = np.zeros(_PIECES * n * n + 2 * n)
        out[self._pos] = self._values(dt)
        return out[:-2 * n].reshape(_PIECES, n, n), out[-2 * n:].reshape(2, n)

    def _sparse_moves(self) -> np.ndarray:
        """:meth:`rotate` applied to the entries' numbers instead of their values: rows
        ``(target, entry, sign)`` of every non-zero its first product (``b``'s with it),
        then its second, moves, so that the bases (``phi_b, q_b, b_b`` one after the
        other) are ``out[target] += sign * values[entry]`` in that order from zeros
        (``discretize.scatter``): the same numbers as :meth:`rotate`, without moving the
        zeros."""
        n, nn = self.n, self.n * self.n
        G1, S1, G2, S2, Gb, Sb = self._gather
        ids = np.zeros(_PIECES * nn + 2 * n, dtype=np.intp)
        ids[self._pos] = np.arange(1, self._pos.size + 1)
        M, b = ids[:-2 * n].reshape(_PIECES, nn), ids[-2 * n:].reshape(2, n)
        moves = []
        for parts in (((M[:, G1], S1), (b[:, Gb], Sb)), ((M[:, G2], S2),)):
            got = np.concatenate([g.reshape(-1) for g, _ in parts])
            sign = np.concatenate([np.broadcast_to(s, g.shape).reshape(-1) for g, s in parts])
            target = np.flatnonzero((got > 0) & (sign != 0.0))
            moves.append(np.column_stack([target, got[target] - 1, sign[target]]))
        return np.ascontiguousarray(np.concatenate(moves), dtype=np.int64)

    def rotated(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(phi_b (12, n^2), q_b (18, n^2), b_b (6, n))``: :meth:`local` rotated by the
        heading as bases in ``(1, s, c, s^2, s c, c^2)`` (times ``1, V, V^2``), kept for
        the last :data:`CACHE_SIZE` steps (equal to :meth:`rotate` of :meth:`local`).

        A new step is one compiled call (``discretize.rotated_bases``), written into the
        arrays of the oldest step kept when nothing else holds them (only its non-zeros
        rewritten: the arrays stay in the processor's cache, where ~30 kB of new zeros
        a step, read back by the covariance step, cost more than the discretization)."""
        cache = self._cache
        hit = cache.get(dt)
        if hit is None:
            hit = self._oldest() if len(cache) >= CACHE_SIZE else None
            if hit is None:
                out = np.zeros(self._ends[2])
                e1, e2, _ = self._ends
                hit = (out[:e1].reshape(12, -1), out[e1:e2].reshape(18, -1),
                       out[e2:].reshape(6, -1))
            if self._other:
                scatter(self._values(dt), self._moves, hit[0].base)
            else:
                rotated_bases(float(dt), self._kin, self._leaves, self._moves, hit[0].base)
            cache[dt] = hit
        return hit

    def flat(self, dt: float) -> np.ndarray:
        """The bases of :meth:`rotated` one after the other, one flat array (what
        ``ekf_kernels.covariance_step`` reads, with :attr:`nonzeros`): the array the three
        are views of. A copied basis (``copy.deepcopy``, a pickle to another process)
        holds three separate arrays instead: they are joined once, kept as views."""
        hit = self.rotated(dt)
        flat = hit[0].base
        if type(flat) is not np.ndarray or flat.shape != (self._ends[2],):
            flat = np.concatenate([a.reshape(-1) for a in hit])
            e1, e2, _ = self._ends
            self._cache[dt] = (flat[:e1].reshape(12, -1), flat[e1:e2].reshape(18, -1),
                               flat[e2:].reshape(6, -1))
        return flat

    def _oldest(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The oldest step's bases, dropped from the cache: to be written over, unless
        something else still holds them (then None)."""
        old = self._cache.pop(next(iter(self._cache)))
        return old if _unheld(old) else None

    def rotate(self, M: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bases of :meth:`rotated` from local pieces ``M`` (5, n, n), ``b`` (2, n)."""
        n = self.n
        G1, S1, G2, S2, Gb, Sb = self._gather
        flat = M.reshape(_PIECES, n * n)
        terms = flat[:, G1] * S1 + flat[:, G2] * S2         # (5, 6, n^2)
        b_b = (b[:, Gb] * Sb).reshape(6, n)
        return terms[:2].reshape(12, n * n), terms[2:].reshape(18, n * n), b_b
