"""``lvnav mapmatch-eval --real``: real recorded tracks, our matcher beside the baselines.

For each track (CSV / GPX / bag, :mod:`lvnav_mapmatch.tracks`) on a map (OSM XML, GeoJSON
or osmnx GraphML, :func:`lvnav_mapmatch.graphml.load_any_map`):

- **lvnav**: the track is fused by the constant-velocity filter of ``lvnav mapmatch``
  (a recorded track has no gyro or odometer) and matched causally, one fix at a time, on
  the map cut into 20 m segments; a fix counts as matched when the matcher is locked.
  Its fixes/s include the filter, not the matcher's construction (``prepare_s``).
- **baselines** (:mod:`lvnav_mapmatch.hmm`): the raw fixes, the whole track at once
  (offline), on the map as OSM draws it; fixes/s exclude the map conversion
  (``prepare_s``, reported).

Scores, the same for every matcher:

- with a true route (``truth``: a CSV polyline ``lat,lon`` of the roads really driven):
  ``on_route_share`` = the share of *all* fixes whose matched point lies within
  ``tol_m`` (5 m) of the true route and whose matched segment is parallel (30 deg) to
  the route's nearest leg (unmatched fixes count as misses);
- ``route_precision`` / ``route_recall`` by length: the matched path (the polyline
  through consecutive matched points; broken where a fix is unmatched) sampled every
  metre: the share of its length within ``tol_m`` of the reference path, and the share
  of the reference's length within ``tol_m`` of it; the reference is the true route, or
  without truth each other matcher's path (``agreement``, pairwise, plus the per-fix
  share of the fixes both matched on which they agree: the same OSM way, or one's point
  within ``tol_m`` of the other's segment, the two parallel);
- ``fixes_per_s``.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np
import shapely

from lvnav_mapmatch.errors import MapMatchError, TrackFormatError
from lvnav_mapmatch.graphml import load_any_map
from lvnav_mapmatch.hmm import BASELINES
from lvnav_mapmatch.hmm import baseline as make_baseline
from lvnav_mapmatch.matcher import CostMatcher, MatcherParams
from lvnav_mapmatch.tracks import fuse_track, read_track
from lvnav_sim.roadmap import RoadMap

__all__ = ['evaluate_real', 'read_route', 'table']

TOL_M = 5.0
UNCUT_M = 1e6
BREAK_M = 200.0  # consecutive matched points farther apart than this are not joined


def read_route(path: str | Path, datum) -> np.ndarray:
    """A true route: CSV with ``lat,lon`` (or ``latitude,longitude``) columns, in driving
    order -> ENU polyline (n, 2)."""
    path = Path(path)
    try:
        with path.open(newline='', encoding='utf-8') as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise TrackFormatError(f'{path}: cannot read the route CSV ({exc})') from None
    alias = {'latitude': 'lat', 'longitude': 'lon'}
    rows = [{alias.get(str(k).strip(), str(k).strip()): v for k, v in r.items()} for r in rows]
    try:
        pts = [(float(r['lat']), float(r['lon'])) for r in rows]
    except (KeyError, ValueError, TypeError):
        raise TrackFormatError(f'{path}: a route CSV needs numeric lat,lon columns') from None
    if len(pts) < 2:
        raise TrackFormatError(f'{path}: a route needs at least two points, got {len(pts)}')
    lat, lon = np.array(pts).T
    return datum.to_enu(lat, lon)


def _parallel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + math.pi / 2) % math.pi - math.pi / 2) <= math.radians(30.0)


def _on_route(route_xy: np.ndarray, roadmap: RoadMap, segs, pts, tol: float) -> np.ndarray:
    """Per fix: matched within ``tol`` of the route, parallel to its nearest leg."""
    legs = shapely.linestrings(np.stack([route_xy[:-1], route_xy[1:]], axis=1))
    d = np.diff(route_xy, axis=0)
    leg_h = np.arctan2(d[:, 0], d[:, 1])
    tree = shapely.STRtree(legs)
    out = np.zeros(len(segs), dtype=bool)
    for k, (seg, p) in enumerate(zip(segs, pts, strict=True)):
        if seg is None:
            continue
        near = tree.query(shapely.points(p[0], p[1]), predicate='dwithin', distance=tol)
        if len(near):
            out[k] = bool(np.any(_parallel(leg_h[near], float(roadmap.heading[seg]))))
    return out


def _same_road(map_a: RoadMap, seg_a: int, pt_a: np.ndarray, map_b: RoadMap, seg_b: int,
               tol: float) -> bool:
    """Two matchers agree on a fix: the same OSM way (an along-track offset on the same
    road agrees), or ``a``'s point within ``tol`` of ``b``'s matched segment, the two
    segments parallel (two ways of one street)."""
    if int(map_a.way_id[seg_a]) == int(map_b.way_id[seg_b]):
        return True
    d = shapely.distance(shapely.points(pt_a[0], pt_a[1]), map_b.geoms[seg_b])
    return bool(d <= tol and _parallel(np.array(map_a.heading[seg_a]),
                                       np.array(map_b.heading[seg_b])))


def _path(pts: list) -> shapely.MultiLineString | None:
    """The matched path: consecutive matched points joined (gaps and jumps broken)."""
    lines, run = [], []
    for p in pts:
        if p is None or (run and math.hypot(*(p - run[-1])) > BREAK_M):
            if len(run) >= 2:
                lines.append(np.array(run))
            run = [] if p is None else [p]
            continue
        if not run or math.hypot(*(p - run[-1])) > 1e-6:
            run.append(p)
    if len(run) >= 2:
        lines.append(np.array(run))
    return shapely.multilinestrings([shapely.linestrings(ln) for ln in lines]) if lines \
        else None


def _within_share(a, b, tol: float) -> float | None:
    """Share of the length of ``a`` within ``tol`` of ``b`` (sampled every metre)."""
    if a is None or a.length <= 0:
        return None
    if b is None:
        return 0.0
    s = np.arange(0.0, a.length, 1.0)
    d = shapely.distance(shapely.line_interpolate_point(a, s), b)
    return float(np.mean(d <= tol))


def _lvnav(roadmap: RoadMap, track, fix_sigma_m: float, params: MatcherParams | None):
    """Our matches; the matcher's construction (its connectivity table, once per map) is
    ``prepare_s`` as the baselines' map conversion is theirs; the filter is timed."""
    t0 = time.perf_counter()
    matcher = CostMatcher(roadmap, params or MatcherParams(default_position_sigma_m=fix_sigma_m))
    prepare_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ests = fuse_track(track, roadmap.datum, fix_sigma_m=fix_sigma_m)
    segs, pts = [], []
    for e in ests:
        try:
            m = matcher.update(e)
        except MapMatchError:
            m = None
        ok = m is not None and m.locked
        segs.append(m.segment if ok else None)
        pts.append(m.xy if ok else None)
    return segs, pts, time.perf_counter() - t0, prepare_s


