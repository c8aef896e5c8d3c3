"""Monte Carlo of the EKF over the offline simulator: consistency (NEES/NIS) and the
steady-state cross-track error of the thesis baseline (Table 6.1).

    lvnav montecarlo --check consistency --preset sa-off --runs 100 --duration 300 --json -
    lvnav montecarlo --check accuracy --preset sa-off --runs 30 --duration 900 --json -

*Consistency* uses :func:`matched_overrides`: the reference configured equal to the
filter where the thesis's two models differ (Section 5.3 vs 5.4): the filter's gyro
bias is a random walk with the initial variance of the reference's constant plus drift;
its acceleration model nearly off (the true acceleration is zero on the straight road);
its odometer noise the RMS of the real quantization error, ``S_o / sqrt(6)`` for the
white model, and the filter's odometer model the pulse phase (``filter.
odometer_quantization_model: phase``: the simulator counts pulses, so consecutive
intervals share a phase; ``--odometer-model white`` keeps Eq. 5.28's white noise). NEES is
taken over the states the truth defines: ``px, py, V, theta, gyro_bias, odo_sf_bias``
and the total GPS bias per axis (``H_bias x``).

*Accuracy* runs the presets as they are (filter Tables A.1-A.3, reference A.4-A.6).
Cross track is :mod:`lvnav_fusion.montecarlo.errors`'s (about the true heading; on the
presets' road due North it is the East error).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.fusion import FusionCore, records_from_simulation
from lvnav_fusion.estimator.innovation import nis_per_dim
from lvnav_fusion.montecarlo.batch_fusion import BatchFusion, apply_record, sim_streams
from lvnav_fusion.montecarlo.errors import track_errors
from lvnav_fusion.montecarlo.run import simulate_seed
from lvnav_sim.frames import wrap_angle

__all__ = ['RunResult', 'accuracy', 'consistency', 'matched_overrides', 'run_batch', 'run_once']


def matched_overrides() -> dict[str, Any]:
    """Configuration edits that make the reference and the filter agree (module doc)."""
    total_bias_var = 1.39e-6 + 2.94e-17 / (4 * 2.98e-4**3)
    return {
        'filter.initial.gyro_bias_rms_rad_s': math.sqrt(total_bias_var),
        'filter.acceleration_psd': 1e-6,
        'filter.initial.acceleration_rms_m_s2': 0.01,
        'filter.odometer_quantization_noise_fraction': 1.0 / math.sqrt(6.0),
        'filter.odometer_quantization_model': 'phase',
        # the filter's gyro noise = the reference's (the thesis filter assumes more: the
        # schema's reading of Table A.3); its random-walk bias psd as measured before the
        # schema read Table A.1 in V^2/s (the bias models cannot be matched anyway)
        'filter.gyro_noise_rms_rad_s': 4.71e-4,
        'filter.gyro_bias_psd': 2.0821e-11,
        'gyro.scale_factor_error_fraction': 0.0,
        'truth.errors_rate_hz': 10.0,
    }


@dataclass
class RunResult:
    """One run: evaluation times, NEES (dof ``nees_dof``), cross/along-track errors and
    the filter's cross-track sigma (:mod:`lvnav_fusion.montecarlo.errors`, about the true
    heading), and NIS per sensor at each update (``nis[sensor] -> (stamps, nis/dim)``)."""

    t: np.ndarray
    nees: np.ndarray
    nees_dof: int
    cross_track_error: np.ndarray
    along_track_error: np.ndarray
    cross_track_sigma: np.ndarray
    nis: dict[str, tuple[np.ndarray, np.ndarray]]
    counts: dict[str, Any]
    z2: np.ndarray | None = None        # (K, dof) squared errors / own variances
    components: tuple[str, ...] = ()
    nees_no_odometer: np.ndarray | None = None   # NEES without V and odo_sf_bias


#: The states the truth defines, in NEES order (then the total GPS bias per axis).
_KINEMATIC = ('px', 'py', 'V', 'theta', 'gyro_bias', 'odo_sf_bias')


def _nees_rows(model: FilterModel) -> tuple[np.ndarray, tuple[str, ...]]:
    """``J`` (dof x n): the combinations of the state the truth defines, and their names."""
    idx = model.index
    rows, names = [], []
    for name in _KINEMATIC:
        if name in idx:
            row = np.zeros(model.n)
            row[idx[name]] = 1.0
            rows.append(row)
            names.append(name)
    if model.gps_mode:
        _, Hg = model.measure('gps', np.zeros(model.n))
        for axis, name in enumerate(('gps_bias_east', 'gps_bias_north')):
            row = Hg[axis].copy()
            row[:2] = 0.0
            rows.append(row)
            names.append(name)
    return np.array(rows), tuple(names)


def _true_matrix(chunk, components: Sequence[str], t: np.ndarray) -> np.ndarray:
    """The true value of each NEES component (columns) at the times ``t`` (rows):
    trajectory at the sample at ``t``, error streams at their last sample up to ``t``."""
    truth, ev = chunk.truth, chunk.errors.values
    k = np.searchsorted(truth.t, t - 1e-9)
    streams = {'gyro_bias': 'gyro.bias_rad_s',
               'odo_sf_bias': 'odometer.scale_factor_bias_m_per_pulse',
               'gps_bias_east': 'gps.bias_east_m', 'gps_bias_north': 'gps.bias_north_m'}
    kinematic = {'px': truth.x, 'py': truth.y, 'V': truth.speed, 'theta': truth.heading}
    i = np.maximum(np.searchsorted(chunk.errors.t, t + 1e-9, side='right') - 1, 0)
    cols = [np.asarray(kinematic[c])[k] if c in kinematic else np.asarray(ev[streams[c]])[i]
            for c in components]
    return np.stack(cols, axis=1) if cols else np.zeros((len(t), 0))


def _quadratic(e: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``e_k^T C_k^-1 e_k`` for every row ``k``."""
    if not len(e):
        return np.zeros(0)
    return np.einsum('ki,ki->k', e, np.linalg.solve(C, e[..., None])[..., 0])


