"""One point of a sweep: its error budget (and Monte Carlo), as a row; never raises."""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from lvnav_fusion.montecarlo.errors import ERRORS, TRACK_ERRORS, display, output_errors
from lvnav_fusion.montecarlo.run import (
    MonteCarloError,
    ekf_states_batch,
    evaluation_steps,
    simulate_seed,
    state_names,
    step_times,
    true_states,
)
from lvnav_fusion.sweep.grid import PointTask
from lvnav_fusion.sweep.reuse import PointReuse, process_reuse
from lvnav_fusion.sweep.spec import SweepError, _plain

__all__ = ['MC_STATES', 'aggregate_monte_carlo', 'budget_point', 'evaluate_chunk',
           'evaluate_point', 'monte_carlo_errors']



def _top_groups(snap: Mapping[str, Any], n: int) -> dict[str, list[list[Any]]]:
    """Per state, the ``n`` groups with the largest share of the mean square."""
    out = {}
    for state, entry in snap['states'].items():
        ranked = sorted(entry['contributions'].items(), key=lambda kv: -kv[1]['mean_square'])
        out[state] = [[g, c['fraction']] for g, c in ranked[:n]]
    return out


def budget_point(preset: str, overrides: Mapping[str, Any],
                 at: Sequence[float | None] | None,
                 reuse: PointReuse | None = None) -> list[dict[str, Any]]:
    """The ``lvnav budget`` JSON snapshot of one configuration at each requested time.

    One :func:`lvnav_fusion.analysis.budget.compute` (the batched sensitivity analysis of all
    sources) serves every time in ``at``; ``None`` (or an entry ``None``) = the last step.
    ``reuse``: what earlier points computed that this one shares (:mod:`.reuse`: the
    same numbers); None computes everything.
    """
    from lvnav_fusion.analysis.budget import compute, snapshot

    if reuse is None:
        budget = compute(preset, dict(overrides))
    else:
        with reuse.building():
            budget = compute(preset, dict(overrides), analyse=reuse.analyse)
    return [snapshot(budget, at=t) for t in (at if at else (None,))]


#: States the Monte Carlo measures (names and display units of the budget contract).
MC_STATES = TRACK_ERRORS
_MC_UNITS = {state: ERRORS[state] for state in MC_STATES}


