"""The filter over every step (Eq. 2.6-2.10), once for all sources, and its own
predicted mean square."""

from __future__ import annotations

import numpy as np

from lvnav_fusion.analysis.sensitivity import kernels
from lvnav_fusion.analysis.sensitivity.filter_update import (
    _filter_gain,
    _substitution,
    substituted,
)
from lvnav_fusion.analysis.sensitivity.problem import SensitivityProblem
from lvnav_fusion.analysis.sensitivity.structure import _Steps


def _inv_small(S: np.ndarray) -> np.ndarray:
    """Inverse of a small innovation covariance ``S = H P H^T + R`` (Eq. 2.6): closed forms
    up to 3 x 3 (numpy's ``inv`` costs more in call overhead than these do in arithmetic)."""
    p = S.shape[0]
    if p == 1:
        return 1.0 / S
    if p == 2:
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        return np.array([[d / det, -b / det], [-c / det, a / det]])
    if p == 3:
        (a, b, c), (d, e, f), (g, h, i) = S.tolist()
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        r = 1.0 / (a * A + b * B + c * C)
        return np.array([[A * r, (c * h - b * i) * r, (b * f - c * e) * r],
                         [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
                         [C * r, (b * g - a * h) * r, (a * e - b * d) * r]])
    return np.linalg.inv(S)


def _filter_pass(problem: SensitivityProblem, steps: _Steps, m: int, p: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The filter over every step (Eq. 2.6-2.10); it does not depend on any source.

    Returns ``KK`` (K x m x (m + p)): the update ``x_hat^+ = IKH x_hat^- + K z`` of each step
    as ``[IKH | K]``, the gain padded to every measurement row (zero columns for rows not
    measured; with a substitution, ``Step.substitute``, folded in), and ``P_f^-`` (K+1 x m x
    m). Without a substitution, one compiled call (:func:`kernels.filter_pass`: ``K = P H^T
    S^-1``, ``P^-_k+1 = Phi P Phi^T - (Phi K)(H P Phi^T) + Q``, Eq. 2.7 and 2.10 in one);
    with one, a Python loop over the steps (:func:`_filter_pass_general`).
    """
    consts = _filter_consts(steps, m)
    if any(isinstance(c, str) for c in consts):
        return _filter_pass_general(problem, steps, m, p, consts)
    M = np.array(steps.masks).reshape(len(steps.uniq), p)
    rows = np.argsort(~M, axis=1, kind='stable')              # the measured rows first
    npk = M.sum(axis=1)
    on = np.arange(p)[None, :] < npk[:, None]                 # (U, p): a measured position
    H = np.take_along_axis(steps.stack(lambda st: st.H_f), rows[:, :, None], axis=1)
    H[~on] = 0.0
    R_f = steps.stack(lambda st: st.R_f)
    R = np.take_along_axis(np.take_along_axis(R_f, rows[:, :, None], axis=1),
                           rows[:, None, :], axis=2)
    R[~(on[:, :, None] & on[:, None, :])] = 0.0
    rows = np.where(on, rows, 0)
    KK = np.empty((steps.u_of_k.size, m, m + p))
    P = np.empty((steps.u_of_k.size + 1, m, m))
    P[0] = problem.P_f0
    Phi = steps.stack(lambda st: st.Phi_f)
    kernels.filter_pass(steps.u_of_k, H, np.ascontiguousarray(H.transpose(0, 2, 1)), R, rows,
                        npk, Phi, np.ascontiguousarray(Phi.transpose(0, 2, 1)),
                        steps.stack(lambda st: st.Q_f), KK, P)
    return KK, P


def _filter_pass_general(problem: SensitivityProblem, steps: _Steps, m: int, p: int,
                         consts: list) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_filter_pass` step by step in numpy, for problems with a substituting step
    (the general path, :func:`_filter_gain` and :func:`_substitution`, at those steps).
    Per other step: ``M = J P J^T`` with ``J = [H; I; Phi]`` gives ``H P H^T``, ``P H^T``
    and ``Phi P H^T`` in two products; ``[K; Phi K] = M[:, H] S^-1``; ``P^-_k+1 = Phi P
    Phi^T - Phi K (H P Phi^T) + Q``."""
    Ks = len(problem.steps)
    P = np.empty((Ks + 1, m, m))
    P[0] = problem.P_f0
    K_c = np.zeros((Ks, m, p))                   # gains, compact: measured rows first
    special: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k in range(Ks):
        u = steps.u_of_k[k]
        st, c, Pk = steps.uniq[u], consts[u], P[k]
        if c is None:
            np.matmul(np.matmul(st.Phi_f, Pk), st.Phi_f.T, out=P[k + 1])
        elif c == 'substitute':
            mask = steps.masks[u]
            Hm = st.H_f[mask]
            K, Pf_plus = _filter_gain(Pk, Hm, st.R_f[np.ix_(mask, mask)])
            K, IKH, Pf_plus = _substitution(st, mask, K, Hm, Pf_plus)
            special[k] = (K, IKH)
            np.matmul(np.matmul(st.Phi_f, Pf_plus), st.Phi_f.T, out=P[k + 1])
        else:
            J, JT, Rm, pk = c
            M = np.matmul(J, Pk) @ JT
            KF = M[pk:, :pk] @ _inv_small(M[:pk, :pk] + Rm)     # [K; Phi K]
            K_c[k, :, :pk] = KF[:m]
            np.subtract(M[pk + m:, pk + m:], KF[m:] @ M[:pk, pk + m:], out=P[k + 1])
        P[k + 1] += st.Q_f
    return _updates(steps, consts, K_c, special, m, p), P


def _filter_consts(steps: _Steps, m: int) -> list:
    """Per distinct step: ``None`` (nothing measured), ``'substitute'`` (the general path)
    or ``(J, J^T, R_f of the measured rows, their count)`` with ``J = [H; I; Phi]``."""
    consts: list = []
    for st, mask in zip(steps.uniq, steps.masks, strict=True):
        if not mask.any():
            consts.append(None)
        elif substituted(st, mask) is not None:
            consts.append('substitute')
        else:
            Hm = st.H_f[mask]
            J = np.vstack([Hm, np.eye(m), st.Phi_f])
            consts.append((J, np.ascontiguousarray(J.T), st.R_f[np.ix_(mask, mask)],
                           int(mask.sum())))
    return consts


def _updates(steps: _Steps, consts: list, K_c: np.ndarray,
             special: dict[int, tuple[np.ndarray, np.ndarray]], m: int, p: int) -> np.ndarray:
    """``[IKH | K]`` of every step (Eq. 2.8), batched per distinct step, from the compact
    gains ``K_c`` and the substituting steps' own ``(K, IKH)``."""
    Ks = K_c.shape[0]
    KK = np.zeros((Ks, m, m + p))
    KK[:, :, :m] = np.eye(m)
    for u, mask in enumerate(steps.masks):
        if consts[u] is None or consts[u] == 'substitute':
            continue
        ks = steps.steps_of(u)
        Kf = np.zeros((ks.size, m, p))
        Kf[:, :, mask] = K_c[ks, :, :int(mask.sum())]
        KK[ks, :, m:] = Kf
        KK[ks, :, :m] -= Kf @ (steps.uniq[u].H_f * mask[:, None])
    for k, (K, IKH) in special.items():
        KK[k, :, :m] = IKH
        KK[k][:, m:][:, steps.masks[steps.u_of_k[k]]] = K
    return KK


def _filter_own(steps: _Steps, KK: np.ndarray, Pf: np.ndarray, m: int) -> np.ndarray:
    """The filter's own ``diag(C_f P_f^+ C_f^T)`` (K x s) from ``P_f^-`` and the update:
    ``P_f^+ = IKH P_f^- IKH^T + K R_f K^T`` (Joseph form, Eq. 2.7 for the filter's gain),
    one compiled call (:func:`kernels.filter_own`). A substituting step's ``IKH``, ``K``
    give the substituted state's ``H_f x^+ - z`` the same way."""
    u = steps.u_of_k
    R_u = steps.stack(lambda st: st.R_f)
    C_u = steps.stack(lambda st: st.C_f)
    out = np.empty((u.size, C_u.shape[1]))
    kernels.filter_own(u, np.ascontiguousarray(KK), np.ascontiguousarray(Pf), C_u, R_u, out)
    sub = np.array([substituted(st, mk) is not None
                    for st, mk in zip(steps.uniq, steps.masks, strict=True)])
    for k in np.flatnonzero(sub[u]):
        # the substitution replaces state i by H_f[r] x^+ - z_r: P^+ = A P^+ A^T, where
        # the -z_r term (in K) is the filter's assumed-known measurement, not an error
        st, mask = steps.uniq[u[k]], steps.masks[u[k]]
        Hm = st.H_f[mask]
        K, Pf_plus = _filter_gain(Pf[k], Hm, st.R_f[np.ix_(mask, mask)])
        _, _, Pf_plus = _substitution(st, mask, K, Hm, Pf_plus)
        out[k] = ((st.C_f @ Pf_plus) * st.C_f).sum(axis=1)
    return out
