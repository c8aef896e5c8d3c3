"""The structure :func:`run` exploits: reference states no source reaches, the states each
source reaches, and the distinct steps of a problem (all exact)."""

from __future__ import annotations

import numpy as np

from lvnav_fusion.analysis.sensitivity.problem import KINDS, SensitivityProblem, Step


def _distinct(problem: SensitivityProblem, name: str) -> np.ndarray:
    """The distinct arrays (by identity: the builder shares them) of one Step field,
    stacked in the order they first occur. The builder shares whole steps too (sa-on:
    3 Step objects for 3001 steps), so the steps are made distinct first."""
    steps = {id(st): st for st in problem.steps}.values()
    return np.array(list({id(a): a for a in (getattr(st, name) for st in steps)}.values()))


def _reach(problem: SensitivityProblem) -> np.ndarray:
    """``reach[i, j]``: some ``Phi_r`` couples state j into state i."""
    return np.any(_distinct(problem, 'Phi_r') != 0, axis=0)


def _live_states(problem: SensitivityProblem) -> np.ndarray:
    """Reference states that can ever be nonzero: excited by a P0 or Q source, or reached
    from one through some ``Phi_r``. The others are identically zero (in the land-vehicle
    system: the kinematic perturbations, since the truth is the nominal trajectory)."""
    n = problem.steps[0].Phi_r.shape[0]
    live = np.zeros(n, bool)
    if problem.P_r0.size:
        live |= np.any(problem.P_r0 != 0, axis=(0, 1))
    Q_r = _distinct(problem, 'Q_r')
    if Q_r.size:
        live |= np.any(Q_r != 0, axis=(0, 1, 2))
    reach = _reach(problem)
    while True:
        grown = live | np.any(reach[:, live], axis=1)
        if np.array_equal(grown, live):
            return np.flatnonzero(live)
        live = grown


def _pruned(problem: SensitivityProblem) -> SensitivityProblem:
    """The same problem without the reference states that stay zero (exact)."""
    keep = _live_states(problem)
    n = problem.steps[0].Phi_r.shape[0]
    if keep.size == n:
        return problem
    ix = np.ix_(keep, keep)
    memo: dict[int, Step] = {}
    steps = []
    for st in problem.steps:
        if id(st) not in memo:
            memo[id(st)] = Step(
                Phi_r=st.Phi_r[ix], Q_r=st.Q_r[:, keep][:, :, keep], H_r=st.H_r[:, keep],
                R_r=st.R_r, C_r=st.C_r[:, keep], Phi_f=st.Phi_f, Q_f=st.Q_f, H_f=st.H_f,
                R_f=st.R_f, C_f=st.C_f, B=st.B, Gamma=st.Gamma[:, keep], Psi=st.Psi,
                measured=st.measured, xi_u=st.xi_u, dz=st.dz, substitute=st.substitute)
        steps.append(memo[id(st)])
    return SensitivityProblem(
        sources=problem.sources, P_r0=problem.P_r0[:, keep][:, :, keep],
        P_f0=problem.P_f0, steps=steps, times=problem.times,
        output_names=problem.output_names)


def _supports(problem: SensitivityProblem, order: np.ndarray) -> list[np.ndarray]:
    """For each source (in batch order), the reference states it can ever reach.

    A P0 or Q source excites the states of its own matrix, and through ``Phi_r`` those
    it couples to; R and Psi sources excite only the filter's states.
    """
    n = problem.steps[0].Phi_r.shape[0]
    reach = _reach(problem)
    Q_r = _distinct(problem, 'Q_r')                 # (distinct, n_Q, n, n)
    pos = {kind: 0 for kind in KINDS}
    out = []
    for i in order:
        src = problem.sources[i]
        j = pos[src.kind]
        pos[src.kind] += 1
        live = np.zeros(n, bool)
        if src.kind == 'P0':
            live |= np.any(problem.P_r0[j] != 0, axis=0)
        elif src.kind == 'Q':
            live |= np.any(Q_r[:, j] != 0, axis=(0, 1))
        while src.kind in ('P0', 'Q'):
            grown = live | np.any(reach[:, live], axis=1)
            if np.array_equal(grown, live):
                break
            live = grown
        out.append(np.flatnonzero(live))
    return out


#: The Step fields the covariance recursion reads (``xi_u`` and ``dz`` drive only the mean).
_MATRIX_FIELDS = ('Phi_r', 'Q_r', 'H_r', 'R_r', 'C_r', 'Phi_f', 'Q_f', 'H_f', 'R_f', 'C_f',
                  'B', 'Gamma', 'Psi', 'measured', 'substitute')


def _content_key(st: Step, seen: dict[int, tuple]) -> tuple:
    """The bytes of the recursion's fields, each array's once (``seen``: by identity)."""
    key = []
    for f in _MATRIX_FIELDS:
        v = getattr(st, f)
        if v is None or isinstance(v, tuple):
            key.append(v)
            continue
        got = seen.get(id(v))
        if got is None:
            got = seen[id(v)] = (np.shape(v), np.asarray(v).tobytes(), v)   # v: keeps the id
        key.append(got[:2])
    return tuple(key)


class _Steps:
    """The distinct steps of a problem and, per step, the index of its distinct step:
    every per-step constant is computed once per distinct step (gather with ``u_of_k``).

    Steps are the same when their matrices are (the builder shares ``Step`` objects over
    time-invariant stretches; steps that differ only in ``xi_u`` or ``dz``, which drive only
    the mean, are new objects with equal matrices)."""

    def __init__(self, problem: SensitivityProblem, p: int) -> None:
        by_id: dict[int, int] = {}
        by_content: dict[tuple, int] = {}
        seen: dict[int, tuple] = {}
        self.uniq: list[Step] = []
        self.u_of_k = np.empty(len(problem.steps), dtype=np.intp)
        for k, st in enumerate(problem.steps):
            u = by_id.get(id(st))
            if u is None:
                key = _content_key(st, seen)
                u = by_content.get(key)
                if u is None:
                    u = by_content[key] = len(self.uniq)
                    self.uniq.append(st)
                by_id[id(st)] = u
            self.u_of_k[k] = u
        self.masks = [np.ones(p, bool) if st.measured is None else np.asarray(st.measured, bool)
                      for st in self.uniq]

    def stack(self, fn) -> np.ndarray:
        """``fn(step)`` of every distinct step, stacked (gather with ``u_of_k``)."""
        return np.array([fn(st) for st in self.uniq])

    def steps_of(self, u: int) -> np.ndarray:
        return np.flatnonzero(self.u_of_k == u)
