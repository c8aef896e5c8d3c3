"""The batched sensitivity analysis: every source at once plus their total
(Eq. 2.27-2.30), and the mean of the linearized-filter terms (Eq. 2.74-2.75)."""

from __future__ import annotations

from typing import Any

import numpy as np

from lvnav_fusion.analysis.sensitivity import kernels
from lvnav_fusion.analysis.sensitivity.filter_pass import _filter_own, _filter_pass
from lvnav_fusion.analysis.sensitivity.layout import _Layout
from lvnav_fusion.analysis.sensitivity.problem import BudgetResult, SensitivityProblem, _check
from lvnav_fusion.analysis.sensitivity.structure import _pruned, _Steps


def _propagate(problem: SensitivityProblem, steps: _Steps, KK: np.ndarray, n: int, m: int,
               s: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2.27-2.30 for every source and for the total, given the filter's updates.

    With ``A_k = Phi_c B_c`` and ``G_k = C_c B_c`` (Eq. 2.20-2.26), ``P_c^-_k+1 = A P^- A^T
    + Phi_c K_c R K_c^T Phi_c^T + Q_c`` and ``P_e = G P^- G^T + C_c K_c R K_c^T C_c^T``.
    The total (every source on) is propagated in full (n + m), independently of the
    contributions; the P0 factors ride with it, the other sources are the blocked batch
    (:class:`_Layout`). One compiled call runs every step (:func:`kernels.time_loop`).
    Returns ``contributions`` (K x S x s, in source order) and ``total`` (K x s).
    """
    lay = _Layout(problem, n, m)
    Ks, S, N = steps.u_of_k.size, len(problem.sources), n + m
    SB, Nb, R0 = lay.order.size, lay.b + m, lay.V.shape[1]
    X = np.zeros((N, N + R0))                     # [P^- of the total | P0 factors]
    X[:n, :n] = problem.P_r0.sum(axis=0)
    X[:n, N:] = lay.V                             # the filter part of a P0 factor starts at 0
    Pb = np.zeros((Nb, SB, Nb))                   # the batch: rows x sources x columns
    out_b, total, GV = np.empty((Ks, SB, s)), np.empty((Ks, s)), np.empty((Ks, s, R0))
    c = lay.stacks(steps)
    kernels.time_loop(steps.u_of_k, np.ascontiguousarray(KK), c['Phi_e'], c['BG'], c['H_r'],
                      c['C_r'], c['Phi_f'], c['C_f'], c['Qr'], c['Qf'], c['L_R'],
                      c['r_sign'], c['r_src'], c['Qq'], c['Qpsi'], lay.idx, X, Pb, out_b,
                      total, GV)
    contrib = np.empty((Ks, S, s))
    contrib[:, lay.order] = out_b
    if lay.p0.size:
        contrib[:, lay.p0] = np.matmul(GV * GV, lay.p0_to_src).transpose(0, 2, 1)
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
    - steps share ``Step`` objects over time-invariant stretches: every constant that does
      not depend on the gain is computed once per distinct step (:meth:`_Layout.stacks`);
    - the filter pass and the time loop are compiled kernels (:mod:`kernels`), one call
      each for every step, with the structural zeros of the matrices skipped.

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
        times=np.array(problem.times, dtype=float),    # its own (not the problem's array)
        output_names=list(problem.output_names),
        sources=list(problem.sources),
        contributions=contrib,
        total=total,
        deterministic=det,
        filter_mean_square=_filter_own(steps, KK, Pf, m),
        superposition=not moved,
    )
