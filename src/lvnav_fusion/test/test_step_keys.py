"""The sensors' ``step_key`` (issue 15): the build computes a sensor's reference rows
once per distinct key (``reference_system._RowCache``), so a key must never hide a
change of the rows. Each sensor on a drive whose nominal changes at every step (a West
Oakland route: turns, braking, the schedule of a recorded drive, the map rows of its
road) builds the same problem keyed as built afresh at every step, and a key that
leaves out what the rows read (the map row without the road heading) is caught.
"""

import numpy as np
import pytest
from test_distinct_steps import FIELDS, SHORT

from lvnav_fusion.analysis.map_rows import map_rows, road_map_of
from lvnav_fusion.analysis.reference_context import ReferenceContext
from lvnav_fusion.analysis.reference_system import RecordedDrive, land_vehicle_problem
from lvnav_fusion.estimator.linearization import NominalTrajectory
from lvnav_fusion.sensors import map_matching
from lvnav_fusion.sensors.base import Sensor
from lvnav_sim.config import load_config
from lvnav_sim.trajectories import make_trajectory

ROUTE = {**SHORT, 'trajectory.kind': 'route', 'trajectory.route_min_length_m': 1500.0,
         'trajectory.map_file': 'package://lvnav_sim/maps/west_oakland.osm.bz2'}
#: each sensor with reference rows, and the preset that has it
SENSOR_PRESETS = {'gps + odometer': 'sa-off', 'compass': 'compass-8deg',
                  'gps heading': 'gps-heading', 'map matching': 'map-wander'}


def _route_drive(preset: str) -> tuple:
    """``preset`` driven along a West Oakland route, as a recorded drive: fixes every
    other step with a gap, odometer counts that stop, a compass at 1 Hz with a gap, and
    the map rows of the route's roads (perfect matcher, every step near a road)."""
    cfg = load_config(preset=preset, overrides=ROUTE)
    t = np.arange(0.0, 300.0 + 0.25, 0.5)
    truth = make_trajectory(cfg).sample(t)
    k = np.arange(t.size)
    measured = {'gps': (k % 2 == 0) & ~((t >= 120.0) & (t < 150.0)),
                'odometer': ~((t >= 60.0) & (t < 62.0)),
                'compass': (k % 2 == 1) & ~((t >= 30.0) & (t < 40.0))}
    heading = np.unwrap(np.asarray(truth.heading, float))
    rows = map_rows(road_map_of(cfg)[0], t, np.column_stack([truth.x, truth.y]), heading,
                    0.5, None, truth=True, source='west oakland')
    drive = RecordedDrive(t=t, speed=np.asarray(truth.speed, float), heading=heading,
                          measured=measured, source='west_oakland route', map_rows=rows)
    return load_config(preset=preset, overrides=SHORT), drive


def _differences(cached, fresh) -> list[str]:
    """Where two problems' steps differ (field by field, every step)."""
    assert len(cached.steps) == len(fresh.steps)
    out = []
    for k, (a, b) in enumerate(zip(cached.steps, fresh.steps, strict=True)):
        for f in FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            if (x is None) != (y is None) or (
                    x is not None and not np.array_equal(np.asarray(x), np.asarray(y))):
                out.append(f'step {k}: {f}')
    return out


@pytest.fixture(scope='module', params=list(SENSOR_PRESETS))
def route_case(request):
    return _route_drive(SENSOR_PRESETS[request.param])


def test_keyed_rows_equal_the_rows_built_at_every_step_on_a_route(route_case):
    cfg, drive = route_case
    keyed = land_vehicle_problem(cfg, drive=drive)[0]
    fresh = land_vehicle_problem(cfg, drive=drive, distinct_steps=False)[0]
    assert _differences(keyed, fresh) == []


def test_every_sensor_with_rows_has_a_key():
    """A sensor with reference rows says its key (None would compute every sample's rows
    again); one without rows has the empty key."""
    cfg = load_config(preset='map-wander')
    t = np.zeros(4)
    ctx = ReferenceContext(cfg=cfg, T=0.5, t=t, speed=t, heading=t, given={}, duration=1.5,
                           outages=(), lin=None, model=None)
    for sensor in ctx.sensors():
        has_rows = type(sensor).reference_step is not Sensor.reference_step
        if not has_rows:
            assert sensor.step_key(ctx, 3) == ()
        else:
            assert type(sensor).step_key is not Sensor.step_key, sensor.name


