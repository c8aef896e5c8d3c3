"""Stored matches of the cost matcher on the real Denver traces (and one synthetic drive),
and how to refresh them.

``test_stored_matches.py`` runs :class:`~lvnav_mapmatch.matcher.CostMatcher` as
``lvnav mapmatch-eval --real`` does (the constant-velocity filter of
:func:`~lvnav_mapmatch.tracks.fuse_track` with ``--fix-sigma 10``, default parameters, the
osmnx graph cut into 20 m segments) on ``data/tracks/denver_mappymatch/sample_trace_{1,2,3}.csv``
and compares every fix's match with ``stored/denver_matches.csv``: status, lock, segment,
OSM way and number of live candidates exactly, the matched point, confidence and recent
cost to rounding. Trace 1 never touches the graph and trace 3 only at a corner (the
matcher re-initializes on every fix there); trace 2 enters the graph, locks and holds
several candidates on the way. One synthetic drive beside them keeps many candidates
alive for long (30 m of smooth error, SA on, on the SF map: the numpy pair path,
merging, D13's twins): ``sf_sa_on_seed4``, a 3 km random route (seed 4) at 10 m/s, 1 Hz
(:mod:`lvnav_mapmatch.synthetic`). The traces and the graph are BSD-3 / ODbL
(``data/tracks/denver_mappymatch/LICENSE``), the SF map ODbL (lvnav_sim's maps).

The file holds the matches of the matcher before its speed work (commit ca759e4, issue
13): the faster candidate search must give the same matches. A deliberate change of the
matcher's behaviour refreshes it (review the diff, say why in the commit)::

    source tools/ros_env.sh && python src/lvnav_mapmatch/test/stored_matches.py --refresh
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from lvnav_mapmatch.graphml import load_any_map
from lvnav_mapmatch.matcher import CostMatcher, MatcherParams
from lvnav_mapmatch.synthetic import drive_route, noisy_estimates
from lvnav_mapmatch.tracks import fuse_track, read_track
from lvnav_sim.resources import map_path
from lvnav_sim.roadmap import load_roadmap, random_route
from lvnav_sim.testing import repo_data

STORED = Path(__file__).resolve().parent / 'stored' / 'denver_matches.csv'
DENVER = repo_data('tracks', 'denver_mappymatch')
TRACKS = ('sample_trace_1.csv', 'sample_trace_2.csv', 'sample_trace_3.csv')
FIX_SIGMA_M = 10.0
COLUMNS = ('track', 'fix', 'status', 'locked', 'segment', 'way_id', 'n_candidates', 'x_m',
           'y_m', 'confidence', 'best_cost')


def _cell(v) -> str:
    if v is None:
        return ''
    if isinstance(v, float):
        return repr(v)  # the shortest string that reads back as the same float
    return str(v)


def _runs(params_cls):
    """(name, road map, estimates, parameters) of every stored run."""
    roadmap = load_any_map(DENVER / 'osmnx_drive_graph.graphml', max_segment_length_m=20.0)
    for name in TRACKS:
        ests = fuse_track(read_track(DENVER / name), roadmap.datum, fix_sigma_m=FIX_SIGMA_M)
        yield name, roadmap, ests, params_cls(default_position_sigma_m=FIX_SIGMA_M)
    sf = load_roadmap(map_path('sf_downtown_drive_2017.osm.bz2'), max_segment_length_m=20.0)
    rng = np.random.default_rng(4)
    drive = drive_route(random_route(sf, rng, 3000.0), 10.0, 1.0)
    yield 'sf_sa_on_seed4', sf, noisy_estimates(drive, rng, 30.0), params_cls()


def match_rows(matcher_cls=CostMatcher, params_cls=MatcherParams) -> list[dict[str, str]]:
    """Every fix's match on every stored run, as the CSV's rows (strings)."""
    rows = []
    for name, roadmap, ests, params in _runs(params_cls):
        matcher = matcher_cls(roadmap, params)
        for k, e in enumerate(ests):
            m = matcher.update(e)
            xy = (None, None) if m.xy is None else (float(m.xy[0]), float(m.xy[1]))
            vals = (name, k, m.status, int(m.locked), m.segment, m.way_id, m.n_candidates,
                    *xy, float(m.confidence), float(m.best_cost))
            rows.append({c: _cell(v) for c, v in zip(COLUMNS, vals, strict=True)})
    return rows


def read_stored() -> list[dict[str, str]]:
    with STORED.open(newline='', encoding='utf-8') as fh:
        return list(csv.DictReader(fh))


def write_stored(rows: list[dict[str, str]]) -> None:
    STORED.parent.mkdir(parents=True, exist_ok=True)
    with STORED.open('w', newline='', encoding='utf-8') as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, lineterminator='\n')
        w.writeheader()
        w.writerows(rows)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--refresh', action='store_true', help=f'rewrite {STORED.name}')
    args = ap.parse_args(argv)
    rows = match_rows()
    if args.refresh:
        write_stored(rows)
        print(f'wrote {len(rows)} matches to {STORED}')
        return 0
    same = rows == read_stored()
    print(f'{len(rows)} matches, {"identical to" if same else "differ from"} {STORED}')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
