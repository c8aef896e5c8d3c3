"""The baselines: two public HMM map-matchers (Newson and Krumm 2009), each configured as
its own documentation recommends, on the same :class:`~lvnav_sim.roadmap.RoadMap`.

- ``leuven``: ``leuvenmapmatching.DistanceMatcher`` 1.1.4 (Meert and Verbeke 2018), the
  settings of its OpenStreetMap example (docs/usage/openstreetmap.rst: ``max_dist=100``,
  ``max_dist_init=25``, ``min_prob_norm=0.001``, ``non_emitting_length_factor=0.75``,
  ``obs_noise=50``, ``obs_noise_ne=75``, ``dist_noise=50``, ``non_emitting_states=True``,
  ``max_lattice_width=5``) with the three noise figures scaled to the track's own fix
  sigma (the docs define ``obs_noise`` as the noise's standard deviation; their example
  track is a phone's), on the map as OSM draws it (one edge per pair of consecutive way
  nodes, as the example builds it, not cut into pieces), with its rtree index
  (``use_rtree=True, index_edges=True``, as in the example).
- ``fastmm``: fastmm 0.3.2 (FMM, Yang and Gidofalvi 2018, in C++), the settings its README
  gives: ``max_candidates=8``, ``candidate_search_radius=50`` m ("should exceed typical
  GPS errors"), ``gps_error`` = the fix sigma, the UBODT bound ``delta`` = 3 x the largest
  step between fixes (at least 300 m: "2-3x your expected maximum distance between
  consecutive GPS points"; and at least the longest edge, else the table is empty), and
  ``reverse_tolerance=20`` m (its advice for tracks that stand still: GPS jitter would
  otherwise read as driving backwards).

Both are *offline* smoothers: they see the whole track, future fixes included; ours is
causal. Both use the directed arcs (one-way rules included) in ENU metres. Time spent
converting the map (and fastmm's UBODT precomputation) is reported as ``prepare_s``, not
in ``updates_per_s``: the matchers' authors precompute it once per map.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from lvnav_sim.roadmap import RoadMap

__all__ = ['BASELINES', 'BaselineMatch', 'BaselineResult', 'FmmBaseline', 'LeuvenBaseline',
           'baseline']

# leuvenmapmatching's OSM example (docs/usage/openstreetmap.rst), for obs_noise = 50 m
_LEUVEN_DOC = {'max_dist': 100.0, 'max_dist_init': 25.0, 'min_prob_norm': 0.001,
               'non_emitting_length_factor': 0.75, 'non_emitting_states': True,
               'max_lattice_width': 5}
_LEUVEN_DOC_NOISE_M = 50.0
_LEUVEN_DOC_NOISE_NE_M = 75.0
_LEUVEN_DOC_DIST_NOISE_M = 50.0
# fastmm README (0.3.2)
FMM_MAX_CANDIDATES = 8
FMM_SEARCH_RADIUS_M = 50.0
FMM_REVERSE_TOLERANCE_M = 20.0
FMM_MIN_DELTA_M = 300.0


@dataclass(frozen=True)
class BaselineMatch:
    """One observation's match (``segment``/``way_id``/``xy`` None when unmatched)."""

    segment: int | None
    way_id: int | None
    xy: np.ndarray | None


@dataclass(frozen=True)
class BaselineResult:
    name: str
    matches: list[BaselineMatch]
    elapsed_s: float  # matching only, wall clock
    prepare_s: float = 0.0  # map conversion (and UBODT) for this map, once
    cpu_s: float = math.nan  # matching only, this process's CPU time (time.process_time)

    @property
    def updates_per_s(self) -> float:
        return len(self.matches) / self.elapsed_s if self.elapsed_s > 0 else math.inf

    @property
    def matched_fraction(self) -> float:
        return float(np.mean([m.segment is not None for m in self.matches])) \
            if self.matches else 0.0


_NONE = BaselineMatch(None, None, None)


@contextlib.contextmanager
def _quiet_fds():
    """Silence a C++ library's own logging on fd 1 and 2 (fastmm logs every step)."""
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, 'wb') as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