def test_a_key_without_the_road_heading_is_caught(monkeypatch):
    """The map row's key without the road heading: steps on different roads with the
    same schedule and map bias would share a row; the comparison above sees it."""
    cfg, drive = _route_drive('map-wander')

    def without_road(self, ctx, k):
        rows = ctx.drive.map_rows
        return bool(rows.measured[k]), rows.dz[k].tobytes()

    monkeypatch.setattr(map_matching.MapMatching, 'step_key', without_road)
    keyed = land_vehicle_problem(cfg, drive=drive)[0]
    fresh = land_vehicle_problem(cfg, drive=drive, distinct_steps=False)[0]
    assert any(d.endswith('H_r') for d in _differences(keyed, fresh))


def test_a_piecewise_constant_nominal_computes_few_rows(monkeypatch):
    """sa-on: the sensors' rows of the 3001 steps are computed for three keys (the
    first sample without a count, fixes, the outage)."""
    from lvnav_fusion.analysis import reference_system

    calls = []
    real = reference_system._measurement_rows

    def counted(ctx, k, m):
        calls.append(k)
        return real(ctx, k, m)

    monkeypatch.setattr(reference_system, '_measurement_rows', counted)
    problem = land_vehicle_problem(load_config(preset='sa-on'))[0]
    assert len(problem.steps) == 3001 and len(calls) <= 4


def _numbered(keys) -> list[int]:
    """Keys renumbered in order of first appearance (None: its own number)."""
    seen: dict = {}
    return [-1 - k if key is None else seen.setdefault(key, len(seen))
            for k, key in enumerate(keys)]


def _contexts():
    from lvnav_fusion.analysis import reference_system

    for preset in (*SENSOR_PRESETS.values(), 'sa-on', 'dgps'):
        yield preset, reference_system._context(load_config(preset=preset), None)
    for preset in SENSOR_PRESETS.values():
        yield f'{preset} on a route', reference_system._context(*_route_drive(preset))


def test_step_codes_number_the_samples_as_the_step_keys_do():
    """``Sensor.step_codes`` (the keys of every sample at once, whole-array operations)
    partitions the samples exactly as ``step_key`` does, for every sensor on the presets
    (rates, outages) and on the route drives (the drive's schedule, turns, braking)."""
    for name, ctx in _contexts():
        for sensor in ctx.sensors():
            codes = sensor.step_codes(ctx).tolist()
            keys = [sensor.step_key(ctx, k) for k in range(ctx.t.size)]
            assert _numbered(codes) == _numbered(keys), (name, sensor.name)


def test_step_codes_without_the_schedule_are_caught(monkeypatch):
    """GPS codes without the schedule flag: the fixes and the outage would share rows."""
    from lvnav_fusion.analysis import reference_system
    from lvnav_fusion.sensors import gps

    monkeypatch.setattr(gps.Gps, 'step_codes', lambda self, ctx: ctx.row_codes('gps'))
    ctx = reference_system._context(load_config(preset='sa-on'), None)
    codes = gps.SENSOR.step_codes(ctx).tolist()
    assert _numbered(codes) != _numbered([gps.SENSOR.step_key(ctx, k)
                                          for k in range(ctx.t.size)])


def test_odometer_rows_per_distinct_input_equal_every_sample_measured():
    """``linearize`` computes the odometer's filter rows once per distinct state without
    position and arguments (``Kind.linear_args``): on a route drive (braking, turns) and
    on the phase-filter preset they equal ``measure`` at every sample, bit for bit."""
    from lvnav_fusion.analysis import reference_system
    from lvnav_fusion.sensors import kind

    spec = kind('odometer')
    for cfg, drive in (_route_drive('sa-off'), (load_config(
            preset='sa-on', overrides={**SHORT, 'filter.odometer_quantization_model': 'phase'}),
            None)):
        ctx = reference_system._context(cfg, drive)
        lin, model = ctx.lin, ctx.model
        args = spec.linear_args(model, NominalTrajectory(ctx.t, ctx.speed, ctx.heading,
                                                         ctx.yaw), lin.period_s)
        rows = lin.H_f['odometer']
        for k in range(ctx.t.size):
            H = spec.measure(model, lin.xbar_f[k], interval_s=float(args['interval_s'][k]),
                             pulses=float(args['pulses'][k]))[1]
            assert np.array_equal(rows[k], H) and rows[k].tobytes() == H.tobytes(), k
        codes = lin.H_f.codes('odometer').tolist()
        assert _numbered(codes) == _numbered([r.tobytes() for r in rows])