def _result(chunk, model: FilterModel, t: np.ndarray, X: np.ndarray, P: np.ndarray,
            nis: dict[str, tuple[np.ndarray, np.ndarray]], counts: dict[str, Any]) -> RunResult:
    """One run's figures from its estimates ``X`` (K x n), ``P`` (K x n x n) at the
    evaluation times ``t``: NEES over the quantities the truth defines (``J x`` against
    the truth, heading wrapped), squared errors over their own variances, NEES without
    ``V`` and ``odo_sf_bias``, cross/along-track errors and the cross-track sigma about
    the true heading (:mod:`lvnav_fusion.montecarlo.errors`)."""
    J, components = _nees_rows(model)
    true = _true_matrix(chunk, components, t)
    e = X.reshape(len(t), model.n) @ J.T - true
    e[:, 3] = wrap_angle(e[:, 3])
    C = J @ P.reshape(len(t), model.n, model.n) @ J.T
    keep = [i for i, c in enumerate(components) if c not in ('V', 'odo_sf_bias')]
    cross, along = track_errors(e[:, 0], e[:, 1], true[:, 3])
    normal = np.stack([np.cos(true[:, 3]), -np.sin(true[:, 3])], axis=1)
    sigma = np.sqrt(np.einsum('ki,kij,kj->k', normal, C[:, :2, :2], normal))
    return RunResult(t, _quadratic(e, C), J.shape[0], cross, along, sigma, nis, counts,
                     e**2 / np.diagonal(C, axis1=1, axis2=2), components,
                     _quadratic(e[:, keep], C[:, keep][:, :, keep]))


