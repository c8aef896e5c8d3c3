"""Where every source sits in the batched propagation (Eq. 2.20-2.28): P0 sources as
signed factors, the others as small blocks at their own states; stretches of steps."""

from __future__ import annotations

import math

import numpy as np

from lvnav_fusion.analysis.sensitivity.problem import SensitivityProblem
from lvnav_fusion.analysis.sensitivity.structure import _Steps, _supports


def _signed_factors(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A stack of symmetric matrices (k x d x d) as signed rank-one terms: columns ``L``
    (d x r) and ``to_src`` (r x k, the sign of each column in its own matrix's column), so
    that ``mats[i] = sum_j to_src[j, i] l_j l_j^T``. An off-diagonal split term is not a
    covariance, hence the signs; exact up to the eigendecomposition's rounding."""
    d = mats.shape[-1]
    cols, member = [], []
    for i, M0 in enumerate(mats):
        rows = np.flatnonzero(np.any(M0 != 0, axis=0))
        if not rows.size:
            continue
        lam, U = np.linalg.eigh(M0[np.ix_(rows, rows)])
        keep = np.abs(lam) > 1e-14 * np.abs(lam).max()
        for lam_j, u_j in zip(lam[keep], U[:, keep].T, strict=True):
            col = np.zeros(d)
            col[rows] = u_j * math.sqrt(abs(lam_j))
            cols.append(col)
            member.append((i, math.copysign(1.0, lam_j)))
    L = np.array(cols).reshape(len(cols), d).T.copy()
    to_src = np.zeros((len(cols), mats.shape[0]))
    for c, (i, sign) in enumerate(member):
        to_src[c, i] = sign
    return L, to_src


def _pad_state(a: np.ndarray, rows: bool, cols: bool) -> np.ndarray:
    """Append the dummy (always zero) reference state used to pad supports."""
    shape = list(a.shape)
    shape[-2] += rows
    shape[-1] += cols
    out = np.zeros(shape)
    out[..., :a.shape[-2], :a.shape[-1]] = a
    return out


class _Layout:
    """Where every source sits in the propagation, and the constants of one distinct step.

    - P0 sources ride with the total (n + m) as factors (:func:`_signed_factors`): a P0
      source enters only at k = 0, so ``P_c,k = V_k diag(sign) V_k^T`` with ``V_k+1 =
      Phi_c B_c V_k``, 1-2 columns instead of a matrix.
    - Q, R and Psi sources form a batch of small combined matrices: each keeps only the
      reference states its own error process reaches (:func:`_supports`, padded to a
      common ``b`` with a dummy zero state), plus the filter's m.
    """

    def __init__(self, problem: SensitivityProblem, n: int, m: int) -> None:
        self.n, self.m = n, m
        self.p0 = problem.indices('P0')
        q, r = problem.indices('Q'), problem.indices('R')
        self.order = np.concatenate([q, r, problem.indices('Psi')]).astype(int)
        self.nq, self.nr = q.size, r.size
        supports = _supports(problem, self.order)
        self.b = max((len(x) for x in supports), default=0)
        self.idx = np.full((self.order.size, self.b), n, dtype=int)   # n: the dummy state
        for i, sup in enumerate(supports):
            self.idx[i, :len(sup)] = sup
        self.V, self.p0_to_src = _signed_factors(problem.P_r0)

    def stacks(self, steps: _Steps) -> dict[str, np.ndarray]:
        """The arguments of :func:`kernels.time_loop` that do not depend on the filter's
        gain, one per distinct step (Eq. 2.20-2.28): the reference matrices padded with
        the dummy state, the total's noise, the R sources' signed factors, the Q and Psi
        sources' blocks at their own states: stacked products, and what the steps share (the
        builder's constants, by identity) computed once."""
        b, idx, nq = self.b, self.idx, self.nq
        ext = _pad_state
        memo: dict = {}

        def part(key: tuple, make):
            got = memo.get(key)
            if got is None:
                got = memo[key] = make()
            return got

        def r_factors(R_r):
            L, to_src = _signed_factors(R_r)
            src = np.abs(to_src).argmax(axis=1) + nq if to_src.size else np.zeros(0, int)
            return L, to_src.sum(axis=1), src

        def q_blocks(Q_r):
            return ext(Q_r[:nq], True, True)[np.arange(nq)[:, None, None],
                                             idx[:nq, :, None], idx[:nq, None, :]]

        stack = steps.stack
        U = len(steps.uniq)
        R = [part(('R', id(st.R_r)), lambda st=st: r_factors(st.R_r)) for st in steps.uniq]
        r = max(x[0].shape[1] for x in R)
        L_R = np.zeros((U, R[0][0].shape[0], r))
        r_sign, r_src = np.zeros((U, r)), np.zeros((U, r), np.intp)
        for u, (L, sign, src) in enumerate(R):
            L_R[u, :, :L.shape[1]], r_sign[u, :sign.size], r_src[u, :src.size] = L, sign, src
        B = stack(lambda st: st.B)                                   # (U, m, j)
        BPsiB = np.matmul(np.matmul(B[:, None], stack(lambda st: st.Psi)),
                          B[:, None].transpose(0, 1, 3, 2))          # (U, n_Psi, m, m)
        return {
            'Phi_e': ext(stack(lambda st: st.Phi_r), True, True),
            'BG': ext(np.matmul(B, stack(lambda st: st.Gamma)), False, True),
            'H_r': ext(stack(lambda st: st.H_r), False, True),
            'C_r': ext(stack(lambda st: st.C_r), False, True),
            'Phi_f': stack(lambda st: st.Phi_f), 'C_f': stack(lambda st: st.C_f),
            'Qr': stack(lambda st: part(('Qr', id(st.Q_r)), lambda: st.Q_r.sum(axis=0))),
            'Qf': BPsiB.sum(axis=1),
            'L_R': L_R, 'r_sign': r_sign, 'r_src': r_src,
            'Qq': stack(lambda st: part(('Qq', id(st.Q_r)), lambda: q_blocks(st.Q_r))
                        ).reshape(U, nq, b, b),
            'Qpsi': np.ascontiguousarray(BPsiB),
        }
