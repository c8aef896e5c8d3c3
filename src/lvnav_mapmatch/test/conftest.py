"""Shared fixtures of the lvnav_mapmatch tests: the real maps (read-only, never copied)."""


import pytest

from lvnav_sim.resources import map_path
from lvnav_sim.roadmap import load_roadmap

SF_PATH = map_path('sf_downtown_drive_2017.osm.bz2')
OAKLAND_PATH = map_path('west_oakland.osm.bz2')


@pytest.fixture(scope='session')
def sf_map():
    return load_roadmap(SF_PATH, max_segment_length_m=20.0)


@pytest.fixture(scope='session')
def oakland_map():
    return load_roadmap(OAKLAND_PATH, max_segment_length_m=20.0)
