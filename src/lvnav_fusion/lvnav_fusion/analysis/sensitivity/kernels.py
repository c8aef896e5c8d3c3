"""Compiled kernels of the batched sensitivity analysis (numba): the filter pass
(Eq. 2.6-2.10) and the time loop of Eq. 2.27-2.30, each one call for every step.

numpy's cost here was per small product (5-27 us a BLAS call on 2 x 2 to 27 x 27
matrices, docs/budget.md), not the arithmetic. The kernels do the same products as
loops: a matrix times a stack is one pass over the stack's rows (long, contiguous
inner loops), and the structural zeros of the left factor are skipped (exact: a
skipped term is ``0 * x``). No ``fastmath``: no reassociation, no fused multiply-adds;
the rounding differs from BLAS's in the last bits only (docs/budget.md measures it).
``cache=True`` keeps the compiled code in ``__pycache__`` next to this file. The kernels
and every helper they call are in this one file on purpose: numba's disk cache of a
kernel is invalidated by a change of the kernel's own file only, not of a helper it
calls from another module.
"""

from __future__ import annotations

import numba
import numpy as np


def _jit(fn):
    """``numba.njit(cache=True)``; without a writable cache location (numba finds none at
    decoration) compiled in each process instead."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:
        return numba.njit(nogil=True)(fn)


@_jit
def _mul(A, nr, nc, X, x0, out, o0):
    """``out[o0:o0 + nr] = A[:nr, :nc] @ X[x0:x0 + nc]`` (every array 2-D, C order: the
    rows are unit-stride loops), skipping A's zeros."""
    w = X.shape[1]
    for i in range(nr):
        for c in range(w):
            out[o0 + i, c] = 0.0
        for j in range(nc):
            a = A[i, j]
            if a != 0.0:
                for c in range(w):
                    out[o0 + i, c] += a * X[x0 + j, c]


@_jit
def _put(dst, r0, c0, src, nr, nc, scale):
    """``dst[r0:r0 + nr, c0:c0 + nc] = scale * src[:nr, :nc]``."""
    for i in range(nr):
        for j in range(nc):
            dst[r0 + i, c0 + j] = scale * src[i, j]


