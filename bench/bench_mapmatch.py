"""Map-matching speed: the Section 4.4 cost matcher against the two public HMM matchers
(:mod:`lvnav_mapmatch.hmm`: leuvenmapmatching with its documented OSM settings, fastmm's
C++ FMM with its README settings), all on the same track in the same process.

The maps: the SF downtown extract (943 ways, 2,866 nodes, 8,324 segments of at most
20 m, the matcher's own cut) laid out ``TILES`` times side by side, 3 km apart (one
``RoadMap``, 50,000+ segments: the size the issue asks for, with the matcher's own
segment length and real street geometry in every tile); the baselines get the same
tiled roads as OSM draws them (one edge per pair of consecutive way nodes, as their
docs build a map). The track: a 5 km random route at 10 m/s, 1 Hz, smooth error of 5 m
(SA off).

What is timed: only the matching. For ours, the loop of ``CostMatcher.update`` over the
whole track (initialization from the first fix, elimination and merging as in use), a
fresh matcher per pass, best of ``REPEATS`` passes; loading the map, building its
STRtree and graph, and constructing the matcher (the connectivity table) are timed
apart and reported, not in fixes/s. For the baselines, ``match`` over the whole track,
one pass; their map conversion (fastmm's UBODT too) is reported apart. Each figure is
given twice: wall clock (``time.perf_counter``) and this process's CPU time
(``time.process_time``). On a shared machine the wall figure is the CPU figure
stretched by the time the process waited for a core (the load average is printed with
it); no threads, Dask or other work run inside the timed loops (the live thread count is
printed), and the garbage collector's share of the loop is measured (``gc.callbacks``).
A second row holds 100 live candidates on the 20 m map (elimination and merging off):
the cost of one update at the thesis's worst case.

    python bench/bench_mapmatch.py      (or make bench)
"""

from __future__ import annotations

import gc
import os
import threading
import time

import numpy as np

from lvnav_mapmatch.hmm import baseline
from lvnav_mapmatch.matcher import CostMatcher, MatcherParams
from lvnav_mapmatch.synthetic import drive_route, noisy_estimates
from lvnav_sim.resources import map_path
from lvnav_sim.roadmap import RoadMap, load_roadmap, random_route

SF = map_path('sf_downtown_drive_2017.osm.bz2')
TILES = 7
TILE_SPACING_M = 3000.0
N_CANDIDATES = 100
REPEATS = 3
SIGMA_M = 5.0


def tiled(roadmap: RoadMap, tiles: int, spacing_m: float = TILE_SPACING_M) -> RoadMap:
    """``tiles`` copies of ``roadmap`` side by side (East, ``spacing_m`` apart), one map."""
    nv = len(roadmap.vertex_xy)
    shift = [np.array([k * spacing_m, 0.0]) for k in range(tiles)]
    return RoadMap(datum=roadmap.datum,
                   xy0=np.vstack([roadmap.xy0 + s for s in shift]),
                   xy1=np.vstack([roadmap.xy1 + s for s in shift]),
                   way_id=np.concatenate([roadmap.way_id] * tiles),
                   oneway=np.concatenate([roadmap.oneway] * tiles),
                   start=np.concatenate([roadmap.start + k * nv for k in range(tiles)]),
                   end=np.concatenate([roadmap.end + k * nv for k in range(tiles)]),
                   vertex_xy=np.vstack([roadmap.vertex_xy + s for s in shift]),
                   highway=np.concatenate([roadmap.highway] * tiles),
                   source=f'{roadmap.source} x {tiles}')


def _track(roadmap, length_m, sigma_m, seed=0):
    rng = np.random.default_rng(seed)
    drive = drive_route(random_route(roadmap, rng, length_m), 10.0, 1.0)
    return noisy_estimates(drive, rng, sigma_m)


class _GcClock:
    """Time spent in the garbage collector while active (``gc.callbacks``)."""

    def __init__(self) -> None:
        self.seconds, self.collections, self._t0 = 0.0, 0, 0.0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._t0 = time.perf_counter()
        else:
            self.seconds += time.perf_counter() - self._t0
            self.collections += 1

    def __enter__(self) -> _GcClock:
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc) -> None:
        gc.callbacks.remove(self)


def _ours(roadmap, ests, params) -> dict:
    """Best-of-``REPEATS`` wall and CPU fixes/s of a fresh matcher over ``ests``."""
    wall, cpu, build = [], [], []
    with _GcClock() as gc_clock:
        for _ in range(REPEATS):  # best of REPEATS: the machine is shared (2 cores)
            t0 = time.perf_counter()
            matcher = CostMatcher(roadmap, params)
            build.append(time.perf_counter() - t0)
            gc_before = gc_clock.seconds
            t0, c0 = time.perf_counter(), time.process_time()
            for e in ests:
                matcher.update(e)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            gc_s = gc_clock.seconds - gc_before
    return {'wall': len(ests) / min(wall), 'cpu': len(ests) / min(cpu),
            'wall_median': len(ests) / float(np.median(wall)), 'build_s': min(build),
            'gc_share': gc_s / wall[-1], 'gc_collections': gc_clock.collections}


