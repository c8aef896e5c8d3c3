"""The build of a sensitivity problem per distinct step (issue 15): the cached matrices
equal the ones built afresh at every step, on nominals that are not piecewise constant
(a route on a road map, in-lane wander, a turn, a compass whose rows follow the heading).

``land_vehicle_problem(..., distinct_steps=False)`` builds every step afresh; the default
shares one ``Step`` between samples whose sensor rows, nominal motion and filter
transition are the same. ``linearize`` computes ``FilterModel.transition`` once per
distinct ``transition_point``; here it is compared with the model's own per-step call.
"""

import numpy as np
import pytest

from lvnav_fusion.analysis.reference_system import RecordedDrive, land_vehicle_problem
from lvnav_fusion.estimator.filter_model import FilterModel, NominalTrajectory, linearize
from lvnav_sim.config import load_config
from lvnav_sim.trajectories import make_trajectory

FIELDS = ('Phi_r', 'Q_r', 'H_r', 'R_r', 'C_r', 'Phi_f', 'Q_f', 'H_f', 'R_f', 'C_f', 'B',
          'Gamma', 'Psi', 'measured', 'xi_u', 'dz', 'substitute')
SHORT = {'run.duration_s': 300.0, 'gps.outages': [[200.0, 240.0]]}


def _route_drive() -> tuple:
    """A drive along a random route of the West Oakland map (turns, braking, speeding
    up), as a recorded drive with a gap in the fixes and odometer counts that stop."""
    cfg = load_config(preset='sa-off', overrides={
        **SHORT, 'trajectory.kind': 'route', 'trajectory.route_min_length_m': 1500.0,
        'trajectory.map_file': 'package://lvnav_sim/maps/west_oakland.osm.bz2'})
    t = np.arange(0.0, 300.0 + 0.25, 0.5)
    truth = make_trajectory(cfg).sample(t)
    k = np.arange(t.size)
    measured = {'gps': (k % 2 == 0) & ~((t >= 120.0) & (t < 150.0)),
                'odometer': ~((t >= 60.0) & (t < 62.0))}
    drive = RecordedDrive(t=t, speed=np.asarray(truth.speed, float),
                          heading=np.unwrap(np.asarray(truth.heading, float)),
                          measured=measured, source='west_oakland route')
    return load_config(preset='sa-off', overrides=SHORT), drive


CASES = {
    'map-wander': ('map-wander', {'run.duration_s': 300.0}),
    'turn90-sf5': ('turn90-sf5', {'run.duration_s': 300.0, 'trajectory.turn_start_s': 100.0}),
    'compass-8deg wander': ('compass-8deg', {**SHORT, 'trajectory.kind': 'wander',
                                             'trajectory.wander_amplitude_m': 2.0,
                                             'trajectory.wander_period_s': 20.0}),
    'gps-heading lane change': ('gps-heading', {**SHORT, 'trajectory.kind': 'lane_change',
                                                'trajectory.lane_change_start_s': 50.0}),
    'dgps phase filter': ('dgps', {**SHORT, 'filter.odometer_quantization_model': 'phase',
                                   'analysis.odometer_quantization': 'exact'}),
}


def _assert_same_steps(cached, fresh) -> None:
    assert len(cached.steps) == len(fresh.steps)
    for k, (a, b) in enumerate(zip(cached.steps, fresh.steps, strict=True)):
        for f in FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            assert (x is None) == (y is None), f'step {k}: {f}'
            if x is not None:
                assert np.array_equal(np.asarray(x), np.asarray(y)), f'step {k}: {f} differs'


@pytest.mark.parametrize('case', list(CASES))
def test_distinct_step_cache_equals_the_per_step_build(case):
    preset, overrides = CASES[case]
    cfg = load_config(preset=preset, overrides=overrides)
    cached = land_vehicle_problem(cfg)[0]
    fresh = land_vehicle_problem(cfg, distinct_steps=False)[0]
    _assert_same_steps(cached, fresh)


def test_distinct_step_cache_equals_the_per_step_build_on_a_route_drive():
    cfg, drive = _route_drive()
    assert np.ptp(np.diff(drive.heading)) > 0.01 and np.ptp(drive.speed) > 3.0  # not constant
    cached = land_vehicle_problem(cfg, drive=drive)[0]
    fresh = land_vehicle_problem(cfg, drive=drive, distinct_steps=False)[0]
    _assert_same_steps(cached, fresh)
    assert len({id(st) for st in cached.steps}) > 100         # few repeats on a route


def test_a_piecewise_constant_nominal_has_few_distinct_steps():
    """sa-on: constant speed on a straight road, fixes every step but in the outage, an
    odometer count every step: the 3001 steps are a handful of distinct ones."""
    problem = land_vehicle_problem(load_config(preset='sa-on'))[0]
    assert len(problem.steps) == 3001
    assert len({id(st) for st in problem.steps}) <= 8


@pytest.mark.parametrize('preset, overrides', [
    ('turn90-sf5', {'run.duration_s': 300.0, 'trajectory.turn_start_s': 100.0}),
    ('compass-8deg', {**SHORT, 'trajectory.kind': 'wander', 'trajectory.wander_period_s': 20.0}),
])
def test_linearize_per_distinct_step_equals_the_models_per_step_propagate_and_transition(
        preset, overrides):
    cfg = load_config(preset=preset, overrides=overrides)
    t = np.arange(0.0, 300.0 + 0.25, 0.5)
    truth = make_trajectory(cfg).sample(t)
    heading = np.asarray(truth.heading, float)
    nominal = NominalTrajectory(t=t, speed=np.asarray(truth.speed, float), heading=heading,
                                yaw_rate=np.append(np.diff(heading) / 0.5, 0.0))
    lin = linearize(nominal, cfg)
    model = FilterModel.from_config(cfg)
    x = lin.xbar_f[0]
    for k in range(1, t.size):                 # the position, integrated step by step
        x = model.propagate(x, float(nominal.yaw_rate[k - 1]), 0.5)
        assert np.array_equal(lin.xbar_f[k, :2], x[:2]), f'step {k}: nominal position'
        x[2:] = lin.xbar_f[k, 2:]
    for k in range(t.size - 1):
        Phi, Q, B = model.transition(lin.xbar_f[k], float(nominal.yaw_rate[k]), 0.5)
        assert np.array_equal(lin.Phi_f[k], Phi) and np.array_equal(lin.Q_f[k], Q)
        assert np.array_equal(lin.B[k], B)
    for name in lin.H_f:                       # every kind's rows, evaluated per sample
        spec_rows = lin.H_f[name]
        assert spec_rows.shape[0] == t.size
    assert len(set(lin.transition_of_step.tolist())) > 10     # the turn / the wander
