"""The per-sensor layer (issue 14): one module per sensor, one registry, names defined once."""

import ast
from pathlib import Path

import numpy as np
import pytest

from lvnav_fusion import sensors
from lvnav_fusion.estimator.filter_model import FilterModel
from lvnav_fusion.estimator.fusion import KINDS
from lvnav_fusion.ros.inputs import READERS, input_topics
from lvnav_sim.config import load_config, schema

PACKAGE = Path(sensors.__file__).resolve().parents[1]          # lvnav_fusion/lvnav_fusion
#: Every name a sensor, a measurement kind or a ROS input is known by.
NAMES = ({s.name for s in sensors.SENSORS} | set(sensors.KINDS) | set(sensors.INPUTS))
#: Files outside sensors/ that may still hold some of these strings: which, and why (a
#: different concept spelled the same, or a module another task owns; shrink this table,
#: never grow it for a list of sensors).
ALLOWED = {
    'estimator/fusion.py': ({'gps', 'map'}, "'map' the frame of an estimate, 'gps' the "
                            'fixes of the map alignment (issue 12 start-up)'),
    'estimator/records.py': ({'map'}, "'map' the frame of an estimate"),
    'estimator/startup.py': ({'map'}, "'map' the frame of an estimate started at a fix"),
    'estimator/recovery.py': ({'gps'}, 'the fixes of the lock-out reset (issue 12)'),
    'estimator/input_limits.py': ({'gyro', 'speed'}, 'physical limits of the gyro rate and '
                                  'the speed (next: a limit per Kind)'),
    'ros/inputs.py': ({'map'}, "MAP_FRAME = 'map', the frame name"),
    'ros/tf.py': ({'map'}, "'map' the frame name (REP-105)"),
    'nodes/ekf_node.py': ({'gps', 'gyro'}, 'node parameters of inputs (issue 12)'),
    'cli/fuse.py': ({'gps', 'map'}, "the fixes of --gps-until and the report; 'map' the frame"),
    'cli/fuse_report.py': ({'map'}, "the report's track: estimates in frame 'map'"),
    'analysis/reference_system.py': ({'speed'}, "'speed' the kinematic output (state V)"),
    'analysis/budget/bag.py': ({'gps', 'compass', 'gps_heading', 'odometer'},
                               'SCHEDULE_TOPICS of a recorded drive (the simulator topics)'),
    'analysis/report.py': ({'gps', 'speed'}, "'speed' the output state, 'gps' the fixes"),
    'analysis/report_markdown.py': ({'speed'}, "'speed' the output state"),
    'analysis/report_figures.py': ({'speed'}, "'speed' the output state"),
    'montecarlo/errors.py': ({'speed'}, "'speed' the error state"),
    'montecarlo/run.py': ({'compass', 'gps_heading', 'odometer', 'gyro'},
                          'simulator streams of a run (helper H2 restructures montecarlo/)'),
    'montecarlo/linearized.py': ({'compass', 'gps_heading', 'odometer', 'gyro'},
                                 'rows of the linearized filter (helper H2)'),
    'montecarlo/budget_check.py': ({'odometer'}, 'the odometer input option (helper H2)'),
    'montecarlo/ekf_consistency.py': ({'gps', 'map'}, 'fix records of the start (helper H2)'),
    'montecarlo/batch_fusion.py': ({'map'}, "'map' the frame of the runs it takes (issue 15)"),
}


def _name_literals(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding='utf-8'))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in NAMES]


def test_sensor_names_are_string_literals_only_in_the_sensor_modules():
    # Before the per-sensor layer: 'gps_heading' in 10 files, the sensor list written in
    # fusion.KINDS, filter_model.SENSORS, reference_system.MEASUREMENT_ROWS, ekf._CONSTANT_H
    # and cli/fuse.INPUT_KINDS.
    found = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith('sensors/'):
            continue
        allowed = ALLOWED.get(rel, (set(), ''))[0]
        hits = [(line, name) for line, name in _name_literals(path) if name not in allowed]
        if hits:
            found[rel] = hits
    assert not found, f'sensor names outside lvnav_fusion/sensors/: {found}'


def test_each_sensor_module_defines_its_sensor_and_the_registry_lists_it_once():
    modules = {p.stem for p in (PACKAGE / 'sensors').glob('*.py')} - {'__init__', 'base',
                                                                      'heading'}
    assert {s.__class__.__module__.rsplit('.', 1)[1] for s in sensors.SENSORS} == modules
    names = [s.name for s in sensors.SENSORS]
    assert len(names) == len(set(names))
    kinds = [k.name for s in sensors.SENSORS for k in s.kinds]
    assert len(kinds) == len(set(kinds))
    table = schema()
    for s in sensors.SENSORS:                       # its name is its schema prefix
        assert f'{s.name}.enabled' in table


def test_every_input_names_a_reader_a_record_kind_of_its_sensor_and_schema_keys():
    table = schema()
    for s in sensors.SENSORS:
        own = {k.name for k in s.kinds if k.record}
        for spec in s.inputs:
            assert spec.reader in READERS, spec
            assert spec.kind in own, spec
            assert spec.topic_key in table, spec
            for key in (spec.covariance_key, spec.field_key):
                assert key is None or key in table, spec


def test_the_registry_keeps_the_thesis_orders():
    assert KINDS == ('gyro', 'odometer', 'speed', 'gps', 'compass', 'gps_heading', 'map')
    assert sensors.MEASUREMENT_ROWS == ('gps_x', 'gps_y', 'odometer', 'compass',
                                        'gps_heading', 'map')
    cfg = load_config(preset='sa-on', overrides={'compass.enabled': True,
                                                  'gps_heading.enabled': True})
    assert FilterModel.from_config(cfg).names[6:] == (
        'compass_bias', 'gps_heading_bias', 'odo_sf_bias', 'gps_lambda_x', 'gps_xi_x',
        'gps_lambda_y', 'gps_xi_y')


def test_input_topics_come_from_the_sensor_definitions():
    cfg = load_config(preset='sa-on', overrides={
        'compass.enabled': True, 'fusion.gyro.source': 'imu', 'fusion.odometer.source': 'twist'})
    assert input_topics(cfg) == {
        '/lvnav/gyro/volts': ('sensor_msgs/msg/Imu', 'gyro_imu'),
        '/lvnav/odometer/pulses': ('nav_msgs/msg/Odometry', 'speed'),
        '/lvnav/gps/fix': ('sensor_msgs/msg/NavSatFix', 'gps'),
        '/lvnav/compass/heading': ('sensor_msgs/msg/Imu', 'compass')}


def test_model_lookups_name_the_known_kinds_for_an_unknown_one():
    model = FilterModel.from_config(load_config(preset='sa-on'))
    with pytest.raises(ValueError, match=r"unknown measurement kind 'laser'; known: gyro, "):
        model.measure('laser', np.zeros(model.n))
    with pytest.raises(ValueError, match=r"'map' has no default covariance"):
        model.default_R('map')
    with pytest.raises(ValueError, match=r"'gyro' is an input, not a measurement"):
        model.measure('gyro', np.zeros(model.n))


@pytest.mark.parametrize('sensor', [s.name for s in sensors.SENSORS])
def test_each_sensor_gives_typed_parameters(sensor):
    params = sensors.sensor(sensor).params(load_config(preset='sa-on'))
    assert params is not None and hash(params) is not None   # a frozen dataclass
