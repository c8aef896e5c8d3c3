"""Bad arguments, parameters and sweep files: one line naming what is wrong, non-zero exit.

Each case is a real process: the ``lvnav`` command (exit code 2, one line on stderr)
or a node started as ``ros2 run`` starts it (a ``-p name:=value`` of the wrong type:
``<node>: parameter <name>: expected <type>, got <value> (<its type>)``, exit code 2).
"""

import subprocess
import sys

import pytest

from lvnav_sim.config import load_config
from lvnav_sim.testing import launch


def _lvnav(*args):
    return subprocess.run([sys.executable, '-m', 'lvnav_sim.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def _one_line(proc):
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    from lvnav_sim.sim_cli import simulate_to_bag

    path = tmp_path_factory.mktemp('bad_parameters') / 'run'
    simulate_to_bag(load_config(preset='sa-on', overrides={'run.duration_s': 20.0}), path)
    return path


# --- lvnav arguments ----------------------------------------------------------------------

@pytest.mark.parametrize(('value', 'message'), [
    ('nan', "argument --at: 'nan' is not a finite number"),
    ('inf', "argument --at: 'inf' is not a finite number"),
    ('-1', 'argument --at: -1 s is negative'),
    ('soon', "argument --at: 'soon' is not a number"),
    ('1e9', r'time 1000000000.0 s is outside the analysed span'),
])
def test_budget_at_outside_the_drive_is_refused(tmp_path, value, message):
    proc = _lvnav('budget', '--preset', 'gm-example', '--json', tmp_path / 'b.json',
                  f'--at={value}')
    assert proc.returncode == 2
    line = _one_line(proc)
    assert line.startswith('lvnav budget: ') and message in line, line


@pytest.mark.parametrize(('value', 'message'), [
    ('-5', 'argument --gps-until: -5 s is negative'),
    ('nan', "argument --gps-until: 'nan' is not a finite number"),
])
def test_fuse_gps_until_must_be_a_time(sim_bag, tmp_path, value, message):
    proc = _lvnav('fuse', '--bag', sim_bag, '--out', tmp_path / 'o', f'--gps-until={value}')
    assert proc.returncode == 2
    assert message in _one_line(proc)
    assert not (tmp_path / 'o').exists()


def test_fuse_inputs_names_the_kinds_there_are(sim_bag, tmp_path):
    proc = _lvnav('fuse', '--bag', sim_bag, '--out', tmp_path / 'o', '--inputs', 'laser')
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "unknown input kind 'laser'" in line
    assert 'gyro, odometer, speed, gps, compass, gps_heading, map' in line


def test_fuse_inputs_the_configuration_does_not_enable(sim_bag, tmp_path):
    proc = _lvnav('fuse', '--bag', sim_bag, '--out', tmp_path / 'o', '--inputs', 'compass')
    assert proc.returncode == 2
    line = _one_line(proc)
    assert line.startswith('lvnav fuse: --inputs compass: the configuration enables none')
    assert 'it enables: gps, gyro, odometer' in line


def test_montecarlo_at_must_be_a_time():
    proc = _lvnav('montecarlo', '--preset', 'sa-off', '--runs', '2', '--json', '-',
                  '--at', '100', 'nan')
    assert proc.returncode == 2
    assert "argument --at: 'nan' is not a finite number" in _one_line(proc)


@pytest.mark.parametrize('option', ['--fix-sigma', '--max-segment'])
@pytest.mark.parametrize('value', ['0', '-3', 'nan'])
def test_mapmatch_sigma_and_segment_must_be_positive(tmp_path, option, value):
    proc = _lvnav('mapmatch', '--map', tmp_path / 'm.geojson', '--fixes', tmp_path / 't.csv',
                  '--json', tmp_path / 'o.json', f'{option}={value}')
    assert proc.returncode == 2
    assert f'argument {option}: ' in _one_line(proc)


def test_budget_recover_needs_a_bag(tmp_path):
    proc = _lvnav('budget', '--preset', 'gm-example', '--recover', '--json', tmp_path / 'b')
    assert proc.returncode == 2
    assert _one_line(proc) == 'lvnav budget: --recover applies to --bag only'


def test_lvnav_help_documents_the_exit_codes():
    proc = _lvnav('--help')
    assert proc.returncode == 0
    text = ' '.join(proc.stdout.split())
    assert 'exit codes: 0 done; 1 the command ran but part of the work failed' in text
    assert '2 bad arguments, configuration or input file' in text


# --- sweep files --------------------------------------------------------------------------

SWEEPS = {
    'malformed.yaml': ('preset: gm-example\naxes: [unclosed\n',
                       "is not valid YAML: expected ',' or ']', but got '<stream end>' at line 3"),
    'unknown_axis_key.yaml': ('preset: gm-example\naxes: {tau_x: [1, 2]}\n',
                              "axes.tau_x: unknown key 'tau_x': gm-example has tau_r"),
    'misspelt_schema_key.yaml': ('preset: sa-on\naxes: {gyro.nosie_rms_rad_s: [1, 2]}\n',
                                 "did you mean 'gyro.noise_rms_rad_s'?"),
    'unknown_set_key.yaml': ('preset: gm-example\nset: {tau_q: 1}\naxes: {tau_r: [1]}\n',
                             "set: unknown key 'tau_q'"),
    'unknown_field.yaml': ('preset: gm-example\naxes: {tau_r: [1, 2]}\nfoo: 1\n',
                           'unknown field(s) foo'),
    'wrong_type.yaml': ('preset: gm-example\naxes: {tau_r: [1]}\ncompute: {budget: maybe}\n',
                        "compute.budget: expected true or false, got 'maybe'"),
    'empty_grid.yaml': ('preset: gm-example\naxes: {tau_r: []}\n',
                        'axes.tau_r: an axis needs at least one value'),
    'no_axes.yaml': ('preset: gm-example\naxes: {}\n', 'axes: expected a mapping'),
    'empty.yaml': ('', 'a sweep file is a mapping with preset and axes'),
    'binary.yaml': (b'\xff\xfe\x00garbage', 'is not a text file'),
}


@pytest.mark.parametrize('name', list(SWEEPS))
def test_a_bad_sweep_file_is_one_line_naming_the_file(tmp_path, name):
    content, message = SWEEPS[name]
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding='utf-8')
    proc = _lvnav('sweep', path, '--json', tmp_path / 'o.json', '--no-progress')
    assert proc.returncode == 2
    line = _one_line(proc)
    assert line.startswith(f'lvnav sweep: {path}') and message in line, line


# --- node parameters ----------------------------------------------------------------------

NODE_CASES = [
    ('lvnav_sim', 'bag_play', 'rate', 'abc', "expected double, got 'abc' (string)"),
    ('lvnav_sim', 'bag_play', 'rate', '5', "expected double, got '5' (integer)"),
    ('lvnav_mapmatch', 'mapmatch_node', 'psi_x', 'abc', "expected double, got 'abc' (string)"),
    ('lvnav_fusion', 'analysis_node', 'at_s', 'abc', "expected double, got 'abc' (string)"),
    ('lvnav_fusion', 'analysis_node', 'bag', '5', "expected string, got '5' (integer)"),
]


@pytest.mark.ros
@pytest.mark.parametrize(('package', 'node', 'name', 'value', 'message'), NODE_CASES)
def test_a_parameter_of_the_wrong_type_is_one_line_and_exit_2(tmp_path, package, node, name,
                                                              value, message):
    log = tmp_path / 'node.log'
    proc = launch(package, node, ros_args=['-p', f'{name}:={value}'], log_path=log)
    try:
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = log.read_text(errors='replace').strip().splitlines()
    assert code == 2, lines
    assert lines == [f'{node}: parameter {name}: {message}'], lines


@pytest.mark.ros
@pytest.mark.parametrize(('node', 'args', 'message'), [
    ('bag_play', ['b', '-r', 'abc'], "argument -r/--rate: 'abc' is not a number"),
    ('bag_play', ['b', '-r', '0'], 'argument -r/--rate: 0 is not > 0'),
    ('bag_play', ['b', '--start-offset', '-3'],
     'argument --start-offset: -3 s is negative; give a time >= 0 s'),
    ('bag_record', ['--discovery-period', 'nan'],
     "argument --discovery-period: 'nan' is not a finite number"),
])
def test_a_bad_node_option_is_one_line_and_exit_2(tmp_path, node, args, message):
    log = tmp_path / 'node.log'
    proc = launch('lvnav_sim', node, args=args, log_path=log, cwd=tmp_path)
    try:
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = log.read_text(errors='replace').strip().splitlines()
    assert code == 2, lines
    assert lines == [f'{node}: error: {message} (see {node} --help)'], lines
