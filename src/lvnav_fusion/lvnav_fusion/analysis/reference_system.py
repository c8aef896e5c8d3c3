"""The land-vehicle reference system (Abbott 1997, Section 5.4) against the Chapter 5 filter.

:func:`land_vehicle_problem` builds, from one :class:`lvnav_sim.config.Config`, the
sensitivity problem of :mod:`lvnav_fusion.analysis.sensitivity`:

- the reference system (the truth, Eq. 5.36-5.66) from the error-process objects of
  :mod:`lvnav_sim.processes` (the same definitions the simulator samples), along the
  nominal trajectory of :func:`lvnav_sim.trajectories.make_trajectory`;
- the linearized filter (Phi_f, Q_f, B, H_f, R_f, P_f(0)) from the EKF's own model,
  :func:`lvnav_fusion.estimator.filter_model.linearize`;
- the input matrices Gamma, Psi and ``Xi xbar_r`` of Eq. 5.17-5.22, and the measurement
  schedule (GPS outages ``gps.outages``, sensor rates, sensors enabled).

It is a loop over the registered sensors (:mod:`lvnav_fusion.sensors`): each enabled
sensor gives its reference blocks, measurement rows and noises, filter rows, outputs and
notes (the ``reference_*`` methods of its module, with a
:class:`lvnav_fusion.analysis.reference_context.ReferenceContext`); the kinematic
perturbations and the gyro input (the Chapter 5 filter needs the gyro) are this module's.

Reference states (only those of the configured sensors are present; names in
``REFERENCE_STATES`` order):

==========================  =============  ==============================================
state                       thesis         model
==========================  =============  ==============================================
``px py V a theta omega``   Eq. 5.37-5.42  kinematic perturbations, identically zero (the
                                           truth *is* the nominal trajectory)
``odo_sf_bias``             S_b,r  5.43    first-order Gauss-Markov, m per pulse
``odo_phase``,              d_k (3.22)     quantization: the distance to the next pulse at
``odo_phase_prev``                         this and the previous sample (see below)
``gyro_const``              phi_b,r 5.45   random constant, rad/s
``gyro_drift(_rate)``       5.46-5.47      second-order Gauss-Markov, rad/s
``compass_const``           theta_o,r      random constant, rad
``compass_A`` .. ``_D``     A-D (5.52)     random constants; phi_r = A sin + B cos +
                                           C sin 2 + D cos 2 of the nominal heading
``compass_dist(_rate)``     5.50-5.51      second-order Gauss-Markov magnetic disturbance
``gps_heading_const``       5.54           random constant, rad
``map_bias``                p_m,r  5.59    map "measurement" bias (zero perturbation)
``gps_lambda_x`` ...        5.55-5.58      GPS bias per axis (SA on/off 2nd-order GM;
                                           DGPS lambda + xi, two 1st-order GM)
==========================  =============  ==============================================

Decisions where the thesis slips or leaves a choice (Eq. 5.59, 5.53, 5.66, the odometer's
sign and quantization, the gyro entries of Tables A.1-A.3, the initial covariance, the
gyro scale factor, the groups): ``docs/budget.md``, "The land-vehicle reference system:
decisions"; each is also in the budget's notes, and ``docs/validation.md`` tabulates them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion import sensors
from lvnav_fusion.analysis.reference_context import LINEARIZE, AnalysisRun, ReferenceContext
from lvnav_fusion.analysis.reference_kinematics import KINEMATIC, kinematic_Phi
from lvnav_fusion.analysis.sensitivity import AnalysisSystem, ErrorSource, SensitivityProblem, Step
from lvnav_fusion.errors import LvnavFusionError
from lvnav_fusion.estimator.filter_model import FilterModel, NominalTrajectory, linearize
from lvnav_fusion.sensors.base import OutputRow, ReferenceBlock
from lvnav_fusion.sensors.gyro import SENSOR as GYRO
from lvnav_fusion.sensors.map_matching import SENSOR as MAP_MATCHING

__all__ = [
    'MEASUREMENT_ROWS',
    'RecordedDrive',
    'ReferenceSystemError',
    'land_vehicle_problem',
    'land_vehicle_system',
]

#: The measurement vector (Eq. 5.24, every sensor's rows: the registry's).
MEASUREMENT_ROWS = sensors.MEASUREMENT_ROWS
#: The analysis key that selects the reference odometer quantization (schema).
QUANTIZATION_KEY = 'analysis.odometer_quantization'


class ReferenceSystemError(LvnavFusionError):
    """A configuration the land-vehicle sensitivity analysis cannot represent."""


@dataclass
class RecordedDrive:
    """A drive taken from a bag: the nominal trajectory and the measurement schedule.

    ``t`` (s) is the filter grid (step ``run.filter_period_s``); ``speed`` (m/s) and
    ``heading`` (rad, clockwise from North, unwrapped) the nominal motion on it;
    ``measured[sensor]`` (``'gps'``, ``'compass'``, ``'gps_heading'``, ``'odometer'``)
    says at which steps that sensor's message arrived. Sensors missing from
    ``measured`` follow the configuration's schedule. ``map_rows``: the map-matching
    row of each step (:class:`lvnav_fusion.analysis.map_rows.MapRows`, with
    ``map_matching.enabled``).
    """

    t: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    measured: Mapping[str, np.ndarray]
    source: str = ''
    map_rows: Any = None


def land_vehicle_problem(cfg: Mapping[str, Any], quantization: str | None = None,
                         drive: RecordedDrive | None = None, distinct_steps: bool = True,
                         ) -> tuple[SensitivityProblem, list[str], np.ndarray, list[str]]:
    """The sensitivity problem of a land-vehicle configuration.

    The nominal trajectory is ``trajectory.*`` of the configuration, or ``drive`` (a
    recorded drive: its trajectory and measurement schedule). Returns ``(problem,
    units, display_factors, notes)``; outputs ``cross_track``, ``along_track`` (m),
    ``speed`` (m/s), ``heading`` (deg) and each enabled sensor's (``gyro_bias`` deg/s,
    ``odometer_scale_factor_bias`` m/pulse, ``compass_bias`` / ``gps_heading_bias``
    deg). ``quantization`` (``exact`` / ``thesis``), when given, replaces the
    configuration's ``analysis.odometer_quantization`` (validated by the schema).
    ``distinct_steps=False`` builds every step afresh (see :func:`_steps`).
    """
    if quantization is not None:
        cfg = _with_quantization(cfg, quantization)
    _check_supported(cfg, drive)
    ctx = _context(cfg, drive)
    blocks = [b for s in sensors.enabled(cfg, 'reference') for b in s.reference_blocks(ctx)]
    kin = list(KINEMATIC) + [nm for s in sensors.enabled(cfg) for nm in s.kinematic]
    names = list(kin)
    slices = []
    for b in blocks:
        slices.append(slice(len(names), len(names) + len(b.names)))
        names.extend(b.names)
        if b.proc is not None:
            b.Phi, b.Qd = b.proc.discretize(ctx.T)
            b.P0 = np.asarray(b.proc.initial_covariance)
    ctx.ri = {nm: i for i, nm in enumerate(names)}
    sources, P_r0, Q_r = _process_sources(blocks, slices, len(names))
    R_r = _noise_sources(ctx, sources)
    Gamma, psi_var, eps = GYRO.input_model(ctx)             # Eq. 5.22
    Psi = np.zeros((0, 1, 1))
    if psi_var > 0:
        Psi = np.array([[[psi_var]]])
        sources.append(ErrorSource('rate gyro noise', 'rate gyro measurement noise', 'Psi'))
    Phi_err = np.eye(len(names))
    for b, sl in zip(blocks, slices, strict=True):
        Phi_err[sl, sl] = b.Phi
    constants = {'Q_r': Q_r, 'R_r': R_r, 'R_f': _filter_R(ctx), 'Gamma': Gamma, 'Psi': Psi}
    outputs = _outputs(ctx, 0)
    steps = _steps(ctx, kin, Phi_err, eps, constants, len(outputs), distinct_steps)
    problem = SensitivityProblem(sources=sources, P_r0=P_r0, P_f0=ctx.lin.P0_f, steps=steps,
                                 times=ctx.t, output_names=[o.name for o in outputs])
    return (problem, [o.unit for o in outputs], np.array([o.factor for o in outputs]),
            _notes(ctx, names))


def _with_quantization(cfg: Mapping[str, Any], quantization: str) -> Mapping[str, Any]:
    from lvnav_sim.config import Config, ConfigError, build_config

    try:
        if isinstance(cfg, Config):
            return cfg.replace(**{QUANTIZATION_KEY: quantization})
        return build_config(cfg, {QUANTIZATION_KEY: quantization})
    except ConfigError as exc:
        raise ReferenceSystemError(str(exc)) from None


def _check_supported(cfg: Mapping[str, Any], drive: RecordedDrive | None) -> None:
    """What the analysis cannot represent: no gyro, a route preset, random blockage,
    map-matching on a recorded drive without its map rows."""
    run = AnalysisRun.from_config(cfg)
    if not GYRO.enabled(cfg):
        raise ReferenceSystemError('the Chapter 5 filter needs the rate gyro (gyro.enabled)')
    if drive is None and run.trajectory_kind == 'route':
        raise ReferenceSystemError(
            "trajectory.kind 'route' needs a recorded drive (lvnav budget --bag); "
            'presets use straight, lane_change, wander or turn90')
    if drive is None and run.random_blockage:
        raise ReferenceSystemError('gps.blockage is random; the analysis needs a schedule')
    if drive is not None and MAP_MATCHING.enabled(cfg) and drive.map_rows is None:
        raise ReferenceSystemError(
            'map-matching from a recorded drive needs its map rows (the road normal at '
            'each nominal point: budget.drive_from_bag builds them from the road map)')


def _context(cfg: Mapping[str, Any], drive: RecordedDrive | None) -> ReferenceContext:
    """The nominal trajectory on the filter grid (the configuration's, or the drive's
    with its schedule) and the filter linearized about it."""
    from lvnav_sim.trajectories import make_trajectory

    run = AnalysisRun.from_config(cfg)
    T = run.period_s
    if drive is None:
        duration = run.duration_s
        t = np.arange(round(duration / T) + 1) * T
        truth = make_trajectory(cfg).sample(t)
        heading = np.asarray(truth.heading, float)
        speed = np.asarray(truth.speed, float)
        given: Mapping[str, np.ndarray] = {}
    else:
        t = np.asarray(drive.t, float)
        duration = float(t[-1])
        heading = np.asarray(drive.heading, float)
        speed = np.asarray(drive.speed, float)
        given = drive.measured
        if t.size < 2:
            raise ReferenceSystemError('the recorded drive is shorter than two filter steps')
    yaw = np.append(np.diff(heading) / T, 0.0)  # the interval's mean rate (exact heading)
    nominal = NominalTrajectory(t=t, speed=speed, heading=heading, yaw_rate=yaw)
    return ReferenceContext(cfg=cfg, T=T, t=t, speed=speed, heading=heading, given=given,
                            duration=duration, outages=run.outages,
                            lin=(LINEARIZE.get() or linearize)(nominal, cfg),
                            model=FilterModel.from_config(cfg),
                            drive=drive, yaw=yaw)


def _process_sources(blocks: list[ReferenceBlock], slices: list[slice], n: int,
                     ) -> tuple[list[ErrorSource], np.ndarray, np.ndarray]:
    """One ``P0`` and one ``Q`` source per block (a block comes from one white input)."""
    sources: list[ErrorSource] = []
    P0_list, Q_list = [], []
    for b, sl in zip(blocks, slices, strict=True):
        if np.any(b.P0):
            M = np.zeros((n, n))
            M[sl, sl] = b.P0
            P0_list.append(M)
            sources.append(ErrorSource(f'{b.label} (initial)', b.group, 'P0'))
        if np.any(b.Qd):
            M = np.zeros((n, n))
            M[sl, sl] = b.Qd
            Q_list.append(M)
            sources.append(ErrorSource(f'{b.label} (driving noise)', b.group, 'Q'))
    return sources, np.array(P0_list).reshape(-1, n, n), np.array(Q_list).reshape(-1, n, n)


def _noise_sources(ctx: ReferenceContext, sources: list[ErrorSource]) -> np.ndarray:
    """The white measurement noises of the enabled sensors (``R`` sources, row order)."""
    p = len(MEASUREMENT_ROWS)
    R_list = []
    for sensor in ctx.sensors('row'):
        for noise in sensor.reference_noise(ctx):
            if noise.variance > 0:
                M = np.zeros((p, p))
                j = ctx.row(noise.row)
                M[j, j] = noise.variance
                R_list.append(M)
                sources.append(ErrorSource(noise.label, noise.group, 'R'))
    return np.array(R_list).reshape(-1, p, p)


def _filter_R(ctx: ReferenceContext) -> np.ndarray:
    """The filter's measurement covariance of every row (identity where none)."""
    R_f = np.eye(len(MEASUREMENT_ROWS))
    for sensor in ctx.sensors('row'):
        R = sensor.filter_R(ctx)
        if R is not None and sensor.rows:
            j = ctx.row(sensor.rows[0])
            R_f[j:j + len(sensor.rows), j:j + len(sensor.rows)] = R
    return R_f