def evaluate_real(map_path, track_path, truth_path=None, fix_sigma_m: float = 10.0,
                  baselines: tuple[str, ...] = tuple(sorted(BASELINES)),
                  params: MatcherParams | None = None, tol_m: float = TOL_M) -> dict:
    """Match one real track with lvnav and each baseline; score as the module doc says."""
    roadmap = load_any_map(map_path, max_segment_length_m=20.0)
    base_map = load_any_map(map_path, datum=roadmap.datum, max_segment_length_m=UNCUT_M)
    track = read_track(track_path)
    fix_xy = roadmap.datum.to_enu(track.lat, track.lon)
    runs = {'lvnav': (roadmap, *_lvnav(roadmap, track, fix_sigma_m, params))}
    for name in baselines:
        b = make_baseline(name, base_map, fix_sigma_m, fix_xy)
        res = b.match(fix_xy)
        runs[name] = (base_map, [m.segment for m in res.matches], [m.xy for m in res.matches],
                      res.elapsed_s, res.prepare_s)
    n = len(track)
    route = read_route(truth_path, roadmap.datum) if truth_path is not None else None
    route_line = shapely.multilinestrings([shapely.linestrings(route)]) if route is not None \
        else None
    paths = {k: _path(v[2]) for k, v in runs.items()}
    out = {'track': str(track_path), 'map': str(map_path), 'n_fixes': n,
           'truth': str(truth_path) if truth_path is not None else None,
           'track_length_m': float(np.sum(np.hypot(*np.diff(fix_xy, axis=0).T))),
           'n_map_segments': roadmap.n_segments, 'n_arcs_baselines': len(base_map.arc_tail),
           'tol_m': tol_m, 'matchers': {}}
    for name, (rmap, segs, pts, elapsed, prep) in runs.items():
        row = {'matched_share': float(np.mean([s is not None for s in segs])),
               'fixes_per_s': n / elapsed if elapsed > 0 else None, 'prepare_s': prep}
        if route is not None:
            row['on_route_share'] = float(_on_route(route, rmap, segs, pts, tol_m).mean())
            row['route_precision'] = _within_share(paths[name], route_line, tol_m)
            row['route_recall'] = _within_share(route_line, paths[name], tol_m)
        else:
            agree = {}
            for other, (omap, osegs, _, _, _) in runs.items():
                if other == name:
                    continue
                both = [k for k in range(n) if segs[k] is not None and osegs[k] is not None]
                agree[other] = {
                    'fix_agreement': (float(np.mean([_same_road(rmap, segs[k], pts[k], omap,
                                                                osegs[k], tol_m)
                                                     for k in both])) if both else None),
                    'route_precision': _within_share(paths[name], paths[other], tol_m),
                    'route_recall': _within_share(paths[other], paths[name], tol_m)}
            row['agreement'] = agree
        out['matchers'][name] = row
    ours = out['matchers']['lvnav']['fixes_per_s']
    for name in baselines:
        theirs = out['matchers'][name]['fixes_per_s']
        out['matchers'][name]['lvnav_speed_ratio'] = ours / theirs if ours and theirs else None
    return out


def _fmt(v, pct=False) -> str:
    if v is None:
        return '-'
    return f'{100 * v:.1f} %' if pct else f'{v:,.0f}'


def table(outs: list[dict]) -> str:
    """A Markdown table of every track and matcher (the docs/validation.md table)."""
    lines = ['| track | fixes | matcher | on true route / matched | route precision | '
             'route recall | fixes/s |', '| --- | ---: | --- | ---: | ---: | ---: | ---: |']
    for o in outs:
        name = Path(o['track']).name
        for who, r in o['matchers'].items():
            if 'on_route_share' in r:
                share, prec, rec = r['on_route_share'], r['route_precision'], r['route_recall']
                lines.append(f'| {name} | {o["n_fixes"]} | {who} | {_fmt(share, True)} | '
                             f'{_fmt(prec, True)} | {_fmt(rec, True)} | '
                             f'{_fmt(r["fixes_per_s"])} |')
            else:
                ag = '; '.join(f'{k}: fixes {_fmt(v["fix_agreement"], True)}, P '
                               f'{_fmt(v["route_precision"], True)}, R '
                               f'{_fmt(v["route_recall"], True)}' for k, v in
                               r['agreement'].items())
                lines.append(f'| {name} | {o["n_fixes"]} | {who} | matched '
                             f'{_fmt(r["matched_share"], True)} (no truth) | agreement: '
                             f'{ag} | | {_fmt(r["fixes_per_s"])} |')
    return '\n'.join(lines)
