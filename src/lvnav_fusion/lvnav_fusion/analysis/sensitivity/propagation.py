"""The batched sensitivity analysis: every source at once plus their total
(Eq. 2.27-2.30), and the mean of the linearized-filter terms (Eq. 2.74-2.75)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lvnav_fusion.analysis.sensitivity.filter_pass import _filter_own, _filter_pass
from lvnav_fusion.analysis.sensitivity.layout import _chunks, _Layout
from lvnav_fusion.analysis.sensitivity.problem import BudgetResult, SensitivityProblem, _check
from lvnav_fusion.analysis.sensitivity.structure import _CHUNK, _pruned, _Steps


def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a stack ``a`` (C x i x j) and one ``b`` (j x k, as one product) or a
    stack of them (C x j x k)."""
    if b.ndim == 2:
        return (a.reshape(-1, a.shape[-1]) @ b).reshape(*a.shape[:-1], b.shape[-1])
    return np.matmul(a, b)


def _per_step(x: np.ndarray, C: int, single: bool) -> np.ndarray:
    """A constant as a writable stack of C copies (or the stacked constants themselves)."""
    return np.repeat(x[None], C, axis=0) if single else x.copy()


class _Work:
    """The buffers of one chunk of the propagation (``L`` steps), and the time loop."""

    def __init__(self, problem: SensitivityProblem, lay: _Layout, L: int, s: int) -> None:
        n, m = lay.n, lay.m
        N, SB, Nb, R0 = n + m, lay.order.size, lay.b + m, lay.V.shape[1]
        self.Ab = np.zeros((L, SB, Nb + s, Nb))       # [A; G] of each source's block, per step
        self.At = np.zeros((L, N + s, N))             # [A; G] of the total
        self.Pb = np.empty((L + 1, SB, Nb, Nb))       # P^- of the batch
        self.Hb = np.empty((L, SB, Nb + s, Nb + s))   # [A; G] P^- [A; G]^T
        self.TV = np.zeros((L + 1, N + s, N + R0))    # [P^- of the total | P0 factors; G P, G V]
        self.Ht = np.empty((L, N + s, N + s))
        self.T1 = np.empty((SB, Nb + s, Nb))
        self.Pb[0] = 0.0
        self.TV[0, :n, :n] = problem.P_r0.sum(axis=0)
        self.TV[0, :n, N:] = lay.V                    # the filter part of a P0 factor starts at 0
        self.AbT, self.AtT = self.Ab.transpose(0, 1, 3, 2), self.At.transpose(0, 2, 1)
        self.N, self.Nb = N, Nb

    def steps(self, C: int, Qb: np.ndarray, Qt: np.ndarray) -> None:
        """Eq. 2.29 then 2.27 for the first C steps of the chunk (slot 0 holds the start)."""
        Ab, Pb, Hb, At, TV, Ht, T1 = self.Ab, self.Pb, self.Hb, self.At, self.TV, self.Ht, self.T1
        AbT, AtT, N, Nb = self.AbT, self.AtT, self.N, self.Nb
        for c in range(C):
            np.matmul(Ab[c], Pb[c], out=T1)
            np.matmul(T1, AbT[c], out=Hb[c])
            np.add(Hb[c, :, :Nb, :Nb], Qb[c], out=Pb[c + 1])
            np.matmul(At[c], TV[c, :N], out=TV[c + 1])     # [A; G] [P | V]
            np.matmul(TV[c + 1, :, :N], AtT[c], out=Ht[c])
            np.add(Ht[c, :N, :N], Qt[c], out=TV[c + 1, :N, :N])


