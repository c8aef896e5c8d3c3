"""A malformed road map given to each of its users is ONE line naming the file and what is
wrong, and a non-zero exit (issue 17): ``lvnav mapmatch --map``, ``mapmatch_node``
(``map_file``), the simulator's route trajectory (``trajectory.map_file``) through
``lvnav simulate`` and ``sim_node``. The files are written in tmp_path from the real map."""

import bz2
import json
import re
import subprocess

import pytest

from lvnav_sim.roadmap import RoadMapError, load_roadmap
from lvnav_sim.testing import launch, resolve_executable, stop

from .conftest import OAKLAND_PATH


def _truncated(tmp_path):
    raw = OAKLAND_PATH.read_bytes()
    path = tmp_path / 'west_oakland.osm.bz2'
    path.write_bytes(raw[:len(raw) // 2])
    return path


def _no_ways(tmp_path):
    xml = bz2.decompress(OAKLAND_PATH.read_bytes()).decode('utf-8')
    path = tmp_path / 'nodes_only.osm'
    path.write_text(re.sub(r'<way .*?</way>', '', xml, flags=re.S), encoding='utf-8')
    return path


def _points(tmp_path):
    m = load_roadmap(OAKLAND_PATH)
    lat, lon = m.to_geodetic(m.vertex_xy[:50])
    path = tmp_path / 'points.geojson'
    path.write_text(json.dumps({'type': 'FeatureCollection', 'features': [
        {'type': 'Feature', 'properties': {'highway': 'residential'},
         'geometry': {'type': 'Point', 'coordinates': [float(b), float(a)]}}
        for a, b in zip(lat, lon, strict=True)]}), encoding='utf-8')
    return path


MAPS = {'truncated_bz2': _truncated, 'no_ways': _no_ways, 'geojson_points': _points}


def _message(path):
    with pytest.raises(RoadMapError) as info:
        load_roadmap(path)
    return str(info.value)


def _lines(text):
    return [ln for ln in text.splitlines() if ln.strip()]


@pytest.mark.parametrize('case', sorted(MAPS))
def test_lvnav_mapmatch_prints_one_line(tmp_path, case):
    path = MAPS[case](tmp_path)
    fixes = tmp_path / 'fixes.csv'
    fixes.write_text('t,lat,lon\n0,37.81,-122.29\n1,37.8101,-122.29\n', encoding='utf-8')
    out = subprocess.run([str(resolve_executable('lvnav_sim', 'lvnav')), 'mapmatch', '--map',
                          str(path), '--fixes', str(fixes), '--json', str(tmp_path / 'o.json')],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 2
    assert _lines(out.stderr) == [f'lvnav mapmatch: {_message(path)}']
    assert str(path) in out.stderr


@pytest.mark.parametrize('case', sorted(MAPS))
def test_lvnav_simulate_route_prints_one_line(tmp_path, case):
    path = MAPS[case](tmp_path)
    out = subprocess.run([str(resolve_executable('lvnav_sim', 'lvnav')), 'simulate', '--set',
                          'trajectory.kind=route', '--set', f'trajectory.map_file={path}',
                          '--duration', '10', '--bag', str(tmp_path / 'bag')],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 2
    assert _lines(out.stderr) == [f'lvnav simulate: configuration error: trajectory.map_file: '
                                  f'{_message(path)}']


def _node_lines(tmp_path, package, executable, ros_args):
    log = tmp_path / 'node.log'
    proc = launch(package, executable, log_path=log, ros_args=ros_args)
    try:
        code = proc.wait(timeout=90)
    finally:
        stop(proc)
    return code, _lines(log.read_text(errors='replace'))


@pytest.mark.ros
@pytest.mark.parametrize('case', sorted(MAPS))
def test_mapmatch_node_prints_one_line_and_exits_2(tmp_path, case):
    path = MAPS[case](tmp_path)
    code, lines = _node_lines(tmp_path, 'lvnav_mapmatch', 'mapmatch_node',
                              ['-p', f'map_file:={path}'])
    assert (code, lines) == (2, [f'mapmatch_node: configuration error: {_message(path)}'])


@pytest.mark.ros
def test_sim_node_route_prints_one_line_and_exits_2(tmp_path):
    path = _truncated(tmp_path)
    code, lines = _node_lines(tmp_path, 'lvnav_sim', 'sim_node',
                              ['-p', 'trajectory.kind:=route',
                               '-p', f'trajectory.map_file:={path}'])
    assert (code, lines) == (2, [f'sim_node: configuration error: trajectory.map_file: '
                                 f'{_message(path)}'])
