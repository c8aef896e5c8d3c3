"""The budget's linearized filter run on simulated measurements (Abbott 1997, Eq. 2.6-2.10,
2.49-2.53, 5.18, 5.23, 5.33).

The filter model linearized about the nominal trajectory
(:func:`lvnav_fusion.estimator.filter_model.linearize`) with the gains ``K_k`` of the
filter's own covariance recursion, driven by the simulated measurements as perturbations
about the nominal: ``dz_k = z_k - H_f,k xbar_f,k`` (heading rows wrapped), gyro input
``u_k = omega_meas - omega_bar_k`` (the mean of the gyro samples over the step, held over
``[t_k, t_k+1)``). It starts at the nominal state (``dx_hat(0) = 0``, as the budget's
``x_hat_f(0) = 0``). Its matrices are the very ``Step`` objects of
:func:`lvnav_fusion.analysis.reference_system.land_vehicle_problem`, so the schedule
(outages, rates) and ``Phi_f, Q_f, H_f, R_f, B, C_f`` are the budget's. A :class:`Plan`
is everything the runs of one configuration share.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.analysis.sensitivity import substituted
from lvnav_fusion.montecarlo.run import MonteCarloError, evaluation_steps, sample_index
from lvnav_fusion.sensors import KINDS, MEASUREMENT_ROWS
from lvnav_sim.frames import wrap_angle

__all__ = ['Plan', 'build_plan', 'default_times', 'linearized_run', 'linearized_runs']

#: The reference system's measurement rows (the sensor registry's order).
_ROWS = MEASUREMENT_ROWS


@dataclass
class Plan:
    """Everything a run of one configuration shares: the budget's steps, the nominal
    filter state ``xbar_f`` (K x m), the gains ``K_k`` (None where nothing is measured),
    the evaluation steps and the display factors (multiply an error by ``scale``)."""

    cfg: Any
    times: np.ndarray
    steps: list
    xbar: np.ndarray
    hx: np.ndarray            # (K, p): H_f,k xbar_f,k
    gains: list
    eval_steps: list[int]
    outputs: list[str]
    units: list[str]
    scale: np.ndarray
    names: tuple[str, ...]
    heading_rows: np.ndarray   # measurement rows that are angles
    filter_ms: np.ndarray      # (K, s): the filter's own C_f P_f^+ C_f^T diagonal (display)


def _split(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], None]:
    """The overrides, and no quantization override: every key (``analysis.*`` too) is a
    schema key that the configuration validates and carries."""
    return dict(overrides), None


def default_times(cfg: Mapping[str, Any]) -> list[float]:
    """The last filter step before each outage and the end of each outage (capped at the
    run's end); the last step when there is no outage."""
    T = float(cfg['run.filter_period_s'])
    end = float(cfg['run.duration_s'])
    out: list[float] = []
    for a, b in cfg['gps.outages']:
        if a - T >= 0:
            out.append(round((a - T) / T) * T)
        out.append(min(float(b), end))
    return sorted(set(out)) or [round(end / T) * T]


def build_plan(preset: str, overrides: Mapping[str, Any] | None,
               at: Sequence[float]) -> Plan:
    """The linearized filter of the budget of ``preset`` (+ ``overrides``) and its gains."""
    from lvnav_fusion.analysis.reference_system import ReferenceSystemError, land_vehicle_problem
    from lvnav_fusion.analysis.sensitivity import _filter_gain, _substitution
    from lvnav_fusion.estimator.filter_model import NominalTrajectory, linearize
    from lvnav_sim.config import ConfigError, list_presets, load_config
    from lvnav_sim.trajectories import make_trajectory

    if preset not in list_presets():
        raise MonteCarloError(f'unknown preset {preset!r}; the Monte Carlo needs a '
                              f'land-vehicle preset: {", ".join(list_presets())}')
    try:
        sysk, quant = _split(overrides or {})
        cfg = load_config(preset, overrides=sysk)
        problem, units, factors, _ = land_vehicle_problem(cfg, quantization=quant)
    except (ConfigError, ReferenceSystemError) as exc:
        raise MonteCarloError(str(exc)) from None
    if cfg['map_matching.enabled']:
        raise MonteCarloError('map-matching presets are not simulated (the simulator has '
                              'no map-matched fix); use --set map_matching.enabled=false')
    T = float(cfg['run.filter_period_s'])
    t = np.asarray(problem.times, float)
    truth = make_trajectory(cfg).sample(t)
    heading = np.asarray(truth.heading, float)
    yaw = np.append(np.diff(heading) / T, 0.0)          # as land_vehicle_problem
    lin = linearize(NominalTrajectory(t, np.asarray(truth.speed, float), heading, yaw), cfg)
    steps = list(problem.steps)
    K = len(steps)
    p = steps[0].H_f.shape[0]
    hx = np.array([st.H_f @ lin.xbar_f[k] for k, st in enumerate(steps)]).reshape(K, p)
    gains: list = []
    Pf = np.array(problem.P_f0, float)
    filter_ms = np.zeros((K, len(problem.output_names)))
    for k, st in enumerate(steps):                       # Eq. 2.6-2.10, exactly as sensitivity.run
        mask = np.ones(p, bool) if st.measured is None else np.asarray(st.measured, bool)
        if mask.any():
            Kk, Pf_plus = _filter_gain(Pf, st.H_f[mask], st.R_f[np.ix_(mask, mask)])
            gains.append((Kk, st.H_f[mask], mask))
            _, _, Pf_plus = _substitution(st, mask, Kk, st.H_f[mask], Pf_plus)
        else:
            Pf_plus = Pf
            gains.append(None)
        filter_ms[k] = ((st.C_f @ Pf_plus) * st.C_f).sum(axis=1) * np.asarray(factors)
        Pf = st.Phi_f @ Pf_plus @ st.Phi_f.T + st.Q_f
    eval_steps = evaluation_steps(t, at)
    heading_rows = np.array([r in KINDS and KINDS[r].angular for r in _ROWS][:p])
    return Plan(cfg=cfg, times=t, steps=steps, xbar=lin.xbar_f, hx=hx, gains=gains,
                eval_steps=eval_steps, outputs=list(problem.output_names), units=units,
                scale=np.sqrt(np.asarray(factors, float)), names=lin.names,
                heading_rows=heading_rows, filter_ms=filter_ms)



def _measurements(plan: Plan, chunk, odometer: str = 'counted') -> tuple[np.ndarray, np.ndarray]:
    """``(z, u)``: measurement rows per step (K x p; NaN where absent) and the gyro input
    per step (K,), rad/s, from one simulated run. ``odometer='unquantized'`` replaces the
    counted pulses by the shaft's continuous phase (``sum dD / S_true``, what the
    simulator floors to count): a diagnostic that removes quantization only."""
    cfg, t = plan.cfg, plan.times
    K, p = plan.hx.shape
    z = np.full((K, p), np.nan)
    if chunk.gps is not None:
        g = chunk.gps
        i = sample_index(g.t, t, 'GPS')
        ok = g.available[i]
        z[ok, 0] = g.east[i][ok]
        z[ok, 1] = g.north[i][ok]
    if chunk.odometer is not None:
        o = chunk.odometer
        i = sample_index(o.t, t, 'odometer')
        S_o = float(cfg['odometer.nominal_scale_factor_m_per_pulse'])
        if odometer == 'unquantized':
            ds = np.diff(o.distance, prepend=o.distance[0])
            pulses = np.cumsum(ds / o.scale_factor)[i]
        else:
            pulses = o.count[i].astype(float)
        z[1:, 2] = np.diff(pulses) * S_o                       # Eq. 5.25: S_o N
    for row, name in ((3, 'compass'), (4, 'gps_heading')):
        s = getattr(chunk, name)
        if s is not None and row < p:
            i = sample_index(s.t, t, name)
            ok = s.available[i]
            z[ok, row] = s.heading[i][ok]
    gy = chunk.gyro
    i = sample_index(gy.t, t, 'gyro')
    csum = np.concatenate([[0.0], np.cumsum(gy.measured_rate * np.diff(np.r_[gy.t[0], gy.t]))])
    # mean rate over (t_k, t_k+1]: the samples stamped there cover [t_k, t_k+1] (integrating ADC)
    u = np.zeros(K)
    u[:-1] = (csum[i[1:] + 1] - csum[i[:-1] + 1]) / np.diff(t)
    omega_bar = np.append(np.diff(plan.xbar[:, plan.names.index('theta')]) / np.diff(t), 0.0)
    return z, u - omega_bar



def linearized_run(plan: Plan, chunk, odometer: str = 'counted') -> np.ndarray:
    """The budget's linearized filter on one simulated run: estimates (E x m) at the
    evaluation steps (nominal + perturbation estimate)."""
    return linearized_runs(plan, [chunk], odometer)[0]


def linearized_runs(plan: Plan, chunks: Sequence[Any], odometer: str = 'counted') -> np.ndarray:
    """:func:`linearized_run` of every chunk (R x E x m), vectorized over the runs: the
    gains are the budget's, the same for every run, so each step is one product for all
    (perturbation estimates as rows: ``x <- x + r K^T``, ``x <- x Phi^T + B u``)."""
    zs, us = zip(*(_measurements(plan, c, odometer) for c in chunks), strict=True)
    z, u = np.array(zs), np.array(us)                  # (R, K, p), (R, K)
    R, m = len(chunks), len(plan.names)
    x = np.zeros((R, m))
    want: dict[int, list[int]] = {}
    for e, k in enumerate(plan.eval_steps):
        want.setdefault(k, []).append(e)
    out = np.zeros((R, len(plan.eval_steps), m))
    hr = plan.heading_rows
    last = max(plan.eval_steps)
    for k, st in enumerate(plan.steps):
        g = plan.gains[k]
        if g is not None:
            Kk, Hm, mask = g
            zk = z[:, k, mask]
            if np.any(np.isnan(zk)):
                raise MonteCarloError(
                    f't = {plan.times[k]:g} s: the budget expects a measurement the '
                    f'simulator did not produce ({", ".join(np.array(_ROWS)[mask])})')
            r = zk - plan.hx[k, mask] - x @ Hm.T
            if hr[mask].any():
                r[:, hr[mask]] = wrap_angle(r[:, hr[mask]])
            x = x + r @ Kk.T
            where = substituted(st, mask)       # the pulse phase this count implies
            if where is not None:
                i, col = where
                x[:, i] = x @ Hm[col] - (zk[:, col] - plan.hx[k, mask][col])
        for e in want.get(k, ()):
            out[:, e] = plan.xbar[k] + x
        if k >= last:
            break
        x = x @ st.Phi_f.T + st.B[:, 0] * u[:, k:k + 1]
    return out
