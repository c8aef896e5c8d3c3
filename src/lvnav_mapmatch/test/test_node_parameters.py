"""config/mapmatch.yaml lists every matcher and gate parameter with the code's own default."""

import math
from dataclasses import fields
from pathlib import Path

import yaml

from lvnav_mapmatch.matcher import MatcherParams
from lvnav_mapmatch.ros.input_gate import GateParams

YAML = Path(__file__).resolve().parents[1] / 'lvnav_mapmatch' / 'config' / 'mapmatch.yaml'
NODE_ONLY = {'map_file', 'datum_lat_deg', 'datum_lon_deg', 'max_segment_length_m', 'frame_id',
             'marker_radius_m', 'marker_period_s', 'queue_depth', 'match_period_s',
             'min_confidence'}


def test_the_parameter_file_matches_the_matcher_defaults():
    params = yaml.safe_load(YAML.read_text(encoding='utf-8'))['mapmatch_node']['ros__parameters']
    defaults = {f.name: getattr(d, f.name) for d in (MatcherParams(), GateParams())
                for f in fields(d)}
    assert set(params) == set(defaults) | NODE_ONLY
    for name, want in defaults.items():
        assert type(params[name]) is type(want), name  # ROS parameter types must match
        assert math.isclose(params[name], want, rel_tol=1e-12), name
