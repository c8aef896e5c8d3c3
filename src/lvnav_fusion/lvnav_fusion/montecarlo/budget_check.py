"""Monte Carlo cross-check of the error budget (issue 4; Abbott 1997, Sections 2.4, 5.3).

N seeded simulator runs of a preset (``lvnav_sim.simulation``, the reference models of
Chapter 3 made to run) go through two filters, and the sample RMS of each budget state
at the requested times is compared with the budget's predicted RMS (``lvnav budget``,
the sensitivity analysis of the same preset):

- ``linearized``: the filter of the budget itself, the filter model linearized about
  the nominal trajectory (:func:`lvnav_fusion.estimator.filter_model.linearize`, Eq. 2.49-2.53,
  5.23, 5.33) with the gains ``K_k`` of the filter's own covariance recursion
  (Eq. 2.6-2.10), driven by the simulated measurements as perturbations about the
  nominal: ``dz_k = z_k - H_f,k xbar_f,k`` (Eq. 2.50's measurement, heading rows
  wrapped), gyro input ``u_k = omega_meas - omega_bar_k`` (Eq. 5.18; the mean of the
  gyro samples over the step, held over ``[t_k, t_k+1)``). It starts at the nominal
  state (``dx_hat(0) = 0``, as the budget's ``x_hat_f(0) = 0``). Its matrices are the
  very ``Step`` objects of :func:`lvnav_fusion.analysis.reference_system.land_vehicle_problem`,
  so the schedule (outages, rates) and ``Phi_f, Q_f, H_f, R_f, B, C_f`` are the budget's.
- ``ekf``: the extended Kalman filter as a user runs it
  (``lvnav_fusion.estimator.fusion.FusionCore``) fed by ``records_from_simulation``; its
  own start-up at the first fixes, or with
  ``ekf_start='nominal'`` at the true state at t = 0 with ``P_f(0)`` as the budget
  assumes). The estimate at a time is the one after every record stamped at or before it.

The odometer (``odometer=``). The simulator counts pulses from a shaft; at the thesis's
exactly constant speed its quantization error is a slow saw-tooth, which is neither of
the budget's reference models (``analysis.odometer_quantization``: Table A.6's white
``S_o/3`` per interval, or independent pulse phases per sample). So by default
(``'model'``) both filters read a count made from the simulated shaft's continuous phase
(``sum dD / S_true``, what the simulator floors) plus the budget's own quantization model,
drawn per seed: ``thesis``, a random walk in the count stepping by ``N(0, 1/9)`` pulses at
each multiple of the filter period ``T`` (white ``S_o/3`` per interval, as Eq. 5.62 with
Table A.6); ``exact``, an independent ``U(0, 1)`` pulse phase at each sample (``d_k /
S_o``, Eq. 3.22-3.25 with independent ``d_k``). Simulator and budget are then the same
model. The EKF accepts whole pulses only, so it reads that count on a finer virtual
encoder, ``M`` counts per pulse (:func:`fine_encoder`: ``S_o / M`` per count, the filter's
``K_S_b`` and quantization fraction rescaled so that every distance, noise and bias term is
the same in metres; ``M`` = 30 at 20 cm, the rounding adds 0.2 % to the quantization
variance); its scale-factor estimate is converted back to m per pulse.
``'counted'`` feeds the simulator's counted pulses (the physical shaft: the documented
speed disagreement), ``'unquantized'`` (linearized filter only) the continuous phase with
the quantization group left out of the prediction.

Errors are estimate minus truth of the budget's outputs, as
:mod:`lvnav_fusion.montecarlo.errors` defines them (cross track positive to the right
of the true heading, which is the nominal heading of the budget's rows ``C_f``), in the
budget's display units (deg, deg/s for heading and gyro bias). Truth
(:func:`lvnav_fusion.montecarlo.run.true_states`): the simulator's trajectory and its
error streams at the step (gyro ``bias``, odometer ``scale_factor_bias``, heading-sensor
``bias``) -- exactly what the budget's ``C_r`` rows add up.

Sampling tolerance. With ``N`` independent runs and zero-mean Gaussian errors of RMS
``sigma``, ``N s^2 / sigma^2 ~ chi2(N)`` where ``s^2`` is the mean of the squared
errors (about zero, not the sample mean). A cell passes when ``s`` lies in
``[sigma sqrt(chi2_{a/2}(N) / N), sigma sqrt(chi2_{1-a/2}(N) / N)]``; the two-sided
false-alarm probability per cell is ``a`` (default :data:`FALSE_ALARM` = 1e-3: with 100
runs the interval is ``[0.774, 1.238] sigma``). Over ``c`` cells the chance that
any fails by chance is at most ``c a`` (Bonferroni), reported as ``family_false_alarm``.
The errors are Gaussian where the sources are (GPS, gyro); the odometer quantization is
not, and see docs/validation.md for where the simulator's odometer is not the budget's.

Modules: :mod:`.run` (one run: simulation, EKF, truth), :mod:`.errors` (each error),
:mod:`.linearized` (the budget's linearized filter and its :class:`Plan`),
:mod:`.odometer` (the quantization model, the fine encoder), this one (seeds, workers,
the chi-square comparison), :mod:`.ekf_consistency` (NEES/NIS and accuracy of the EKF).
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lvnav_fusion.montecarlo.errors import display, output_errors
from lvnav_fusion.montecarlo.linearized import (
    Plan,
    _split,
    build_plan,
    default_times,
    linearized_run,
    linearized_runs,
)
from lvnav_fusion.montecarlo.odometer import fine_encoder, model_quantized_counts, with_counts
from lvnav_fusion.montecarlo.run import (
    MonteCarloError,
    ekf_states,
    ekf_states_batch,
    simulate_seed,
    true_states,
)

__all__ = [
    'EKF_STARTS',
    'FALSE_ALARM',
    'FILTERS',
    'ODOMETERS',
    'QUANTIZATION_GROUP',
    'MonteCarloError',
    'Plan',
    'build_plan',
    'chi2_interval',
    'compare',
    'default_times',
    'ekf_run',
    'ekf_runs',
    'failures',
    'fine_encoder',
    'linearized_run',
    'linearized_runs',
    'model_quantized_counts',
    'run_seeds',
    'select',
    'to_markdown',
]

#: Two-sided false-alarm probability of one cell's chi-square test.
FALSE_ALARM = 1e-3
#: The two filters of the cross-check.
FILTERS = ('linearized', 'ekf')

#: Odometer input of the filters: the shaft's phase with the budget's quantization model
#: (default), the simulator's counted pulses, or (linearized filter only) the shaft's
#: continuous phase without quantization.
ODOMETERS = ('model', 'counted', 'unquantized')
#: The budget group that ``odometer='unquantized'`` leaves out of the prediction.
QUANTIZATION_GROUP = 'odometer quantization noise'
#: How the EKF starts: its own start-up, or at the nominal state as the budget assumes.
EKF_STARTS = ('fix', 'nominal')
#: Runs of one task (one batch of the vectorized EKF) at most.
BATCH_RUNS = 100


def chi2_interval(runs: int, false_alarm: float = FALSE_ALARM) -> tuple[float, float]:
    """``(lo, hi)`` with ``P(lo <= s / sigma <= hi) = 1 - false_alarm`` for the RMS ``s``
    of ``runs`` zero-mean Gaussian errors of RMS ``sigma`` (``runs s^2/sigma^2 ~
    chi2(runs)``)."""
    from scipy.stats import chi2

    if runs < 1:
        raise MonteCarloError(f'runs must be >= 1, got {runs}')
    if not 0.0 < false_alarm < 1.0:
        raise MonteCarloError(f'false_alarm must be in (0, 1), got {false_alarm}')
    lo, hi = chi2.ppf([false_alarm / 2.0, 1.0 - false_alarm / 2.0], runs)
    return math.sqrt(lo / runs), math.sqrt(hi / runs)


def _errors(plan: Plan, estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Output errors (E x s, display units) of filter-state estimates (E x m)."""
    errors = output_errors(plan.names, estimates, truth, plan.outputs)
    return display(errors, plan.outputs, dict(zip(plan.outputs, plan.scale, strict=True)))


