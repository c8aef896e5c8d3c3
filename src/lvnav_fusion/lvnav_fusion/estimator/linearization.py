"""The linearized filter about a nominal trajectory (Abbott 1997, Section 2.4, 5.3).

:func:`linearize` gives the sensitivity analysis the filter's per-step matrices from the
very :class:`~lvnav_fusion.estimator.filter_model.FilterModel` the EKF runs (one filter
definition, two uses); the measurement rows are those of every kind the model supports
(``FilterModel.sensors()``), built by the kind's sensor module. The arrays are described
in :mod:`lvnav_fusion.estimator.filter_model`'s docstring.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.estimator.state import State

__all__ = ['Linearization', 'NominalTrajectory', 'PerStep', 'byte_codes', 'linearize']


# --- the linearized filter (Section 2.4, 5.3) -----------------------------------------------
@dataclass(frozen=True)
class NominalTrajectory:
    """Nominal motion sampled every filter period: time (s), speed (m/s), heading (rad,
    clockwise from North) and heading rate (rad/s, clockwise +), arrays of length K."""

    t: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    yaw_rate: np.ndarray

    @classmethod
    def straight(cls, duration_s: float, period_s: float, speed_m_s: float,
                 heading_rad: float = 0.0) -> NominalTrajectory:
        """The thesis's baseline: constant speed on a straight road (Section 5.2.3)."""
        t = np.arange(0.0, duration_s + 0.5 * period_s, period_s)
        return cls(t, np.full(t.size, speed_m_s), np.full(t.size, heading_rad),
                   np.zeros(t.size))


@dataclass(frozen=True)
class Linearization:
    """Per-step matrices of the linearized filter (see the module docstring)."""

    names: tuple[str, ...]
    index: Mapping[str, int]
    period_s: float
    xbar_f: np.ndarray
    Phi_f: PerStep                 # (K-1, n, n) as ``PerStep``: ``Phi_f[k]`` an array
    Q_f: PerStep
    B: PerStep
    Psi_f: float
    H_f: Mapping[str, np.ndarray]
    R_f: Mapping[str, np.ndarray]
    P0_f: np.ndarray
    transition_of_step: np.ndarray | None = None   # (K-1,) index of each step's distinct
    #                                  transition: steps with equal index share Phi, Q, B


def linearize(nominal: NominalTrajectory, cfg: Mapping[str, Any]) -> Linearization:
    """The linearized filter about ``nominal`` (Eq. 2.49-2.53, 5.3-5.35), from the same
    :class:`FilterModel` the EKF runs. Steps of ``nominal.t``; ``dt`` must be > 0."""
    from lvnav_fusion.estimator.filter_model import FilterModel

    model = FilterModel.from_config(cfg)
    t = np.asarray(nominal.t, dtype=float)
    K = t.size
    if K < 2:
        raise ValueError('a nominal trajectory needs at least two samples')
    dts = np.diff(t)
    if np.any(dts <= 0):
        raise ValueError('nominal times must be strictly increasing')
    n = model.n
    xbar = np.zeros((K, n))
    xbar[:, State.V] = nominal.speed
    xbar[:, State.THETA] = nominal.heading
    _integrate_position(model, xbar, nominal.yaw_rate, dts)
    transition_of_step, Phi, Q, B = _transitions(model, xbar, nominal.yaw_rate, dts)
    T = float(np.median(dts))
    H = _Rows(model, nominal, xbar, T)
    R = {name: model.default_R(name) for name in H}
    return Linearization(
        names=model.names, index=dict(model.index), period_s=T, xbar_f=xbar, Phi_f=Phi,
        Q_f=Q, B=B, Psi_f=model.gyro_sample_variance(T), H_f=H, R_f=R,
        P0_f=model.initial_covariance(), transition_of_step=transition_of_step)


def _distinct_inputs(xbar: np.ndarray, yaw_rate: np.ndarray, dts: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps' ``(state without position, rate, dt)``, found for all steps at once (the
    state by its bytes, the rate and ``dt`` as numbers: ``-0.0 == 0.0``): the states with
    the position zeroed, the first step of each distinct input in step order, and each
    step's index into those."""
    K1 = dts.size
    start = xbar[:K1].copy()
    start[:, [State.PX, State.PY]] = 0.0
    of_step = byte_codes(np.column_stack([start, yaw_rate[:K1] + 0.0, dts + 0.0]))
    return start, np.unique(of_step, return_index=True)[1], of_step


def _integrate_position(model: Any, xbar: np.ndarray, yaw_rate: np.ndarray,
                        dts: np.ndarray) -> None:
    """The nominal position (in place): ``FilterModel.propagate`` of each step, once per
    distinct state-without-position, rate and ``dt`` (:func:`_distinct_inputs`). The
    motion does not depend on where the vehicle is: ``propagate`` adds the step's
    displacement to the position, so the displacement from the origin is the same sum
    (bit for bit: ``np.add.accumulate`` adds in step order)."""
    if xbar.shape[0] < 2:
        return
    start, first, of_step = _distinct_inputs(xbar, yaw_rate, dts)
    moves = np.empty((first.size, 2))
    for u, k in enumerate(first):
        step = model.propagate(start[k], float(yaw_rate[k]), float(dts[k]))
        moves[u] = step[State.PX], step[State.PY]
    for j, i in enumerate((State.PX, State.PY)):
        xbar[:, i] = np.add.accumulate(np.concatenate([xbar[:1, i], moves[of_step, j]]))


