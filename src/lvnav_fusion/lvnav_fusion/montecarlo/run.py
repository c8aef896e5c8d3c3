"""One Monte Carlo run, one definition (Abbott 1997, Sections 2.4, 5.3).

A *run* of a configuration and a seed is the simulator's drive of that configuration
with ``run.seed`` = the seed (:func:`simulate_seed`), a filter over its records, and the
filter's state compared with the truth at *evaluation times*: filter steps
(:func:`evaluation_steps`, the nearest step to each requested time, as the budget's
snapshots), the estimate being the state after every record stamped at or before the
time (:func:`ekf_states`), the truth the simulator's trajectory and error streams at that
very time (:func:`true_states`). The errors are those of
:mod:`lvnav_fusion.montecarlo.errors`. The budget check, the EKF consistency check and
the sweep all run this; :func:`ekf_states_batch` is :func:`ekf_states` of many runs at once
(the filters vectorized over the runs, :mod:`lvnav_fusion.montecarlo.batch_fusion`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lvnav_fusion.errors import LvnavFusionError

__all__ = ['MonteCarloError', 'ekf_states', 'ekf_states_batch', 'evaluation_steps',
           'sample_index', 'simulate_seed', 'state_names', 'step_times', 'true_states']


class MonteCarloError(LvnavFusionError):
    """A Monte Carlo request that cannot be served (preset, time, sensor set): the one
    error class of :mod:`lvnav_fusion.montecarlo`."""


def simulate_seed(cfg, seed: int):
    """The simulator's drive of ``cfg`` with ``run.seed = seed`` (``lvnav_sim.simulation``)."""
    from lvnav_sim.simulation import simulate

    return simulate(cfg.replace(**{'run.seed': int(seed)}))


def step_times(cfg: Mapping[str, Any]) -> np.ndarray:
    """The filter steps of a run, as the budget's: ``k T``, ``k = 0 .. round(D / T)``."""
    T = float(cfg['run.filter_period_s'])
    return np.arange(round(float(cfg['run.duration_s']) / T) + 1) * T


def state_names(cfg: Mapping[str, Any]) -> tuple[str, ...]:
    """The names of the EKF's state vector for ``cfg`` (the order of :func:`ekf_states`)."""
    from lvnav_fusion.estimator.filter_model import FilterModel

    return tuple(FilterModel.from_config(cfg).names)


def evaluation_steps(times: np.ndarray, at: Sequence[float]) -> list[int]:
    """Index of the filter step nearest to each requested time in ``at`` (the step
    times ``times``); a time outside the run raises :class:`MonteCarloError`."""
    out = []
    for want in at:
        if want < times[0] - 1e-9 or want > times[-1] + 1e-9:
            raise MonteCarloError(f'time {want:g} s is outside the run [0, {times[-1]:g}] s')
        out.append(int(np.argmin(np.abs(times - want))))
    return out


def sample_index(stream_t: np.ndarray, t: np.ndarray, what: str) -> np.ndarray:
    """Indices of the samples of a stream stamped exactly at ``t`` (to 1 us)."""
    i = np.clip(np.searchsorted(stream_t, t - 1e-6), 0, len(stream_t) - 1)
    if np.any(np.abs(stream_t[i] - t) > 1e-6):
        bad = t[np.abs(stream_t[i] - t) > 1e-6][0]
        raise MonteCarloError(f'the simulated {what} has no sample at t = {bad:g} s (its '
                       'rate must be a multiple of the filter rate)')
    return i


def true_states(names: Sequence[str], chunk, t: np.ndarray) -> np.ndarray:
    """True values in filter-state coordinates ``names`` at the times ``t`` (E x m):
    position, speed, heading from the trajectory; gyro bias, odometer scale-factor bias,
    heading-sensor biases from the error streams. States the truth does not define stay 0."""
    idx = {n: i for i, n in enumerate(names)}
    out = np.zeros((len(t), len(names)))
    tr = chunk.truth
    i = sample_index(tr.t, t, 'truth')
    out[:, idx['px']], out[:, idx['py']] = tr.x[i], tr.y[i]
    out[:, idx['V']], out[:, idx['theta']] = tr.speed[i], tr.heading[i]
    gy = chunk.gyro
    if 'gyro_bias' in idx:
        out[:, idx['gyro_bias']] = gy.bias[sample_index(gy.t, t, 'gyro')]
    if 'odo_sf_bias' in idx and chunk.odometer is not None:
        o = chunk.odometer
        out[:, idx['odo_sf_bias']] = o.scale_factor_bias[sample_index(o.t, t, 'odometer')]
    for name, state in (('compass', 'compass_bias'), ('gps_heading', 'gps_heading_bias')):
        s = getattr(chunk, name)
        if s is not None and state in idx:
            out[:, idx[state]] = s.bias[sample_index(s.t, t, name)]
    return out