def _start(core: FusionCore, chunk, meas, rng: np.random.Generator, heading_rms: float,
           speed_rms: float) -> None:
    """Start at the fix ``meas`` with the true heading and speed plus a draw of their
    initial errors (heading first)."""
    truth = chunk.truth
    k = int(np.searchsorted(truth.t, meas.stamp - 1e-9))
    core.start_at_fix(meas, truth.heading[k] + rng.normal(0.0, heading_rms), heading_rms**2,
                      speed=truth.speed[k] + rng.normal(0.0, speed_rms))


def _evaluate(next_eval: float, stamp: float, period: float, estimate, samples: list) -> float:
    """Before a record at ``stamp`` past the next evaluation time: take the estimate
    (``(t, x, P)``; it propagates the covariance) if it is at that time; the next time."""
    if stamp > next_eval + 1e-9:
        est = estimate()
        if est is not None and abs(est[0] - next_eval) < 1e-6:
            samples.append(est)
        while next_eval < stamp - 1e-9:
            next_eval += period
    return next_eval


def _start_rms(model: FilterModel, start_heading_rms_rad: float | None) -> tuple[float, float]:
    sh = model.initial_rms['theta'] if start_heading_rms_rad is None else start_heading_rms_rad
    return sh, model.initial_rms['V']


def run_once(cfg: Mapping[str, Any], eval_period_s: float = 1.0,
             start_heading_rms_rad: float | None = None) -> RunResult:
    """Simulate one run of ``cfg`` and fuse it; the filter starts at the first fix with
    the true heading plus a draw of its initial heading error (a heading sensor at
    start-up), the true speed plus a draw of the initial speed error. Evaluated every
    ``eval_period_s`` after the start: the state after every record stamped at or before
    the time (:mod:`lvnav_fusion.montecarlo.run`)."""
    chunk = simulate_seed(cfg, int(cfg['run.seed']))
    model = FilterModel.from_config(cfg)
    core = FusionCore(cfg, model)
    rng = np.random.default_rng(10_000 + int(cfg['run.seed']))
    sh, sv = _start_rms(model, start_heading_rms_rad)
    samples: list = []

    def estimate():
        est = core.estimate()
        return None if est is None else (est.stamp, est.x, est.P)

    next_eval = None
    for meas in records_from_simulation(chunk, cfg):
        if next_eval is None:
            if meas.kind == 'gps':
                _start(core, chunk, meas, rng, sh, sv)
                next_eval = meas.stamp + eval_period_s
            else:
                core.push(meas)
            continue
        next_eval = _evaluate(next_eval, meas.stamp, eval_period_s, estimate, samples)
        core.push(meas)
    core.flush()
    t = np.array([s[0] for s in samples])
    return _result(chunk, model, t, np.array([s[1] for s in samples]),
                   np.array([s[2] for s in samples]), _nis(core), core.summary())


def run_batch(cfgs: Sequence[Mapping[str, Any]], eval_period_s: float = 1.0,
              start_heading_rms_rad: float | None = None) -> list[RunResult]:
    """:func:`run_once` of every configuration (they may differ in ``run.seed`` only),
    the same numbers from the EKF vectorized over the runs
    (:class:`~lvnav_fusion.montecarlo.batch_fusion.BatchFusion`: each run's core until
    all are in step, then the batch); a run the batch cannot follow goes through
    :func:`run_once`."""
    if not cfgs:
        return []
    base = {k: v for k, v in cfgs[0].items() if k != 'run.seed'}
    if any({k: v for k, v in c.items() if k != 'run.seed'} != base for c in cfgs[1:]):
        return [run_once(c, eval_period_s, start_heading_rms_rad) for c in cfgs]
    chunks = [simulate_seed(c, int(c['run.seed'])) for c in cfgs]
    streams = sim_streams(cfgs[0], chunks)
    out: list[RunResult | None] = [None] * len(cfgs)
    if streams is not None and streams.regular.any():
        runs = np.flatnonzero(streams.regular)
        for i, res in zip(runs, _fused(cfgs, chunks, runs, streams.select(runs),
                                       eval_period_s, start_heading_rms_rad), strict=True):
            out[i] = res
    return [r if r is not None else run_once(c, eval_period_s, start_heading_rms_rad)
            for r, c in zip(out, cfgs, strict=True)]