def _held_100(roadmap, ests) -> float:
    params = MatcherParams(eliminate_margin=1e12, merge_distance_m=0.0,
                           max_candidates=N_CANDIDATES, offroad_cost=1e12, init_radius_m=150.0)
    best = float('inf')
    for _ in range(REPEATS):
        matcher = CostMatcher(roadmap, params)
        matcher.update(ests[0])  # initialization (not timed)
        live = []
        t0 = time.perf_counter()
        for e in ests[1:]:
            matcher.update(e)
            live.append(matcher.n_candidates)
        best = min(best, time.perf_counter() - t0)
        assert min(live) == N_CANDIDATES, f'live candidates fell to {min(live)}'
    return (len(ests) - 1) / best


def _load() -> str:
    return f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores'


def run() -> dict[str, dict]:
    t0 = time.perf_counter()
    coarse = load_roadmap(SF, max_segment_length_m=20.0)
    fine = tiled(coarse, TILES)
    load_s = time.perf_counter() - t0
    uncut = tiled(load_roadmap(SF, datum=coarse.datum, max_segment_length_m=1e6), TILES)
    ests = _track(fine, 5000.0, SIGMA_M)
    xy = np.array([[e.x, e.y] for e in ests])
    load_before = _load()
    ours = _ours(fine, ests, MatcherParams(default_position_sigma_m=SIGMA_M))
    rows: dict[str, dict] = {}
    what = (f'cost matcher, default parameters, {fine.n_segments:,} segments (SF x {TILES}, '
            f'20 m), {len(ests)} fixes at 1 Hz, 5 m error; wall clock, best of {REPEATS} '
            f'(median {ours["wall_median"]:.0f}); CPU {ours["cpu"]:.0f} fixes/s; '
            f'{_load()} (before: {load_before}); {threading.active_count()} thread(s); '
            f'GC {100 * ours["gc_share"]:.1f} % of a pass; not timed: map load + index '
            f'{load_s:.1f} s, matcher construction {ours["build_s"]:.1f} s')
    rows['mapmatch_fixes_per_s'] = {'value': ours['wall'], 'unit': 'fixes/s',
                                    'baseline': None, 'ratio': None, 'what': what}
    rows['mapmatch_cpu_fixes_per_s'] = {
        'value': ours['cpu'], 'unit': 'fixes/s (CPU)', 'baseline': None, 'ratio': None,
        'what': 'the row above in CPU time (time.process_time, best of '
                f'{REPEATS}): what the code costs, without the wait for a shared core'}
    for name in ('leuven', 'fastmm'):
        b = baseline(name, uncut, SIGMA_M, xy)
        res = b.match(xy)
        cpu = len(xy) / res.cpu_s
        rows[f'mapmatch_vs_{name}_fixes_per_s'] = {
            'value': ours['wall'], 'unit': 'fixes/s', 'baseline': res.updates_per_s,
            'ratio': ours['wall'] / res.updates_per_s,
            'what': f'ours (row above) / {b.label}, same track, {len(uncut.arc_tail):,} arcs, '
                    f'wall clock; in CPU time {ours["cpu"]:.0f} / {cpu:.0f} = '
                    f'{ours["cpu"] / cpu:.3g}; map conversion {res.prepare_s:.2f} s not '
                    f'timed; matched {100 * res.matched_fraction:.0f} %; {_load()}'}
    held = _held_100(coarse, _track(coarse, 2000.0, 30.0))
    rows['mapmatch_100_candidates_updates_per_s'] = {
        'value': held, 'unit': 'updates/s', 'baseline': None, 'ratio': None,
        'what': f'cost matcher, 100 live candidates held, {coarse.n_segments:,} segments '
                '(SF, 20 m), 30 m error, wall clock'}
    rows['mapmatch_map_segments'] = {
        'value': fine.n_segments, 'unit': 'segments', 'baseline': None, 'ratio': None,
        'what': f'segments of the benchmark map (SF downtown x {TILES}, 20 m)'}
    return rows


if __name__ == '__main__':
    for name, row in run().items():
        print(f'{name}: {row["value"]:.1f} {row["unit"]} (baseline {row["baseline"]}, '
              f'ratio {row["ratio"]}) - {row["what"]}')