@_jit
def _fill(a, value):
    """Every element of the 2-D ``a`` set to ``value``."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = value


@_jit
def _transpose(X, n, out):
    """``out[:n, :n] = X[:n, :n]^T``."""
    for i in range(n):
        for j in range(n):
            out[j, i] = X[i, j]


@_jit
def _inv_small(S, p, out):
    """Inverse of the leading ``p x p`` of the innovation covariance (Eq. 2.6): closed
    forms up to 3 x 3, the same as ``filter_pass._inv_small``; Gauss-Jordan beyond."""
    if p == 1:
        out[0, 0] = 1.0 / S[0, 0]
    elif p == 2:
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = d / det, -b / det, -c / det, a / det
    elif p == 3:
        a, b, c = S[0, 0], S[0, 1], S[0, 2]
        d, e, f = S[1, 0], S[1, 1], S[1, 2]
        g, h, i = S[2, 0], S[2, 1], S[2, 2]
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        r = 1.0 / (a * A + b * B + c * C)
        out[0, 0], out[0, 1], out[0, 2] = A * r, (c * h - b * i) * r, (b * f - c * e) * r
        out[1, 0], out[1, 1], out[1, 2] = B * r, (a * i - c * g) * r, (c * d - a * f) * r
        out[2, 0], out[2, 1], out[2, 2] = C * r, (b * g - a * h) * r, (a * e - b * d) * r
    else:
        _gauss_jordan(S, p, out)


@_jit
def _gauss_jordan(S, p, out):
    """``out[:p, :p] = S[:p, :p]^-1`` with partial pivoting."""
    A = np.empty((p, p))
    _put(A, 0, 0, S, p, p, 1.0)
    _fill(out, 0.0)
    for i in range(p):
        out[i, i] = 1.0
    for c in range(p):
        piv = c
        for i in range(c + 1, p):
            if abs(A[i, c]) > abs(A[piv, c]):
                piv = i
        for j in range(p):
            t = A[c, j]
            A[c, j] = A[piv, j]
            A[piv, j] = t
            t = out[c, j]
            out[c, j] = out[piv, j]
            out[piv, j] = t
        d = A[c, c]
        for j in range(p):
            A[c, j] /= d
            out[c, j] /= d
        for i in range(p):
            f = A[i, c]
            if i != c and f != 0.0:
                for j in range(p):
                    A[i, j] -= f * A[c, j]
                    out[i, j] -= f * out[c, j]


@_jit
def _times_inverse(X, pk, Si, out):
    """``out[:, :pk] = X[:, :pk] @ Si[:pk, :pk]``, the other columns zero."""
    _fill(out, 0.0)
    for i in range(X.shape[0]):
        for c in range(pk):
            acc = 0.0
            for a in range(pk):
                acc += X[i, a] * Si[a, c]
            out[i, c] = acc


@_jit
def filter_pass(u_of_k, H, HT, R, rows, npk, Phi, PhiT, Q, KK, P):
    """The filter over every step (Eq. 2.6-2.10), no substitution: ``KK[k] = [IKH | K]``
    (the gain in the columns of the measured rows) and ``P[k] = P_f^-`` (``P[0]`` given).

    Per distinct step ``u``: ``H[u]`` (and ``HT[u] = H[u]^T``), ``R[u]`` of the measured
    rows (the first ``npk[u]`` of them; ``rows[u]`` their positions), ``Phi[u]`` (and its
    transpose), ``Q[u]``. The products of the numpy version, associated as it does (``M =
    (J P) J^T``, ``J = [H; I; Phi]``, P not exactly symmetric): ``K = (P H^T) S^-1``, ``Phi
    K = ((Phi P) H^T) S^-1``, ``P^-_k+1 = (Phi P) Phi^T - (Phi K)((H P) Phi^T) + Q`` (Eq. 2.7
    and 2.10 in one; written with ``(H P)^T`` for ``P H^T`` it is unstable in P's
    antisymmetric rounding, which then grows by ``I + H^T S^-1 H P`` a step), ``IKH = I -
    K H``.
    """
    m, p = P.shape[1], H.shape[1]
    T1, T3 = np.empty((m, m)), np.empty((m, m))
    HP, HPF = np.empty((p, m)), np.empty((p, m))
    PH, T1H, K, FK = np.empty((m, p)), np.empty((m, p)), np.empty((m, p)), np.empty((m, p))
    S, Si = np.empty((p, p)), np.empty((p, p))
    for k in range(u_of_k.size):
        u = u_of_k[k]
        pk, Fi, Pk, KKk, Hu = npk[u], Phi[u], P[k], KK[k], H[u]
        _mul(Fi, m, m, Pk, 0, T1, 0)                       # Phi P
        _mul(T1, m, m, PhiT[u], 0, T3, 0)                  # (Phi P) Phi^T
        _fill(KKk, 0.0)
        for i in range(m):
            KKk[i, i] = 1.0
        if pk > 0:
            _mul(Hu, pk, m, Pk, 0, HP, 0)                  # H P
            for a in range(pk):
                for c in range(pk):
                    acc = 0.0
                    for j in range(m):
                        acc += HP[a, j] * Hu[c, j]
                    S[a, c] = acc + R[u, a, c]             # H P H^T + R
            _inv_small(S, pk, Si)
            _mul(Pk, m, m, HT[u], 0, PH, 0)                # P H^T
            _times_inverse(PH, pk, Si, K)
            _mul(T1, m, m, HT[u], 0, T1H, 0)               # (Phi P) H^T
            _times_inverse(T1H, pk, Si, FK)
            _mul(HP, pk, m, PhiT[u], 0, HPF, 0)            # (H P) Phi^T
            for i in range(m):
                for c in range(pk):
                    f = FK[i, c]
                    for j in range(m):
                        T3[i, j] -= f * HPF[c, j]
            for i in range(m):
                for c in range(pk):
                    KKk[i, m + rows[u, c]] = K[i, c]
                    for j in range(m):
                        KKk[i, j] -= K[i, c] * Hu[c, j]
        Qu, Pn = Q[u], P[k + 1]
        for i in range(m):
            for j in range(m):
                Pn[i, j] = T3[i, j] + Qu[i, j]


@_jit
def filter_own(u_of_k, KK, P, C, R, out):
    """The filter's own ``diag(C_f P_f^+ C_f^T)`` at every step from ``P_f^-`` (``P``) and
    the update ``KK = [IKH | K]``: ``P_f^+ = IKH P_f^- IKH^T + K R_f K^T`` (Joseph form,
    Eq. 2.7 for the filter's gain); ``C[u]``, ``R[u]`` per distinct step."""
    m, s, p = P.shape[1], C.shape[1], R.shape[1]
    CKK = np.empty((s, m + p))
    for k in range(u_of_k.size):
        u = u_of_k[k]
        Pk, Ru = P[k], R[u]
        _mul(C[u], s, m, KK[k], 0, CKK, 0)                # [C IKH | C K]
        for o in range(s):
            acc = 0.0
            for j in range(m):
                t = 0.0
                for i in range(m):
                    t += CKK[o, i] * Pk[i, j]
                acc += t * CKK[o, j]
            for j in range(p):
                t = 0.0
                for i in range(p):
                    t += CKK[o, m + i] * Ru[i, j]
                acc += t * CKK[o, m + j]
            out[k, o] = acc


@_jit
def _gather(Phi_e, F, Gr, idx, Phis, Fs, Grs):
    """Each source's own reference columns of ``Phi_r``, ``F`` and ``G_r`` (``idx``; the
    dummy state n has zero rows and columns)."""
    SB, b = idx.shape
    for s in range(SB):
        for j in range(b):
            g = idx[s, j]
            for i in range(b):
                Phis[s, i, j] = Phi_e[idx[s, i], g]
            for i in range(F.shape[0]):
                Fs[s, i, j] = F[i, g]
            for o in range(Gr.shape[0]):
                Grs[s, o, j] = Gr[o, g]


@_jit
def _batch_left(Phis, Fs, Y, X, out):
    """``out = A_i X_i`` for every source ``i`` of the batch (X, out: rows x sources x
    columns), ``A_i = [[Phis_i, 0], [Fs_i, Y]]``: the filter rows' ``Y`` part is one pass
    over all the sources' columns, the reference columns per source."""
    Nb, SB, W = X.shape
    m = Y.shape[0]
    b = Nb - m
    _mul(Y, m, m, X.reshape((Nb, SB * W)), b, out.reshape((Nb, SB * W)), b)
    for s in range(SB):
        for i in range(b):
            o = out[i, s]
            for c in range(W):
                o[c] = 0.0
            for j in range(b):
                a, x = Phis[s, i, j], X[j, s]
                if a != 0.0:
                    for c in range(W):
                        o[c] += a * x[c]
        for i in range(m):
            o = out[b + i, s]
            for j in range(b):
                a, x = Fs[s, i, j], X[j, s]
                if a != 0.0:
                    for c in range(W):
                        o[c] += a * x[c]


@_jit
def _block_transpose(X, out):
    """``out[:, i, :] = X[:, i, :]^T`` for every source ``i``."""
    R, SB, W = X.shape
    for c in range(W):
        for s in range(SB):
            o = out[c, s]
            for r in range(R):
                o[r] = X[r, s, c]


@_jit
def _batch_outputs(Grs, CI, X, GP, res):
    """``res[i, o] = (G_i X_i G_i^T)[o, o]`` with ``G_i = [Grs_i, -C_f IKH]`` (Eq. 2.26
    and 2.30; ``GP`` is scratch, outputs x sources x columns)."""
    Nb, SB, W = X.shape
    s_out, m = CI.shape
    b = Nb - m
    _mul(CI, s_out, m, X.reshape((Nb, SB * W)), b, GP.reshape((s_out, SB * W)), 0)
    for s in range(SB):
        for o in range(s_out):
            g = GP[o, s]
            for c in range(W):
                g[c] = -g[c]
            for j in range(b):
                a, x = Grs[s, o, j], X[j, s]
                if a != 0.0:
                    for c in range(W):
                        g[c] += a * x[c]
            acc = 0.0
            for j in range(b):
                acc += g[j] * Grs[s, o, j]
            for c in range(m):
                acc -= g[b + c] * CI[o, c]
            res[s, o] = acc


@_jit
def _gain_parts(Phi_f, C_f, KK, H_r, BG, C_r, L_R, WY, WC, F, Gr, FKL, CKL):
    """The gain's part of Eq. 2.20-2.26 at one step (``KK = [IKH | K]``): ``WY = Phi_f KK
    = [Y | Phi_f K]``, ``WC = C_f KK``, ``F = B Gamma + Phi_f K H_r`` (A's filter rows),
    ``G_r = C_r - C_f K H_r`` (G's reference columns), and the gain times the R factors,
    ``Phi_f K L_R``, ``C_f K L_R``."""
    m = Phi_f.shape[0]
    p = KK.shape[1] - m
    _mul(Phi_f, m, m, KK, 0, WY, 0)
    _mul(C_f, C_f.shape[0], m, KK, 0, WC, 0)
    _put(F, 0, 0, BG, BG.shape[0], BG.shape[1], 1.0)
    _put(Gr, 0, 0, C_r, C_r.shape[0], C_r.shape[1], 1.0)
    _fill(FKL, 0.0)
    _fill(CKL, 0.0)
    for c in range(p):
        h, L = H_r[c], L_R[c]
        for i in range(m):
            a = WY[i, m + c]
            if a != 0.0:
                for g in range(h.size):
                    F[i, g] += a * h[g]
                for j in range(L.size):
                    FKL[i, j] += a * L[j]
        for o in range(WC.shape[0]):
            a = WC[o, m + c]
            if a != 0.0:
                for g in range(h.size):
                    Gr[o, g] -= a * h[g]
                for j in range(L.size):
                    CKL[o, j] += a * L[j]


@_jit
def _total_step(X, AG, Qt, T, TT, out):
    """One step of the total (every source on, n + m states) and its P0 factors, ``AG =
    [A; G]`` (N + s rows): ``X = [P^- | V]`` becomes ``[A P^- A^T + Q | A V]``; ``out`` its
    outputs ``diag(G P^- G^T)`` without R's part; ``T[N:, N:]`` is ``G V``."""
    N = X.shape[0]
    _mul(AG, AG.shape[0], N, X, 0, T, 0)              # [A; G] [P | V]
    for o in range(AG.shape[0] - N):
        acc = 0.0
        for c in range(N):
            acc += T[N + o, c] * AG[N + o, c]
        out[o] = acc
    _transpose(T, N, TT)
    _mul(AG, N, N, TT, 0, X, 0)                       # A (A P)^T into X[:, :N]
    for i in range(N):
        for c in range(N):
            X[i, c] += Qt[i, c]
        for c in range(N, X.shape[1]):
            X[i, c] = T[i, c]


@_jit
def _assemble_total(Phi_e, F, Y, Gr, CI, Qr, Qf, r_sign, FKL, AG, Qt):
    """The total's ``[A; G]`` (Eq. 2.20-2.26: ``A = [[Phi_r, 0], [F, Y]]``, ``G = [G_r,
    -C_f IKH]``) and ``Q`` (Eq. 2.28, with R through the gain: ``K R K^T`` as signed terms
    of the R factors)."""
    m, s = Y.shape[0], CI.shape[0]
    n = AG.shape[1] - m
    N = n + m
    _put(AG, 0, 0, Phi_e, n, n, 1.0)
    _put(AG, n, 0, F, m, n, 1.0)
    _put(AG, n, n, Y, m, m, 1.0)
    _put(AG, N, 0, Gr, s, n, 1.0)
    _put(AG, N, n, CI, s, m, -1.0)
    _put(Qt, 0, 0, Qr, n, n, 1.0)
    _put(Qt, n, n, Qf, m, m, 1.0)
    for j in range(r_sign.size):
        for i in range(m):
            for c in range(m):
                Qt[n + i, n + c] += r_sign[j] * FKL[i, j] * FKL[c, j]


@_jit
def _batch_noise(Pb, Qq, Qpsi, r_sign, r_src, FKL):
    """Each source's own ``Q`` (Eq. 2.28) added to the batch: a Q source's block at its
    states, a Psi source's ``B Psi B^T``, an R source's ``K R K^T`` term."""
    Nb, SB = Pb.shape[0], Pb.shape[1]
    m = FKL.shape[0]
    b, nq, npsi = Nb - m, Qq.shape[0], Qpsi.shape[0]
    for q in range(nq):
        for i in range(b):
            for c in range(b):
                Pb[i, q, c] += Qq[q, i, c]
    for q in range(npsi):
        for i in range(m):
            for c in range(m):
                Pb[b + i, SB - npsi + q, b + c] += Qpsi[q, i, c]
    for j in range(r_sign.size):
        for i in range(m):
            for c in range(m):
                Pb[b + i, r_src[j], b + c] += r_sign[j] * FKL[i, j] * FKL[c, j]


@_jit
def time_loop(u_of_k, KK, Phi_e, BG, H_r, C_r, Phi_f, C_f, Qr, Qf, L_R, r_sign, r_src, Qq,
              Qpsi, idx, X, Pb, out_b, out_t, GV):
    """Eq. 2.27-2.30 at every step for the total (``X = [P^- | P0 factors]``, n + m
    states) and the batch of sources (``Pb``: rows x sources x columns, each source at
    its own states ``idx``, padded with the dummy state n). Per distinct step ``u``:
    the reference matrices padded with the dummy state (``Phi_e``, ``BG = B Gamma``,
    ``H_r``, ``C_r``), ``Phi_f``, ``C_f``, the total's ``Q_r`` and ``B Psi B^T``
    (``Qr``, ``Qf``), the R factors ``L_R`` with each column's sign and batch source
    (``r_sign``, ``r_src``), the Q sources' blocks ``Qq``, the Psi sources' ``B Psi
    B^T``. Writes the batch's outputs ``out_b``, the total's ``out_t`` and ``G V``."""
    m, n1 = BG.shape[1], BG.shape[2]
    n, s, p, r = n1 - 1, C_f.shape[1], H_r.shape[1], L_R.shape[2]
    N = n + m
    Nb, SB = Pb.shape[0], Pb.shape[1]
    b = Nb - m
    WY, WC = np.empty((m, m + p)), np.empty((s, m + p))
    Y, CI = np.empty((m, m)), np.empty((s, m))
    F, Gr, FKL, CKL = np.empty((m, n1)), np.empty((s, n1)), np.empty((m, r)), np.empty((s, r))
    AG, Qt = np.zeros((N + s, N)), np.zeros((N, N))
    T, TT = np.empty((N + s, X.shape[1])), np.empty((N, N))
    Tb, Tb2 = np.empty_like(Pb), np.empty_like(Pb)
    GP, res = np.empty((s, SB, Nb)), np.empty((SB, s))
    Phis, Fs, Grs = np.empty((SB, b, b)), np.empty((SB, m, b)), np.empty((SB, s, b))
    for k in range(u_of_k.size):
        u = u_of_k[k]
        _gain_parts(Phi_f[u], C_f[u], KK[k], H_r[u], BG[u], C_r[u], L_R[u], WY, WC, F, Gr,
                    FKL, CKL)
        _put(Y, 0, 0, WY, m, m, 1.0)
        _put(CI, 0, 0, WC, s, m, 1.0)
        _assemble_total(Phi_e[u], F, Y, Gr, CI, Qr[u], Qf[u], r_sign[u], FKL, AG, Qt)
        _total_step(X, AG, Qt, T, TT, out_t[k])
        for o in range(s):
            for c in range(GV.shape[2]):
                GV[k, o, c] = T[N + o, N + c]
        for o in range(s):
            for j in range(r):
                out_t[k, o] += r_sign[u, j] * (CKL[o, j] * CKL[o, j])
        if SB == 0:
            continue
        _gather(Phi_e[u], F, Gr, idx, Phis, Fs, Grs)
        _batch_outputs(Grs, CI, Pb, GP, res)
        for j in range(r):
            for o in range(s):
                res[r_src[u, j], o] += r_sign[u, j] * (CKL[o, j] * CKL[o, j])
        for i in range(SB):
            for o in range(s):
                out_b[k, i, o] = res[i, o]
        _batch_left(Phis, Fs, Y, Pb, Tb)
        _block_transpose(Tb, Tb2)
        _batch_left(Phis, Fs, Y, Tb2, Pb)
        _batch_noise(Pb, Qq[u], Qpsi[u], r_sign[u], r_src[u], FKL)


def warm() -> None:
    """Compile the kernels (or load them from the disk cache) for the argument types
    :func:`~lvnav_fusion.analysis.sensitivity.run` passes (numba specializes on dtype,
    dimensions and layout, not sizes): a 3-step Section 2.3 example runs through them.
    ``make setup`` runs it (as the EKF's), so that the first processes of a fresh clone (two
    test workers at once) load the kernels instead of compiling them (~15 s CPU)."""
    from lvnav_fusion.analysis.budget.compute import gm_example_system
    from lvnav_fusion.analysis.sensitivity.propagation import run

    run(gm_example_system(duration_s=2.0).problem)     # filter_pass, filter_own, time_loop