def _fused(cfgs, chunks, runs: np.ndarray, streams, period: float,
           start_heading_rms_rad: float | None) -> list[RunResult | None]:
    """:func:`run_once`'s loop over the runs ``runs`` at once (None: a run the batch left)."""
    cfg = cfgs[0]
    model = FilterModel.from_config(cfg)
    cores = [FusionCore(cfg, model) for _ in runs]
    rngs = [np.random.default_rng(10_000 + int(cfgs[i]['run.seed'])) for i in runs]
    sh, sv = _start_rms(model, start_heading_rms_rad)
    samples: list = []
    batch: BatchFusion | None = None

    def estimate():
        if batch is not None:
            return batch.estimate()
        ests = [core.estimate() for core in cores]
        return (ests[0].stamp, np.array([e.x for e in ests]), np.array([e.P for e in ests]))

    next_eval = None
    with np.errstate(all='ignore'):      # a run the batch leaves may go non-finite
        for r, kind in enumerate(streams.kinds):
            stamp = float(streams.stamps[r])
            if next_eval is None:
                for k, core in enumerate(cores):
                    if kind == 'gps':
                        _start(core, chunks[runs[k]], streams.measurement(r, k), rngs[k], sh, sv)
                    else:
                        core.push(streams.measurement(r, k))
                next_eval = stamp + period if kind == 'gps' else None
                continue
            next_eval = _evaluate(next_eval, stamp, period, estimate, samples)
            batch = apply_record(batch, cores, streams, r)
    if batch is None:
        for core in cores:
            core.flush()
    t = np.array([s[0] for s in samples])
    X = np.array([s[1] for s in samples]).reshape(len(t), len(runs), model.n)
    P = np.array([s[2] for s in samples]).reshape(len(t), len(runs), model.n, model.n)
    return [None if batch is not None and batch.departed[k] else _result(
        chunks[i], model, t, X[:, k], P[:, k],
        batch.nis(k) if batch is not None else _nis(core),
        batch.summary(k) if batch is not None else core.summary())
        for k, (i, core) in enumerate(zip(runs, cores, strict=True))]


def _nis(core) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """NIS / dim of every accepted update, per sensor: ``(stamps, values)``
    (:func:`~lvnav_fusion.estimator.innovation.nis_per_dim`, accepted only: the bounds
    of :func:`consistency` are those of white chi-square terms)."""
    return nis_per_dim(core.innovations, accepted_only=True)


#: Runs fused at once by :func:`consistency` and :func:`accuracy` (memory: the chunks and
#: the estimates at every evaluation time of that many runs).
BATCH_RUNS = 100


def _batches(cfgs: Sequence[Mapping[str, Any]]) -> list[RunResult]:
    """:func:`run_batch` over the configurations, :data:`BATCH_RUNS` at a time."""
    return [r for i in range(0, len(cfgs), BATCH_RUNS) for r in run_batch(cfgs[i:i + BATCH_RUNS])]