def _transitions(model: Any, xbar: np.ndarray, yaw_rate: np.ndarray, dts: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``FilterModel.transition`` of every step (Eq. 2.49), computed once per distinct
    :meth:`~FilterModel.transition_point` (a piecewise-constant nominal has a few), which
    is computed once per distinct input (it reads neither position, like ``propagate``:
    :func:`_distinct_inputs`): the index of each step's distinct transition (numbered in
    order of first use), and the per-step ``Phi``, ``Q``, ``B`` (:class:`PerStep`)."""
    _, first, of_input = _distinct_inputs(xbar, yaw_rate, dts)
    index: dict[tuple[float, float, float], int] = {}
    uniq: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    u_of_input = np.empty(first.size, dtype=np.intp)
    for q, k in enumerate(first):
        dt = float(dts[k])
        point = model.transition_point(xbar[k], float(yaw_rate[k]), dt)
        key = (*point, dt)
        u = index.get(key)
        if u is None:
            u = index[key] = len(uniq)
            uniq.append(model.transition_at(*point, dt))
        u_of_input[q] = u
    of_step = u_of_input[of_input]
    Phi, Q, B = (PerStep(np.array([m[i] for m in uniq]), of_step) for i in range(3))
    return of_step, Phi, Q, B


class PerStep:
    """Per-step matrices kept once per distinct one: ``a[k]`` is step ``k``'s (the
    distinct array itself: steps with equal index share it), ``np.asarray(a)`` the
    ``(K-1, ...)`` stack, ``a.shape`` its shape. Saves building (and paging in) the stack
    that a build reads a few entries of."""

    def __init__(self, distinct: np.ndarray, of_step: np.ndarray) -> None:
        self._distinct, self._of_step = distinct, of_step
        self.shape = (of_step.size, *distinct.shape[1:])
        self.dtype = distinct.dtype
        self.ndim = len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, k: Any) -> np.ndarray:
        return self._distinct[self._of_step[k]]

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        out = self._distinct[self._of_step]
        return out if dtype is None else out.astype(dtype)


class _Rows(Mapping):
    """The filter's measurement rows of each kind at every sample (``K x rows x n``),
    computed on first use (an analysis reads only its sensors' kinds); a kind with a
    fixed Jacobian and no per-sample arguments is evaluated once, one with
    ``linear_args`` once per distinct state-without-position and arguments.
    :meth:`codes` numbers each sample's rows by their bytes."""

    def __init__(self, model: Any, nominal: NominalTrajectory, xbar: np.ndarray,
                 T: float) -> None:
        self._args = (model, nominal, xbar, T)
        self._names = model.sensors()
        self._rows: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def _get(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        hit = self._rows.get(name)
        if hit is None:
            if name not in self._names:
                raise KeyError(name)
            hit = self._rows[name] = _rows(*self._args, sensors.kind(name))
        return hit

    def __getitem__(self, name: str) -> np.ndarray:
        return self._get(name)[0]

    def codes(self, name: str) -> np.ndarray:
        """``(K,)`` numbers of the samples' rows of ``name``: equal numbers, equal bytes
        (and the other way round)."""
        return self._get(name)[1]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def byte_codes(a: np.ndarray) -> np.ndarray:
    """``(K,)`` numbers of the rows of ``a`` (``K x ...``) by their bytes, in order of
    first appearance: equal numbers if and only if equal bytes (``-0.0`` is not ``0.0``).
    Runs of equal rows are found first (one comparison with the row before), so a
    piecewise-constant ``a`` sorts a few rows."""
    K = a.shape[0]
    flat = np.ascontiguousarray(a).reshape(K, -1)
    if K == 0 or flat.shape[1] == 0:
        return np.zeros(K, dtype=np.intp)
    bits = flat.view(np.int64) if flat.dtype.itemsize == 8 else flat.view(np.uint8)
    starts = np.flatnonzero(np.r_[True, np.any(bits[1:] != bits[:-1], axis=1)])
    runs = np.ascontiguousarray(flat[starts])
    rows = runs.view(np.dtype((np.void, runs.dtype.itemsize * runs.shape[1]))).ravel()
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return np.repeat(rank[inverse.ravel()], np.diff(np.r_[starts, K]))


def _rows(model: Any, nominal: NominalTrajectory, xbar: np.ndarray, T: float,
          spec: Any) -> tuple[np.ndarray, np.ndarray]:
    """Every sample's rows of ``spec`` and their :func:`byte_codes`."""
    K = xbar.shape[0]
    if spec.fixed_jacobian and spec.linear_kwargs is None and spec.linear_args is None:
        return (np.repeat(spec.measure(model, xbar[0])[1][None], K, axis=0),
                np.zeros(K, dtype=np.intp))
    if spec.linear_args is not None:
        return _distinct_rows(model, nominal, xbar, T, spec)
    rows = []
    for k in range(K):
        kwargs = spec.linear_kwargs(model, nominal, k, T) if spec.linear_kwargs else {}
        rows.append(spec.measure(model, xbar[k], **kwargs)[1])
    out = np.array(rows)
    return out, byte_codes(out)


def _distinct_rows(model: Any, nominal: NominalTrajectory, xbar: np.ndarray, T: float,
                   spec: Any) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a kind whose ``H`` does not read the position (``Kind.linear_args``):
    ``measure`` once per distinct bytes of the state without position and the sample's
    arguments, at the first such sample (the same inputs but the position)."""
    args = spec.linear_args(model, nominal, T)
    start = xbar.copy()
    start[:, [State.PX, State.PY]] = 0.0
    of_sample = byte_codes(np.column_stack([start, *(np.asarray(v, float)
                                                     for v in args.values())]))
    first = np.unique(of_sample, return_index=True)[1]       # code j first at first[j]
    distinct = np.array([spec.measure(model, xbar[k],
                                      **{a: float(v[k]) for a, v in args.items()})[1]
                         for k in first])
    codes = byte_codes(distinct)
    return distinct[of_sample], codes[of_sample]