def _outputs(ctx: ReferenceContext, k: int) -> list[OutputRow]:
    """The outputs at sample ``k`` (Eq. 2.26: reference minus filter, the position
    rotated to cross/along track), the kinematic ones first, then the sensors'."""
    th = float(ctx.heading[k])
    sn, cs = math.sin(th), math.cos(th)
    out = [OutputRow('cross_track', 'm', 1.0, {'px': cs, 'py': -sn}, {'px': cs, 'py': -sn}),
           OutputRow('along_track', 'm', 1.0, {'px': sn, 'py': cs}, {'px': sn, 'py': cs}),
           OutputRow('speed', 'm/s', 1.0, {'V': 1.0}, {'V': 1.0}),  # the state V
           OutputRow('heading', 'deg', ctx.DEG2, {'theta': 1.0}, {'theta': 1.0})]
    for sensor in ctx.sensors():
        out.extend(sensor.outputs(ctx, k))
    return out


def _measurement_rows(ctx: ReferenceContext, k: int, m: int,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``H_r`` (Eq. 5.62-5.65), ``H_f``, the schedule and ``dz`` of sample ``k``."""
    p = len(MEASUREMENT_ROWS)
    H_r, H_f = np.zeros((p, ctx.n)), np.zeros((p, m))
    measured, dz = np.zeros(p, bool), np.zeros(p)
    for sensor in ctx.sensors():
        sensor.reference_step(ctx, k, H_r, H_f, measured, dz)
    return H_r, H_f, measured, dz


def _row_groups(ctx: ReferenceContext, m: int, keyed: bool) -> tuple[np.ndarray, list[tuple]]:
    """The sensors' rows of every sample (:func:`_measurement_rows`) with their bytes (the
    step key's part), computed once per distinct tuple of the sensors' keys
    (``Sensor.step_codes``, :meth:`~lvnav_fusion.sensors.base.Sensor.step_key` of every
    sample at once), at the first sample of each: each sample's index into the list of
    ``(H_r, H_f, measured, dz, key bytes)``. A sample where a sensor has no key (-1) has its
    rows computed at that sample, and so has every sample when ``keyed`` is false (the
    reference the keys are tested against)."""
    K = ctx.t.size
    if keyed:
        cols = [s.step_codes(ctx) for s in ctx.sensors()]
        own = np.zeros(K, bool)
        for c in cols:
            own |= c < 0
        cols = [np.where(own, 0, c) for c in cols]
        cols.append(np.where(own, np.arange(K), -1) + 1)
        group = ctx.joint_codes(*cols)
    else:
        group = np.arange(K)
    first = np.unique(group, return_index=True)[1]        # in order of first sample
    outs = []
    for k in first.tolist():
        H_r, H_f, measured, dz = _measurement_rows(ctx, k, m)
        outs.append((H_r, H_f, measured, dz,
                     (measured.tobytes(), H_r.tobytes(), H_f.tobytes(), dz.tobytes())))
    return group, outs


def _output_matrices(ctx: ReferenceContext, k: int, s_out: int,
                     m: int) -> tuple[np.ndarray, np.ndarray]:
    C_r, C_f = np.zeros((s_out, ctx.n)), np.zeros((s_out, m))
    fi = ctx.lin.index
    for o, row in enumerate(_outputs(ctx, k)):
        for nm, v in row.reference.items():
            C_r[o, ctx.ri[nm]] = v
        for nm, v in row.filter.items():
            C_f[o, fi[nm]] = v
    return C_r, C_f


def _steps(ctx: ReferenceContext, kin: list[str], Phi_err: np.ndarray, eps: float,
           constants: Mapping[str, np.ndarray], s_out: int, distinct: bool = True,
           ) -> list[Step]:
    """One :class:`Step` per sample, built once per distinct step: the sensors' rows of
    each sample are keyed with the nominal motion (the kinematic ``Phi_r``, the output
    heading, ``xi_u``) and the filter's transition, and a step whose key was seen shares
    that step's ``Step`` (a piecewise-constant nominal has a few distinct steps; any
    other nominal just has more). The keys of all samples are numbered at once (the
    ``*_codes`` of :class:`ReferenceContext`: the partition a dict of the keys makes).
    ``distinct=False`` builds every step afresh (the reference the cache is tested
    against)."""
    lin, T, nk, K = ctx.lin, ctx.T, len(kin), ctx.t.size
    m = len(lin.names)
    substitute = next((sub for s in ctx.sensors()
                       if (sub := s.substitution(ctx)) is not None), None)
    of_step = (lin.transition_of_step if lin.transition_of_step is not None
               else np.arange(K - 1))
    transition = np.asarray(of_step)[np.minimum(np.arange(K), K - 2)]
    row_of, row_outs = _row_groups(ctx, m, distinct)
    th_mid = ctx.heading + 0.5 * ctx.yaw * T
    kin_of = ctx.joint_codes(ctx.rounded_codes(th_mid), ctx.rounded_codes(ctx.speed))
    th_of = ctx.float_codes(ctx.heading)
    key_cols = (kin_of, th_of, transition, ctx.float_codes(eps * ctx.yaw),
                ctx.key_codes([o[4] for o in row_outs])[row_of])
    group = ctx.joint_codes(*key_cols) if distinct else np.arange(K)  # by first sample
    first = np.unique(group, return_index=True)[1]
    phi_cache: dict[int, np.ndarray] = {}
    out_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    headings, speeds, yaws = ctx.heading.tolist(), ctx.speed.tolist(), ctx.yaw.tolist()
    built: list[Step] = []
    for k in first.tolist():
        th, V, yaw = headings[k], speeds[k], yaws[k]
        kf = min(k, K - 2)
        kc, tc = int(kin_of[k]), int(th_of[k])
        if kc not in phi_cache:
            phi_cache[kc] = Phi_err.copy()
            phi_cache[kc][:nk, :nk] = kinematic_Phi(ctx, kin, V, th + 0.5 * yaw * T)
        if tc not in out_cache:                  # the outputs depend on the heading only
            out_cache[tc] = _output_matrices(ctx, k, s_out, m)
        C_r, C_f = out_cache[tc]
        H_r, H_f, measured, dz, _ = row_outs[row_of[k]]
        xi_u = np.array([eps * yaw]) if eps and yaw else None
        built.append(Step(
            Phi_r=phi_cache[kc], Q_r=constants['Q_r'], H_r=H_r, R_r=constants['R_r'],
            C_r=C_r, Phi_f=lin.Phi_f[kf], Q_f=lin.Q_f[kf], H_f=H_f, R_f=constants['R_f'],
            C_f=C_f, B=lin.B[kf], Gamma=constants['Gamma'], Psi=constants['Psi'],
            measured=measured, xi_u=xi_u, dz=dz if np.any(dz) else None,
            substitute=substitute))
    return [built[i] for i in group.tolist()]


def _notes(ctx: ReferenceContext, names: list[str]) -> list[str]:
    notes = [f'Reference system: {len(names)} states ({", ".join(names)}); filter: '
             f'{len(ctx.lin.names)} states ({", ".join(ctx.lin.names)}).']
    for sensor in ctx.sensors('reference'):
        notes.extend(sensor.notes(ctx))
    if ctx.drive is not None:
        notes.append(f'Recorded drive {ctx.drive.source}: nominal trajectory and measurement '
                     'schedule from the bag (gaps in a sensor\'s messages are outages).')
    return notes


def land_vehicle_system(preset: str, overrides: Mapping[str, Any] | None = None,
                        ) -> AnalysisSystem:
    """The analysis system of an ``lvnav_sim.config`` preset plus ``--set`` overrides
    (every key, the ``analysis.*`` ones too, validated by the schema)."""
    from lvnav_sim.config import load_config

    cfg = load_config(preset=preset, overrides=overrides or {})
    problem, units, factors, notes = land_vehicle_problem(cfg)
    return AnalysisSystem(problem=problem, units=units, display_factors=factors, notes=notes,
                          description=f'land vehicle, preset {preset}')