def _ekf_setup(plan: Plan, start: str, fine: int) -> tuple[Any, tuple | None]:
    """The EKF's configuration (the fine encoder's with ``fine`` counts a pulse) and
    start (``start='nominal'``: the nominal state at the first step) of :func:`ekf_run`."""
    if start not in EKF_STARTS:
        raise MonteCarloError(f'unknown EKF start {start!r}; known: {", ".join(EKF_STARTS)}')
    cfg = plan.cfg
    if fine != 1:
        M, over = fine_encoder(cfg)
        if fine != M:
            raise MonteCarloError(f'the fine encoder has {M} counts a pulse, not {fine}')
        if cfg['filter.odometer_quantization_model'] == 'phase':
            raise MonteCarloError("the EKF's phase odometer model needs whole pulses: use "
                                  "odometer='counted' with filter.odometer_quantization_model"
                                  ': phase')
        cfg = cfg.replace(**over)
    begin = (plan.times[0], plan.xbar[0].copy()) if start == 'nominal' else None
    return cfg, begin


def _per_pulse(plan: Plan, states: np.ndarray, fine: int) -> np.ndarray:
    """The fine encoder's scale-factor estimate (m per count) back in m per pulse."""
    if fine != 1 and 'odo_sf_bias' in plan.names:
        states[..., plan.names.index('odo_sf_bias')] *= fine
    return states