def ekf_states(cfg: Mapping[str, Any], chunk, times: np.ndarray,
               start: tuple[float, np.ndarray] | None = None) -> np.ndarray:
    """The EKF (``FusionCore``) over the run's records (``records_from_simulation``): its
    state (E x m) after every record stamped at or before each time of ``times``.

    ``start``: ``(t0, x0)`` to start the filter there (with its ``P_f(0)``); default its
    own start-up at the first fixes, as a user runs it.
    """
    from lvnav_fusion.estimator.fusion import FusionCore, records_from_simulation

    core = FusionCore(cfg)
    if start is not None:
        core.initialize(float(start[0]), np.array(start[1], float))
    order = np.argsort(times)
    out: np.ndarray | None = None
    j = 0

    def take(limit: float) -> None:
        nonlocal j, out
        while j < len(order) and times[order[j]] < limit - 1e-9:
            est = core.estimate()
            if est is None:
                raise MonteCarloError(f'the EKF had not started by t = {times[order[j]]:g} s')
            if out is None:
                out = np.full((len(times), len(est.x)), np.nan)
            out[order[j]] = est.x
            j += 1

    for meas in records_from_simulation(chunk, cfg):
        take(meas.stamp)
        if j == len(order):
            break
        core.push(meas)
    take(math.inf)
    return out if out is not None else np.zeros((0, 0))


def ekf_states_batch(cfg: Mapping[str, Any], chunks: Sequence[Any], times: np.ndarray,
                     start: tuple[float, np.ndarray] | None = None) -> np.ndarray:
    """:func:`ekf_states` of every run of ``chunks`` (R x E x m), the same numbers (a test
    compares them to 1e-9) from one filter vectorized over the runs
    (:class:`~lvnav_fusion.montecarlo.batch_fusion.BatchFusion`): each run's own core until
    all have started and are in step, then the batch. Runs the batch cannot follow
    (another record schedule, a record the core would reject, a count going backwards)
    go through :func:`ekf_states` one at a time."""
    from lvnav_fusion.montecarlo.batch_fusion import sim_streams

    times = np.asarray(times, float)
    out: list[np.ndarray | None] = [None] * len(chunks)
    streams = sim_streams(cfg, chunks) if len(times) else None
    if streams is not None:
        runs = np.flatnonzero(streams.regular)
        if runs.size:
            states, departed = _batched_states(cfg, streams.select(runs), times, start)
            for k, i in enumerate(runs):
                if not departed[k]:
                    out[i] = states[k]
    for i, chunk in enumerate(chunks):
        if out[i] is None:
            out[i] = ekf_states(cfg, chunk, times, start)
    return np.array(out)


def _batched_states(cfg: Mapping[str, Any], streams, times: np.ndarray,
                    start: tuple[float, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """The states (R x E x m) of the runs of ``streams`` at ``times`` and the runs the
    batch did not follow (R,): :func:`ekf_states`'s loop, records applied to each run's
    core until they are in step, then to one ``BatchFusion``."""
    from lvnav_fusion.estimator.fusion import FusionCore
    from lvnav_fusion.montecarlo.batch_fusion import BatchFusion, apply_record

    R = len(streams.regular)
    cores = [FusionCore(cfg) for _ in range(R)]
    if start is not None:
        for core in cores:
            core.initialize(float(start[0]), np.array(start[1], float))
    order = np.argsort(times)
    out = np.full((R, len(times), cores[0].model.n), np.nan)
    batch: BatchFusion | None = None
    j = 0

    def take(limit: float) -> None:
        nonlocal j
        while j < len(order) and times[order[j]] < limit - 1e-9:
            if batch is not None:
                out[:, order[j]] = batch.estimate()[1]
            else:
                for k, core in enumerate(cores):
                    est = core.estimate()
                    if est is None:
                        raise MonteCarloError(
                            f'the EKF had not started by t = {times[order[j]]:g} s')
                    out[k, order[j]] = est.x
            j += 1

    with np.errstate(all='ignore'):      # a run the batch leaves may go non-finite
        for r, stamp in enumerate(streams.stamps):
            take(float(stamp))
            if j == len(order):
                break
            batch = apply_record(batch, cores, streams, r)
        take(math.inf)
    departed = batch.departed if batch is not None else np.zeros(R, bool)
    return out, departed
