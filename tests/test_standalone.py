"""The repository stands alone: a clone needs nothing beside it (issue: stand-alone repo).

`.ci/run` runs `make test` and `make demo` in a clone made in an empty temporary
directory; these tests keep the reason that works from coming back: no file refers
outside the repository, and every map and bag the code, the presets and the tests name
is carried in it with its source and licence.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from lvnav_sim.config import list_presets, load_config
from lvnav_sim.resources import ResourceError, map_path, resolve_path
from lvnav_sim.testing import repo_data

ROOT = Path(os.environ.get('LVNAV_ROOT') or Path(__file__).resolve().parents[1])
OUTSIDE = re.compile(r'\.\./shared|/work/(shared|main)\b')


def _tracked_files() -> list[Path]:
    out = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, check=True,
                         capture_output=True).stdout
    return [ROOT / name for name in out.decode().split('\0') if name]


def test_no_tracked_file_refers_outside_the_repository():
    offenders = []
    for path in _tracked_files():
        if not path.is_file():
            continue  # deleted in the work tree, not yet committed
        data = path.read_bytes()
        if b'\0' in data:
            continue  # binary (bags, compressed maps)
        for n, line in enumerate(data.decode('utf-8', 'replace').splitlines(), 1):
            if OUTSIDE.search(line):
                offenders.append(f'{path.relative_to(ROOT)}:{n}: {line.strip()}')
    assert not offenders, '\n'.join(offenders)


def test_every_preset_map_is_installed_with_the_package():
    maps = {p: load_config(preset=p)['trajectory.map_file'] for p in list_presets()}
    maps = {p: m for p, m in maps.items() if m}
    assert 'default' in maps  # the demo drives on a real road map
    for preset, map_file in maps.items():
        assert map_file.startswith('package://'), f'{preset}: {map_file} depends on the cwd'
        assert resolve_path(map_file).is_file(), f'{preset}: {map_file}'


@pytest.mark.parametrize('name', ['west_oakland.osm.bz2', 'sf_downtown_drive_2017.osm.bz2'])
def test_the_road_maps_are_package_data_with_their_attribution(name):
    path = map_path(name)
    assert path.is_file() and path.stat().st_size > 10_000
    readme = (path.parent / 'README.md').read_text(encoding='utf-8')
    assert name in readme and 'ODbL' in readme and 'OpenStreetMap contributors' in readme


def test_a_package_uri_of_an_unknown_package_says_so():
    with pytest.raises(ResourceError, match=r'package://no_such_pkg/x\.osm: package '
                                            r"'no_such_pkg' is not in the ament index"):
        resolve_path('package://no_such_pkg/x.osm')
    with pytest.raises(ResourceError, match='expected package://<package>/<path>'):
        resolve_path('package://lvnav_sim')


def test_a_plain_path_stays_a_plain_path():
    assert resolve_path('maps/x.osm') == Path('maps/x.osm')


def test_every_carried_bag_is_listed_with_its_licence():
    readme = repo_data('README.md').read_text(encoding='utf-8')
    bags = sorted(p for p in repo_data('bags').iterdir() if p.is_dir())
    assert {b.name for b in bags} >= {'husky_gps_imu_odom', 'rosbag2_talker', 'rosbag2_wbag',
                                      'rosbag2_cdr_test',
                                      'rosbag2_bag_with_topics_and_service_events'}
    for bag in bags:
        assert f'`{bag.name}/`' in readme, f'{bag.name} is not in data/README.md'
        assert (bag / 'metadata.yaml').is_file() and any(bag.glob('*.mcap'))
    for licence in re.findall(r'`bags/([A-Z_0-9]+_LICENSE)`', readme):
        assert repo_data('bags', licence).is_file(), licence
    assert 'ROBOT_LOCALIZATION_LICENSE' in readme and 'ROSBAG2_LICENSE' in readme


def test_ci_runs_the_suite_and_the_demo_in_a_clone_with_nothing_beside_it():
    ci = (ROOT / '.ci' / 'run').read_text(encoding='utf-8')
    assert 'mktemp -d' in ci and 'git clone' in ci
    assert re.search(r'^cd "\$clone"$', ci, re.M)
    assert re.search(r'^make test$', ci, re.M) and re.search(r'^make demo$', ci, re.M)


def test_no_data_file_is_left_out_of_git():
    # a file under data/ or the package maps that git ignores or does not track never
    # reaches a clone (.gitignore's rosbag2_*/ once kept four of the bags out)
    out = subprocess.run(['git', 'ls-files', '--others', '-z', 'data', 'src/lvnav_sim/maps'],
                         cwd=ROOT, check=True, capture_output=True).stdout
    assert not [name for name in out.decode().split('\0') if name]