def chi2_bounds(dof_total: int, runs: int, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of an average of ``runs`` chi-square variables, total dof."""
    from scipy.stats import chi2

    lo, hi = chi2.ppf([(1 - prob) / 2, (1 + prob) / 2], dof_total)
    return float(lo / runs), float(hi / runs)


def consistency(preset: str, runs: int, duration_s: float, first_seed: int = 1,
                settle_s: float = 0.0, overrides: Mapping[str, Any] | None = None,
                ) -> dict[str, Any]:
    """Average NEES per evaluation time and average NIS per sensor over ``runs``
    (configuration: ``preset``, :func:`matched_overrides`, then ``overrides``)."""
    from lvnav_sim.config import load_config

    cfgs = []
    for seed in range(first_seed, first_seed + runs):
        over = dict(matched_overrides())
        over.update(overrides or {})
        over.update({'run.seed': seed, 'run.duration_s': duration_s, 'gps.outages': []})
        cfgs.append(load_config(preset, overrides=over))
    results = _batches(cfgs)
    n_t = min(len(r.t) for r in results)
    t = results[0].t[:n_t]
    keep = t >= t[0] + settle_s
    nees = np.mean([r.nees[:n_t] for r in results], axis=0)
    dof = results[0].nees_dof
    lo, hi = chi2_bounds(dof * runs, runs)
    out: dict[str, Any] = {
        'runs': runs, 'duration_s': duration_s, 'nees_dof': dof,
        'nees_mean': float(np.mean(nees[keep])), 'nees_bounds': (lo, hi),
        'nees_inside_fraction': float(np.mean((nees[keep] >= lo) & (nees[keep] <= hi))),
        'nis': {},
        'component_mean_z2': dict(zip(results[0].components, np.mean(
            [r.z2[:n_t][keep].mean(axis=0) for r in results], axis=0).round(3).tolist(),
            strict=True)),
    }
    sub = np.mean([r.nees_no_odometer[:n_t] for r in results], axis=0)
    dof_sub = dof - 2 if 'V' in results[0].components else dof
    slo, shi = chi2_bounds(dof_sub * runs, runs)
    out['nees_without_V_Sb'] = {
        'dof': dof_sub, 'mean': float(np.mean(sub[keep])), 'bounds': (slo, shi),
        'inside_fraction': float(np.mean((sub[keep] >= slo) & (sub[keep] <= shi)))}
    sensors = set().union(*(r.nis for r in results))
    for sensor in sorted(sensors):
        per_run = [r.nis[sensor][1] for r in results if sensor in r.nis]
        m = min(len(v) for v in per_run)
        avg = np.mean([v[:m] for v in per_run], axis=0)     # run average at each update
        dim = 2 if sensor in ('gps', 'map') else 1
        blo, bhi = chi2_bounds(dim * len(per_run), len(per_run))
        blo, bhi = blo / dim, bhi / dim
        out['nis'][sensor] = {
            'mean': float(np.mean(avg)), 'bounds_per_update': (blo, bhi),
            'inside_fraction': float(np.mean((avg >= blo) & (avg <= bhi))),
            'updates_per_run': m}
    return out


def accuracy(preset: str, runs: int, duration_s: float, steady_from_s: float,
             first_seed: int = 1, overrides: Mapping[str, Any] | None = None
             ) -> dict[str, Any]:
    """Steady-state RMS cross-track error (:mod:`lvnav_fusion.montecarlo.errors`) over
    runs and times >= steady_from_s, the filter's own cross-track sigma (RMS over the same
    samples), and the fraction inside 3 sigma."""
    from lvnav_sim.config import load_config

    errs, sig = [], []
    cfgs = [load_config(preset, overrides={**(overrides or {}), 'run.seed': seed,
                                           'run.duration_s': duration_s, 'gps.outages': []})
            for seed in range(first_seed, first_seed + runs)]
    for r in _batches(cfgs):
        keep = r.t >= steady_from_s
        errs.append(r.cross_track_error[keep])
        sig.append(r.cross_track_sigma[keep])
    e = np.concatenate(errs)
    s = np.concatenate(sig)
    return {'preset': preset, 'runs': runs, 'duration_s': duration_s,
            'steady_from_s': steady_from_s, 'rms_cross_track_m': float(np.sqrt(np.mean(e**2))),
            'mean_filter_sigma_m': float(np.sqrt(np.mean(s**2))),
            'inside_3_sigma': float(np.mean(np.abs(e) <= 3 * s))}