def _fill_total(At: np.ndarray, k: dict, WC: np.ndarray, n: int, m: int, single: bool
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The total's ``[A; G]`` (Eq. 2.20-2.28 with B_c, K_c of Eq. 2.23-2.24) into ``At``;
    returns its ``Q`` per step, the gain times the R factors and the R part of the outputs."""
    C, N = WC.shape[0], n + m
    Y, CfIKH = WC[:, :m, :m], WC[:, m:, :m]
    FK, CfK = WC[:, :m, m:], WC[:, m:, m:]
    At[:C, :n, :n] = k['Phi_r']
    At[:C, n:N, :n] = k['BG'] + _mm(FK, k['H_r'])
    At[:C, n:N, n:] = Y
    At[:C, N:, :n] = k['C_r'] - _mm(CfK, k['H_r'])
    At[:C, N:, n:] = -CfIKH
    # R enters through the gain: K R K^T as signed rank-one terms
    FKL, CfKL = _mm(FK, k['L_R']), _mm(CfK, k['L_R'])
    sign = k['R_to_src'].sum(axis=1)
    Qt = _per_step(k['Qt'], C, single)
    Qt[:, n:, n:] += np.matmul(FKL * sign, FKL.transpose(0, 2, 1))
    r_out = np.matmul(CfKL * CfKL, k['R_to_src'])                    # (C, s, nR)
    return Qt, FKL, r_out


def _fill_batch(Ab: np.ndarray, lay: _Layout, k: dict, WC: np.ndarray, FKL: np.ndarray,
                single: bool) -> np.ndarray:
    """The same equations at each source's own states (the blocked batch) into ``Ab``;
    returns the batch's ``Q`` per step (with each R source's K R K^T)."""
    C, m, b, SB = WC.shape[0], lay.m, lay.b, lay.order.size
    Nb, s = b + m, WC.shape[1] - m
    Y, CfIKH = WC[:, :m, :m], WC[:, m:, :m]
    FK, CfK = WC[:, :m, m:], WC[:, m:, m:]
    Ab[:C, :, :b, :b] = k['Phi_i']
    # written in place in the (step, row, source, column) order the products come in
    np.add(np.swapaxes(k['BG_i'], -3, -2), _mm(FK, k['H_all']).reshape(C, m, SB, b),
           out=Ab[:C, :, b:Nb, :b].transpose(0, 2, 1, 3))
    Ab[:C, :, b:Nb, b:] = Y[:, None]
    np.subtract(np.swapaxes(k['C_i'], -3, -2), _mm(CfK, k['H_all']).reshape(C, s, SB, b),
                out=Ab[:C, :, Nb:, :b].transpose(0, 2, 1, 3))
    np.negative(CfIKH[:, None], out=Ab[:C, :, Nb:, b:])
    Qb = _per_step(k['Qb'], C, single)
    if lay.nr:
        for j, i in zip(*np.nonzero(k['R_to_src']), strict=True):   # column j of source i
            f = FKL[:, :, j]
            Qb[:, lay.nq + i, b:, b:] += k['R_to_src'][j, i] * (f[:, :, None] * f[:, None, :])
    return Qb


def _propagate(problem: SensitivityProblem, steps: _Steps, KK: np.ndarray, n: int, m: int,
               s: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2.27-2.30 for every source and for the total, given the filter's updates.

    With ``A_k = Phi_c B_c`` and ``G_k = C_c B_c`` (Eq. 2.20-2.26), ``P_c^-_k+1 = A P^- A^T
    + Phi_c K_c R K_c^T Phi_c^T + Q_c`` and ``P_e = G P^- G^T + C_c K_c R K_c^T C_c^T``.
    ``[A; G] P^- [A; G]^T`` gives both in two products. The total (every source on) is
    propagated in full (n + m), independently of the contributions; the P0 factors ride
    with it, the other sources are the blocked batch (:class:`_Layout`). Every step's
    ``[A; G]`` and ``Q`` are built for a stretch of steps at once (:func:`_segments`); the
    time loop is four products per step. Returns ``contributions`` (K x S x s, in source
    order) and ``total`` (K x s).
    """
    lay = _Layout(problem, n, m)
    Ks, S, N = steps.u_of_k.size, len(problem.sources), n + m
    Nb, R0 = lay.b + m, lay.V.shape[1]
    slR = slice(lay.nq, lay.nq + lay.nr)
    contrib = np.empty((Ks, S, s))
    total = np.empty((Ks, s))
    w = _Work(problem, lay, _CHUNK, s)
    for a, e, k, single in _chunks(steps, lay, _CHUNK):
        C = e - a
        WC = np.matmul(k['PC'], KK[a:e])     # [Phi_f; C_f] [IKH | K]
        Qt, FKL, r_out = _fill_total(w.At, k, WC, n, m, single)
        Qb = _fill_batch(w.Ab, lay, k, WC, FKL, single)
        w.steps(C, Qb, Qt)
        # outputs, Eq. 2.30 (diagonal) with the R term of Eq. 2.29
        out = np.diagonal(w.Hb[:C, :, Nb:, Nb:], axis1=2, axis2=3).copy()   # (C, SB, s)
        if lay.nr:
            out[:, slR] += r_out.transpose(0, 2, 1)
        contrib[a:e, lay.order] = out
        total[a:e] = np.diagonal(w.Ht[:C, N:, N:], axis1=1, axis2=2) + r_out.sum(axis=2)
        if R0:
            g = w.TV[1:C + 1, N:, N:]                       # G V: (C, s, R0)
            contrib[a:e, lay.p0] = np.matmul(g * g, lay.p0_to_src).transpose(0, 2, 1)
        elif lay.p0.size:
            contrib[a:e, lay.p0] = 0.0
        w.Pb[0], w.TV[0] = w.Pb[C], w.TV[C]
    return contrib, total