class LeuvenBaseline:
    """leuvenmapmatching's DistanceMatcher with its documented OSM settings."""

    name = 'leuven'
    label = 'leuvenmapmatching 1.1.4 DistanceMatcher (documented OSM settings)'

    def __init__(self, roadmap: RoadMap, fix_sigma_m: float) -> None:
        from leuvenmapmatching.map.inmem import InMemMap

        logging.getLogger('be.kuleuven.cs.dtai.mapmatching').setLevel(logging.ERROR)
        t0 = time.perf_counter()
        self.map = roadmap
        con = InMemMap('lvnav', use_latlon=False, use_rtree=True, index_edges=True)
        for v, (x, y) in enumerate(roadmap.vertex_xy):
            con.add_node(int(v), (float(y), float(x)))  # leuven locations are (y, x)
        self._arc_seg: dict[tuple[int, int], int] = {}
        for tail, head, seg in zip(roadmap.arc_tail, roadmap.arc_head, roadmap.arc_segment,
                                   strict=True):
            con.add_edge(int(tail), int(head))
            self._arc_seg[(int(tail), int(head))] = int(seg)
        self._con = con
        scale = fix_sigma_m / _LEUVEN_DOC_NOISE_M
        self.settings = dict(_LEUVEN_DOC, obs_noise=fix_sigma_m,
                             obs_noise_ne=_LEUVEN_DOC_NOISE_NE_M * scale,
                             dist_noise=_LEUVEN_DOC_DIST_NOISE_M * scale)
        self.prepare_s = time.perf_counter() - t0

    def match(self, xy: np.ndarray) -> BaselineResult:
        """Match the ENU track ``xy`` (n, 2); restarted after a fix no state explains."""
        from leuvenmapmatching.matcher.distance import DistanceMatcher

        path = [(float(y), float(x)) for x, y in np.asarray(xy, dtype=float)]
        out: list[BaselineMatch | None] = [None] * len(path)
        t0, c0 = time.perf_counter(), time.process_time()
        start = 0
        while start < len(path):
            matcher = DistanceMatcher(self._con, only_edges=True, **self.settings)
            _, last = matcher.match(path[start:])
            best = matcher.lattice_best or []
            for m in best:
                k = start + int(m.obs)
                if m.obs_ne != 0 or out[k] is not None:
                    continue
                seg = self._arc_seg.get((int(m.edge_m.l1), int(m.edge_m.l2)))
                if seg is None:
                    continue
                py, px = m.edge_m.pi
                out[k] = BaselineMatch(seg, int(self.map.way_id[seg]),
                                       np.array([float(px), float(py)]))
            start += 1 if not best else int(last) + 1
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        return BaselineResult(self.name, [m or _NONE for m in out], elapsed, self.prepare_s,
                              cpu)


class FmmBaseline:
    """fastmm's FastMapMatch (FMM, C++) with the settings of its README."""

    name = 'fastmm'
    label = 'fastmm 0.3.2 FastMapMatch (FMM, C++; README settings)'

    def __init__(self, roadmap: RoadMap, fix_sigma_m: float, delta_m: float = FMM_MIN_DELTA_M
                 ) -> None:
        import fastmm

        t0 = time.perf_counter()
        self.map = roadmap
        self.fix_sigma_m = fix_sigma_m
        self._cache = tempfile.TemporaryDirectory(prefix='lvnav_fmm_')
        with _quiet_fds():
            net = fastmm.Network()
            for arc, (tail, head, seg, fwd) in enumerate(zip(
                    roadmap.arc_tail, roadmap.arc_head, roadmap.arc_segment,
                    roadmap.arc_forward, strict=True)):
                a, b = roadmap.xy0[seg], roadmap.xy1[seg]
                if not fwd:
                    a, b = b, a
                net.add_edge(arc, source=int(tail), target=int(head),
                             geom=[(float(a[0]), float(a[1])), (float(b[0]), float(b[1]))])
            net.finalize()
            self._net = net  # the matcher keeps a reference to it
            self._matcher = fastmm.FastMapMatch(net, fastmm.TransitionMode.SHORTEST,
                                                max_distance_between_candidates=delta_m,
                                                cache_dir=self._cache.name)
        self.delta_m = delta_m
        self.prepare_s = time.perf_counter() - t0

    def match(self, xy: np.ndarray, t: np.ndarray | None = None) -> BaselineResult:
        import fastmm

        xy = np.asarray(xy, dtype=float)
        n = len(xy)
        pts = [(float(x), float(y)) for x, y in xy]
        out: list[BaselineMatch | None] = [None] * n
        t0, c0 = time.perf_counter(), time.process_time()
        with _quiet_fds():
            traj = fastmm.Trajectory.from_xy_tuples(pts)
            res = self._matcher.match(traj, max_candidates=FMM_MAX_CANDIDATES,
                                      candidate_search_radius=FMM_SEARCH_RADIUS_M,
                                      gps_error=self.fix_sigma_m,
                                      reverse_tolerance=FMM_REVERSE_TOLERANCE_M)
            for sub in res.subtrajectories:
                if sub.error_code != fastmm.MatchErrorCode.SUCCESS:
                    continue
                for s in sub.segments:
                    if not s.edges:
                        continue
                    for cand, edge in ((s.p0, s.edges[0]), (s.p1, s.edges[-1])):
                        k = int(cand.trajectory_index)
                        if 0 <= k < n and out[k] is None:
                            seg = int(self.map.arc_segment[int(edge.edge_id)])
                            out[k] = BaselineMatch(seg, int(self.map.way_id[seg]),
                                                   np.array([cand.x, cand.y], dtype=float))
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        return BaselineResult(self.name, [m or _NONE for m in out], elapsed, self.prepare_s,
                              cpu)


BASELINES = {'leuven': LeuvenBaseline, 'fastmm': FmmBaseline}


def baseline(name: str, roadmap: RoadMap, fix_sigma_m: float, xy: np.ndarray | None = None):
    """The baseline ``name`` on ``roadmap``; fastmm's UBODT bound from the track ``xy``
    (3 x its largest step, at least 300 m) when given."""
    if name == 'fastmm':
        # the UBODT must span at least the longest edge, or it holds no path at all
        delta = max(FMM_MIN_DELTA_M, 1.01 * float(roadmap.length.max()))
        if xy is not None and len(xy) > 1:
            step = float(np.max(np.hypot(*np.diff(np.asarray(xy, float), axis=0).T)))
            delta = max(delta, 3.0 * step) if math.isfinite(step) else delta
        return FmmBaseline(roadmap, fix_sigma_m, delta_m=delta)
    return BASELINES[name](roadmap, fix_sigma_m)