def _simulation_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The overrides the simulator takes: all of them (``analysis.*`` keys are schema keys
    like the others; the simulator does not read them)."""
    return dict(overrides)


def monte_carlo_errors(preset: str, overrides: Mapping[str, Any],
                       at: Sequence[float | None] | None, seeds: Sequence[int]
                       ) -> list[dict[str, list[float]]]:
    """EKF errors of seeded simulated drives at the requested times (one dict per seed).

    Each drive is a run of :mod:`lvnav_fusion.montecarlo.run`, the one every Monte Carlo
    of lvnav makes: the simulator with ``run.seed`` = the seed, its records (counted
    odometer pulses, as a user's EKF gets them) through the EKF from its own start-up;
    at the filter step nearest each time of ``at`` (``end``: the last step) the EKF's
    state after every record stamped at or before that step, against the truth at the
    step. The errors are those of :mod:`lvnav_fusion.montecarlo.errors`: cross and along
    track about the true heading (cross positive to the right of travel), speed, heading
    wrapped to [-180, 180) deg; estimate minus truth, display units.
    """
    from lvnav_sim.config import list_presets, load_config

    if preset not in list_presets():
        raise SweepError(f'Monte Carlo needs a land-vehicle preset of lvnav_sim '
                         f'({", ".join(list_presets())}); {preset!r} is not one')
    cfg = load_config(preset, _simulation_overrides(overrides))
    steps = step_times(cfg)
    wanted = [steps[-1] if t is None else float(t) for t in (at if at else (None,))]
    try:
        k = evaluation_steps(steps, wanted)
        names = state_names(cfg)
        chunks = [simulate_seed(cfg, seed) for seed in seeds]
        estimates = ekf_states_batch(cfg, chunks, steps[k])    # one filter over the runs
        out = []
        for chunk, estimate in zip(chunks, estimates, strict=True):
            errors = output_errors(names, estimate, true_states(names, chunk, steps[k]),
                                   MC_STATES)
            errors = display(errors, MC_STATES)
            out.append({'times_s': [float(t) for t in steps[k]],
                        **{s: errors[:, o].tolist() for o, s in enumerate(MC_STATES)}})
    except MonteCarloError as exc:
        raise SweepError(str(exc)) from None
    return out


def aggregate_monte_carlo(runs: Sequence[Mapping[str, Sequence[float]]],
                          seed: int) -> dict[str, Any]:
    """Sample mean and RMS of the errors over the runs, per requested time and state.

    The sample RMS of n Gaussian errors has a relative standard deviation of about
    1/sqrt(2n) (so 7 % at n = 100); ``n`` is reported for that reason.
    """
    times = list(runs[0]['times_s'])
    states = []
    for i in range(len(times)):
        entry = {}
        for state in MC_STATES:
            e = np.array([run[state][i] for run in runs])
            entry[state] = {'unit': _MC_UNITS[state], 'rms': float(np.sqrt(np.mean(e**2))),
                            'mean': float(np.mean(e)), 'n': len(e)}
        states.append(entry)
    return {'runs': len(runs), 'seed': seed, 'times_s': times, 'states': states}


def evaluate_point(task: PointTask,
                   point_fn: Callable[..., list[dict[str, Any]]] | None = None) -> dict[str, Any]:
    """Compute one point; never raises: a failure is returned as the row's error."""
    start, cpu = time.perf_counter(), time.thread_time()
    row: dict[str, Any] = {
        'index': task.point.index, 'id': task.point.id, 'point': _plain(task.point.coords),
        'status': 'ok', 'error': None, 'budget': None, 'top_groups': None,
        'monte_carlo': None, 'budget_s': 0.0, 'elapsed_s': 0.0, 'cpu_s': 0.0,
        'host': _host(),
    }
    try:
        if task.budget:
            t0 = time.perf_counter()
            if point_fn is None:
                snaps = budget_point(task.preset, task.point.overrides, task.at,
                                     process_reuse())
            else:
                snaps = point_fn(task.preset, task.point.overrides, task.at)
            row['budget_s'] = time.perf_counter() - t0
            row['budget'] = snaps
            row['top_groups'] = [_top_groups(s, task.top_groups) for s in snaps]
        if task.monte_carlo_runs:  # in this task (run_sweep farms the runs out instead)
            seeds = range(task.monte_carlo_seed, task.monte_carlo_seed + task.monte_carlo_runs)
            runs = monte_carlo_errors(task.preset, task.point.overrides, task.at, seeds)
            row['monte_carlo'] = aggregate_monte_carlo(runs, task.monte_carlo_seed)
    except Exception as exc:  # a failed point is data, not the end of the sweep
        row['status'] = 'failed'
        row['error'] = {
            'type': type(exc).__name__,
            'message': str(exc),
            'traceback': ''.join(traceback.format_exception(exc)[-3:]),
        }
    row['elapsed_s'] = time.perf_counter() - start
    row['cpu_s'] = time.thread_time() - cpu        # this thread's CPU: the point's own
    return row


def evaluate_chunk(tasks: Sequence[PointTask],
                   point_fn: Callable[..., list[dict[str, Any]]] | None = None
                   ) -> list[dict[str, Any]]:
    """Evaluate several points in one Dask task (amortizes the per-task overhead).

    The longest runs first, so that a shorter point that is a prefix of a longer one
    reuses it (:mod:`.reuse`); the rows come back in the order of ``tasks``.
    """
    order = sorted(range(len(tasks)), key=lambda i: -_run_length(tasks[i]))
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    for i in order:
        rows[i] = evaluate_point(tasks[i], point_fn)
    return rows  # type: ignore[return-value]


def _run_length(task: PointTask) -> float:
    """The point's ``run.duration_s`` override in s (0 without one, or when it is not a
    plain number): an order of evaluation only, never a result (points without the
    override all have the preset's duration)."""
    try:
        return float(task.point.overrides.get('run.duration_s', 0.0))
    except (TypeError, ValueError):
        return 0.0


def _host() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return 'local'


def _failure(exc: BaseException) -> dict[str, str]:
    return {'type': type(exc).__name__, 'message': str(exc),
            'traceback': ''.join(traceback.format_exception(exc)[-3:])}


def _empty_row(task: PointTask) -> dict[str, Any]:
    return {'index': task.point.index, 'id': task.point.id, 'point': _plain(task.point.coords),
            'status': 'ok', 'error': None, 'budget': None, 'top_groups': None,
            'monte_carlo': None, 'budget_s': 0.0, 'elapsed_s': 0.0, 'cpu_s': 0.0,
            'host': 'client'}


def _mc_batch(preset: str, overrides: Mapping[str, Any], at: Sequence[float | None] | None,
              seeds: Sequence[int]) -> tuple[list[dict[str, list[float]]], float]:
    t0 = time.perf_counter()
    return monte_carlo_errors(preset, overrides, at, seeds), time.perf_counter() - t0
