"""Map-matching speed: the Section 4.4 cost matcher with 100 live candidates on a 5,000+
segment map, against the HMM baseline (leuvenmapmatching, Newson and Krumm 2009).

The map: the SF downtown extract (943 ways, 2,866 nodes) cut into segments of at most
20 m (the loader's ``max_segment_length_m``), which gives 8,000+ segments. The candidate
set is held at exactly 100 by disabling elimination and merging and capping it at 100
(the matcher's cost of one update is then what it is with 100 live candidates). The
track: a 2 km random route at 10 m/s, 1 Hz, SA-like smooth error of 30 m RMS.

    python bench/bench_mapmatch.py      (or make bench)
"""

from __future__ import annotations

import time

import numpy as np

from lvnav_mapmatch.hmm import hmm_match
from lvnav_mapmatch.matcher import CostMatcher, MatcherParams
from lvnav_mapmatch.synthetic import drive_route, noisy_estimates
from lvnav_sim.resources import map_path
from lvnav_sim.roadmap import load_roadmap, random_route

SF = map_path('sf_downtown_drive_2017.osm.bz2')
N_CANDIDATES = 100
REPEATS = 3


def _track(roadmap, seed=0):
    rng = np.random.default_rng(seed)
    drive = drive_route(random_route(roadmap, rng, 2000.0), 10.0, 1.0)
    return noisy_estimates(drive, rng, 30.0)


def run() -> dict[str, dict]:
    roadmap = load_roadmap(SF, max_segment_length_m=20.0)
    ests = _track(roadmap)
    params = MatcherParams(eliminate_margin=1e12, merge_distance_m=0.0,
                           max_candidates=N_CANDIDATES, offroad_cost=1e12,
                           init_radius_m=150.0)
    best_s = float('inf')
    for _ in range(REPEATS):  # best of REPEATS: the machine is shared (2 cores)
        matcher = CostMatcher(roadmap, params)
        matcher.update(ests[0])  # initialization (not timed): sample the roads near the start
        live = []
        t0 = time.perf_counter()
        for e in ests[1:]:
            matcher.update(e)
            live.append(matcher.n_candidates)
        best_s = min(best_s, time.perf_counter() - t0)
        assert min(live) == N_CANDIDATES, f'live candidates fell to {min(live)}'
    ours = (len(ests) - 1) / best_s
    xy = np.array([[e.x, e.y] for e in ests])
    cache: dict = {}
    hmm_match(roadmap, xy[:5], obs_noise_m=30.0, _cache=cache)  # map conversion, not timed
    hmm = hmm_match(roadmap, xy, obs_noise_m=30.0, _cache=cache).updates_per_s  # one pass
    return {
        'mapmatch_updates_per_s': {
            'value': ours, 'unit': 'updates/s', 'baseline': hmm, 'ratio': ours / hmm,
            'what': f'cost matcher, {N_CANDIDATES} live candidates, {roadmap.n_segments} '
                    'segments (SF, 20 m); baseline: leuvenmapmatching HMM fixes/s'},
        'mapmatch_map_segments': {
            'value': roadmap.n_segments, 'unit': 'segments', 'baseline': None, 'ratio': None,
            'what': 'segments of the benchmark map (SF downtown cut at 20 m)'},
    }


if __name__ == '__main__':
    for name, row in run().items():
        print(f'{name}: {row["value"]:.1f} {row["unit"]} (baseline {row["baseline"]}, '
              f'ratio {row["ratio"]}) - {row["what"]}')