def _mean_error(problem: SensitivityProblem, steps: _Steps, KK: np.ndarray, n: int,
                m: int, s: int) -> tuple[np.ndarray, bool]:
    """Squared mean error of the linearized-filter terms (Eq. 2.74-2.75), and whether the
    mean ``E[dx_c]`` is ever nonzero (superposition fails). The mean does not depend on
    any source; it stays zero unless ``xi_u`` or ``dz`` act."""
    det = np.zeros((len(problem.steps), s))
    if not any((st.xi_u is not None and np.any(st.xi_u))
               or (st.dz is not None and np.any(st.dz))
               for st in {id(x): x for x in problem.steps}.values()):
        return det, False
    moved = False
    mean = np.zeros(n + m)
    for k, st in enumerate(problem.steps):
        mask = steps.masks[steps.u_of_k[k]]
        if mask.any():
            IKH, K = KK[k, :, :m], KK[k, :, m:]
            mean[n:] = IKH @ mean[n:] + K @ (st.H_r @ mean[:n])
            if st.dz is not None:
                mean[n:] += K @ (st.dz * mask)      # Lambda_r xbar_r - Lambda_f xbar_f
        e_mean = st.C_r @ mean[:n] - st.C_f @ mean[n:]
        det[k] = e_mean * e_mean
        moved = moved or bool(np.any(mean))
        mean = np.concatenate([st.Phi_r @ mean[:n],
                               st.B @ (st.Gamma @ mean[:n]) + st.Phi_f @ mean[n:]])
        if st.xi_u is not None:
            mean[n:] += st.B @ st.xi_u              # Eq. 2.74: Xi_c xbar_r
    return det, moved


def run(problem: SensitivityProblem, filter_pass: Any = None) -> BudgetResult:
    """Run the batched sensitivity analysis: every source at once, plus their total.

    The structure it exploits (all exact; ``docs/budget.md`` measures each part):

    - the filter's gains depend only on the filter's model: one pass computes them
      (:func:`_filter_pass`), shared by every source and the total;
    - reference states no source reaches are dropped (:func:`_live_states`); each Q, R or
      Psi source keeps only the reference states its own error process reaches
      (:class:`_Layout`); P0 sources are propagated as 1-2 column factors
      (:func:`_signed_factors`);
    - steps share ``Step`` objects over time-invariant stretches: every per-step constant
      is computed once per distinct step, and the per-step matrices of the recursion are
      built with batched products, a chunk of steps at a time (:func:`_propagate`).

    The total (every source on) is propagated separately in full, so the sum of the
    contributions and the total are two independent computations. ``filter_pass``:
    a stand-in for :func:`_filter_pass` with its arguments (the sweep's memo of it,
    ``lvnav_fusion.sweep.reuse``).
    """
    _check(problem)
    problem = _pruned(problem)
    n, m, p, s = _check(problem)
    steps = _Steps(problem, p)
    KK, Pf = (filter_pass or _filter_pass)(problem, steps, m, p)
    contrib, total = _propagate(problem, steps, KK, n, m, s)
    det, moved = _mean_error(problem, steps, KK, n, m, s)
    return BudgetResult(
        times=np.asarray(problem.times, dtype=float),
        output_names=list(problem.output_names),
        sources=list(problem.sources),
        contributions=contrib,
        total=total,
        deterministic=det,
        filter_mean_square=_filter_own(steps, KK, Pf, m),
        superposition=not moved,
    )