def ekf_run(plan: Plan, chunk, start: str = 'fix', fine: int = 1) -> np.ndarray:
    """The EKF (``FusionCore``) on one simulated run: its state (E x m) after every
    record stamped at or before each evaluation time (:func:`.run.ekf_states`).

    ``start='fix'``: the EKF's own start-up (first fix, heading from the course between
    fixes ``fusion.init_distance_m`` apart, speed from the last odometer interval), as a
    user runs it. ``start='nominal'``: started at t = 0 at the nominal (= true) state with
    the filter's ``P_f(0)``, the budget's assumption (``x_hat_f(0) = 0``). ``fine``: the
    chunk's odometer counts are those of :func:`fine_encoder` with ``fine`` counts a pulse.
    """
    cfg, begin = _ekf_setup(plan, start, fine)
    return _per_pulse(plan, ekf_states(cfg, chunk, plan.times[plan.eval_steps], start=begin),
                      fine)


def ekf_runs(plan: Plan, chunks: Sequence[Any], start: str = 'fix',
             fine: int = 1) -> np.ndarray:
    """:func:`ekf_run` of every chunk (R x E x m), the EKF vectorized over the runs
    (:func:`.run.ekf_states_batch`: the same numbers)."""
    cfg, begin = _ekf_setup(plan, start, fine)
    return _per_pulse(plan, ekf_states_batch(cfg, chunks, plan.times[plan.eval_steps],
                                             start=begin), fine)


def _simulate(plan: Plan, seed: int):
    return simulate_seed(plan.cfg, seed)


_PLANS: dict[Any, Plan] = {}


def _plan_cached(preset: str, overrides: Mapping[str, Any], at: Sequence[float]) -> Plan:
    key = (preset, tuple(sorted((k, repr(v)) for k, v in overrides.items())), tuple(at))
    if key not in _PLANS:
        _PLANS.clear()
        _PLANS[key] = build_plan(preset, overrides, at)
    return _PLANS[key]



def _seed_errors(plan: Plan, seeds: Sequence[int], filters: Sequence[str], ekf_start: str,
                 odometer: str, batched: bool = True) -> dict[str, list[np.ndarray]]:
    """The runs of ``seeds`` through each filter: errors (E x s, display units) per seed;
    each filter vectorized over all of them (:func:`linearized_runs`, :func:`ekf_runs`;
    ``batched=False``: one run after the other, the same numbers)."""
    out: dict[str, list[np.ndarray]] = {f: [] for f in filters}
    chunks, ekf_chunks, truths, fine = [], [], [], 1
    for seed in seeds:
        chunk = _simulate(plan, seed)
        ekf_chunk = chunk
        if odometer == 'model' and chunk.odometer is not None:
            counts = model_quantized_counts(plan.cfg, chunk, seed)
            chunk = with_counts(chunk, counts)
            if 'ekf' in filters:
                fine = fine_encoder(plan.cfg)[0]
                ekf_chunk = with_counts(chunk, np.round(counts * fine).astype(np.int64))
        chunks.append(chunk)
        ekf_chunks.append(ekf_chunk)
        truths.append(true_states(plan.names, chunk, plan.times[plan.eval_steps]))
    if 'linearized' in filters:
        states = (linearized_runs(plan, chunks, odometer) if batched else
                  [linearized_run(plan, c, odometer) for c in chunks])
        out['linearized'] = [_errors(plan, x, truth)
                             for x, truth in zip(states, truths, strict=True)]
    if 'ekf' in filters:
        states = (ekf_runs(plan, ekf_chunks, ekf_start, fine) if batched else
                  [ekf_run(plan, c, ekf_start, fine) for c in ekf_chunks])
        out['ekf'] = [_errors(plan, x, truth) for x, truth in zip(states, truths, strict=True)]
    return out


def _task(args: tuple) -> dict[str, list]:
    preset, overrides, at, seeds, filters, ekf_start, odometer, batched = args
    plan = _plan_cached(preset, overrides, at)
    return _seed_errors(plan, seeds, filters, ekf_start, odometer, batched)


def run_seeds(preset: str, seeds: Sequence[int], at: Sequence[float],
              overrides: Mapping[str, Any] | None = None,
              filters: Sequence[str] = FILTERS, processes: int = 1,
              ekf_start: str = 'fix', odometer: str = 'model',
              batched: bool = True) -> dict[str, np.ndarray]:
    """Errors per filter: arrays (runs x times x outputs), display units, seed order
    (``batched=False``: the EKF one run after the other instead of vectorized over the
    runs; the same numbers, the baseline of ``make bench``)."""
    overrides = dict(overrides or {})
    for f in filters:
        if f not in FILTERS:
            raise MonteCarloError(f'unknown filter {f!r}; known: {", ".join(FILTERS)}')
    if processes < 1:
        raise MonteCarloError(f'processes must be >= 1, got {processes}')
    if ekf_start not in EKF_STARTS:
        raise MonteCarloError(f'unknown EKF start {ekf_start!r}; known: {", ".join(EKF_STARTS)}')
    if odometer not in ODOMETERS:
        raise MonteCarloError(f'unknown odometer {odometer!r}; known: {", ".join(ODOMETERS)}')
    if odometer == 'unquantized' and 'ekf' in filters:
        raise MonteCarloError("odometer='unquantized' is a diagnostic of the linearized filter "
                              'only (the EKF reads counted pulses)')
    _plan_cached(preset, overrides, at)            # validate here, before any worker
    seeds = [int(s) for s in seeds]
    # one batch of runs per process (the EKF is vectorized over a task's runs), at most
    # BATCH_RUNS a task (memory: a task holds its runs' simulations)
    n_chunks = max(1, min(len(seeds), max(processes, -(-len(seeds) // BATCH_RUNS))))
    parts = [seeds[i::n_chunks] for i in range(n_chunks)]
    tasks = [(preset, overrides, tuple(at), part, tuple(filters), ekf_start, odometer,
              batched) for part in parts if part]
    if processes == 1 or len(tasks) == 1:
        results = [_task(a) for a in tasks]
    else:
        # fork: the workers inherit the plan built above (and no __main__ re-import)
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context('fork' if 'fork' in methods else 'spawn')
        with ctx.Pool(processes=processes) as pool:
            results = pool.map(_task, tasks)
    out = {}
    for f in filters:
        by_seed = {}
        for part, res in zip(parts, results, strict=True):
            for s, e in zip(part, res[f], strict=True):
                by_seed[s] = e
        out[f] = np.array([by_seed[s] for s in seeds])
    return out


# --- comparison --------------------------------------------------------------------------------
def _cells(plan: Plan, snaps: Sequence[Mapping[str, Any]], errs: Mapping[str, np.ndarray],
           filters: Sequence[str], odometer: str, interval: tuple[float, float],
           runs: int) -> list[dict[str, Any]]:
    """One comparison cell per filter, evaluation time and output."""
    lo, hi = interval
    cells = []
    for f in filters:
        e = errs[f]
        for ti, k in enumerate(plan.eval_steps):
            for o, state in enumerate(plan.outputs):
                entry = snaps[ti]['states'][state]
                ms = entry['mean_square']
                if odometer == 'unquantized':
                    q = entry['contributions'].get(QUANTIZATION_GROUP)
                    ms -= q['mean_square'] if q else 0.0
                pred = math.sqrt(max(ms, 0.0))
                col = e[:, ti, o]
                s = float(np.sqrt(np.mean(col**2)))
                ok = pred > 0 and lo * pred <= s <= hi * pred
                cells.append({
                    'filter': f, 'state': state, 'unit': plan.units[o],
                    'time_s': float(plan.times[k]), 'predicted_rms': pred,
                    'filter_rms': math.sqrt(max(snaps[ti]['states'][state]
                                                ['filter_mean_square'], 0.0)),
                    'sample_rms': s, 'sample_mean': float(np.mean(col)),
                    'ratio': s / pred if pred > 0 else math.nan,
                    'interval': [lo * pred, hi * pred], 'pass': bool(ok), 'n': runs})
    return cells


def compare(preset: str, runs: int, at: Sequence[float] | None = None,
            overrides: Mapping[str, Any] | None = None, first_seed: int = 1,
            filters: Sequence[str] = FILTERS, processes: int = 1,
            false_alarm: float = FALSE_ALARM, ekf_start: str = 'fix',
            odometer: str = 'model') -> dict[str, Any]:
    """Sample RMS over ``runs`` seeds against the budget's predicted RMS, per filter,
    state and time; the JSON of ``lvnav montecarlo``. With ``odometer='unquantized'``
    (linearized filter only) the prediction leaves out the budget's group
    ``odometer quantization noise`` (the contributions add, Section 2.2)."""
    import time

    from lvnav_fusion.analysis.budget import BudgetError, compute, snapshot

    overrides = dict(overrides or {})
    if runs < 2:
        raise MonteCarloError(f'runs must be >= 2, got {runs}')
    if at is None:
        sysk, _ = _split(overrides)
        from lvnav_sim.config import list_presets, load_config
        if preset not in list_presets():
            raise MonteCarloError(f'unknown preset {preset!r}; the Monte Carlo needs a '
                                  f'land-vehicle preset: {", ".join(list_presets())}')
        at = default_times(load_config(preset, overrides=sysk))
    at = [float(a) for a in at]
    plan = _plan_cached(preset, overrides, at)
    try:
        budget = compute(preset, overrides)
        snaps = [snapshot(budget, at=float(plan.times[k])) for k in plan.eval_steps]
    except BudgetError as exc:
        raise MonteCarloError(str(exc)) from None
    t0 = time.perf_counter()
    errs = run_seeds(preset, range(first_seed, first_seed + runs), at, overrides, filters,
                     processes, ekf_start, odometer)
    elapsed = time.perf_counter() - t0
    lo, hi = chi2_interval(runs, false_alarm)
    cells = _cells(plan, snaps, errs, filters, odometer, (lo, hi), runs)
    return {
        'preset': preset, 'overrides': {k: repr(v) if not isinstance(v, int | float | str)
                                        else v for k, v in overrides.items()},
        'runs': runs, 'first_seed': first_seed, 'times_s': [float(plan.times[k])
                                                            for k in plan.eval_steps],
        'false_alarm_per_cell': false_alarm, 'interval_ratio': [lo, hi],
        'family_false_alarm': min(1.0, false_alarm * len(cells)),
        'elapsed_s': elapsed, 'processes': processes, 'ekf_start': ekf_start,
        'odometer': odometer,
        'cells': cells,
        'test': ('runs * s^2 / sigma^2 ~ chi2(runs) for zero-mean Gaussian errors; pass '
                 'when s is inside sigma * [sqrt(chi2_{a/2}/runs), sqrt(chi2_{1-a/2}/runs)]'),
    }


def select(result: Mapping[str, Any], filt: str, states: Sequence[str]) -> list[dict[str, Any]]:
    """The cells of a :func:`compare` result of filter ``filt`` and the given states."""
    return [c for c in result['cells'] if c['filter'] == filt and c['state'] in states]


def failures(cells: Sequence[Mapping[str, Any]]) -> list[tuple[str, float, float]]:
    """``(state, time, ratio)`` of every cell that does not pass."""
    return [(c['state'], c['time_s'], round(c['ratio'], 3)) for c in cells if not c['pass']]


def to_markdown(result: Mapping[str, Any]) -> str:
    """The comparison as a Markdown table (one row per filter, state and time)."""
    lines = [f"Monte Carlo `{result['preset']}`: {result['runs']} runs (seeds "
             f"{result['first_seed']}-{result['first_seed'] + result['runs'] - 1}), "
             f"interval {result['interval_ratio'][0]:.3f}-{result['interval_ratio'][1]:.3f}"
             f" x predicted (false alarm {result['false_alarm_per_cell']:g} per cell)", '',
             '| filter | state | time (s) | predicted RMS | sample RMS | ratio | interval | '
             'pass | N |', '| --- | --- | ---: | ---: | ---: | ---: | --- | --- | ---: |']
    for c in result['cells']:
        lines.append(
            f"| {c['filter']} | {c['state']} ({c['unit']}) | {c['time_s']:g} | "
            f"{c['predicted_rms']:.4g} | {c['sample_rms']:.4g} | {c['ratio']:.3f} | "
            f"{c['interval'][0]:.4g}-{c['interval'][1]:.4g} | "
            f"{'pass' if c['pass'] else 'FAIL'} | {c['n']} |")
    return '\n'.join(lines) + '\n'
