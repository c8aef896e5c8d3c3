"""``lvnav mapmatch``: match a recorded track offline; the HMM baseline beside ours.

    lvnav mapmatch --map MAP.osm.bz2 --fixes TRACK.{csv,gpx,mcap,bag|bag folder} --json OUT.json

A bag is read with ``lvnav_sim.bagio`` (rosbag2 MCAP, or a ROS 1 ``.bag``); a damaged
one ends the command with one line naming the file (exit code 2), ``--recover`` matches
its readable part.

The JSON: ``"matches"`` (one entry per fix: ``t`` s from the first fix, ``way_id`` OSM way
or null when not locked, ``lat``/``lon`` of the matched road point, or of the fused
estimate when not locked, ``confidence`` 0..1, plus ``status`` and ``locked``),
``"baseline"`` (the HMM's matches and speed), and ``"summary"`` (our speed, the locked
fraction, how often the two agree on the way).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from lvnav_mapmatch.errors import MapMatchError
from lvnav_mapmatch.hmm import hmm_match
from lvnav_mapmatch.matcher import CostMatcher, MatcherParams
from lvnav_mapmatch.tracks import fuse_track, read_track
from lvnav_sim.roadmap import Datum, RoadMapError, load_roadmap

__all__ = ['match_track', 'register']


def register(subparsers) -> None:
    from lvnav_sim.cli import positive

    p = subparsers.add_parser('mapmatch', help='map-match a recorded track (CSV, GPX, bag)',
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--map', required=True, type=Path, help='.osm, .osm.bz2 or .geojson')
    p.add_argument('--fixes', required=True, type=Path,
                   help='CSV t,lat,lon[,heading_deg,speed_m_s], GPX, or a rosbag2 bag')
    p.add_argument('--json', required=True, type=Path, help='output JSON file')
    p.add_argument('--fix-topic', default=None, help='NavSatFix topic in a bag (default: first)')
    p.add_argument('--odom-topic', default='auto',
                   help="nav_msgs/Odometry topic in a bag ('auto': the first; 'none': ignore)")
    p.add_argument('--fix-sigma', type=positive, default=10.0,
                   help='fix error sigma per axis when the track does not say (m)')
    p.add_argument('--datum', type=float, nargs=2, metavar=('LAT', 'LON'), default=None,
                   help='ENU datum (default: the centre of the map)')
    p.add_argument('--max-segment', type=positive, default=20.0,
                   help='map segment length (m)')
    p.add_argument('--no-baseline', action='store_true', help='skip the HMM baseline')
    p.add_argument('--recover', action='store_true',
                   help='match the readable part of a truncated or corrupt bag')
    p.set_defaults(func=_main, errors=(MapMatchError,))


def match_track(map_path: Path, fixes_path: Path, fix_sigma_m: float = 10.0,
                datum: Datum | None = None, max_segment_m: float = 20.0,
                fix_topic: str | None = None, odom_topic: str | None = 'auto',
                baseline: bool = True, params: MatcherParams | None = None,
                recover: bool = False) -> dict:
    """Everything ``lvnav mapmatch`` writes, as a dict (``recover``: a damaged bag's
    readable part)."""
    roadmap = load_roadmap(map_path, datum=datum, max_segment_length_m=max_segment_m)
    track = read_track(fixes_path, fix_topic=fix_topic,
                       odom_topic=None if odom_topic == 'none' else odom_topic,
                       recover=recover)
    ests = fuse_track(track, roadmap.datum, fix_sigma_m=fix_sigma_m)
    params = params or MatcherParams(default_position_sigma_m=fix_sigma_m)
    matcher = CostMatcher(roadmap, params)
    t0 = time.perf_counter()
    results = []
    for e in ests:
        try:
            results.append(matcher.update(e))
        except MapMatchError:
            results.append(None)
    elapsed = time.perf_counter() - t0
    est_xy = np.array([[e.x, e.y] for e in ests])
    matches = []
    for e, r, xy in zip(ests, results, est_xy, strict=True):
        locked = r is not None and r.locked
        pos = r.xy if locked else xy
        lat, lon = roadmap.to_geodetic(pos)
        matches.append({'t': round(e.t, 6), 'way_id': r.way_id if locked else None,
                        'lat': float(lat), 'lon': float(lon),
                        'confidence': float(r.confidence) if r is not None else 0.0,
                        'locked': bool(locked),
                        'status': r.status if r is not None else 'rejected'})
    out = {
        'map': str(map_path), 'fixes': str(fixes_path), 'n_fixes': len(ests),
        'datum': {'lat_deg': roadmap.datum.lat_deg, 'lon_deg': roadmap.datum.lon_deg},
        'matcher': 'cost function, Abbott 1997 Section 4.4 (lvnav_mapmatch.matcher)',
        'matches': matches,
        'summary': {
            'updates_per_s': len(ests) / elapsed if elapsed > 0 else None,
            'locked_fraction': float(np.mean([m['locked'] for m in matches])),
            'n_map_segments': roadmap.n_segments,
        },
    }
    if baseline:
        hmm = hmm_match(roadmap, est_xy, obs_noise_m=max(5.0, fix_sigma_m))
        b_matches = []
        for e, m in zip(ests, hmm.matches, strict=True):
            if m.xy is None:
                b_matches.append({'t': round(e.t, 6), 'way_id': None, 'lat': None,
                                  'lon': None})
            else:
                lat, lon = roadmap.to_geodetic(m.xy)
                b_matches.append({'t': round(e.t, 6), 'way_id': m.way_id, 'lat': float(lat),
                                  'lon': float(lon)})
        both = [(a['way_id'], b['way_id']) for a, b in zip(matches, b_matches, strict=True)
                if a['way_id'] is not None and b['way_id'] is not None]
        out['baseline'] = {
            'matcher': 'HMM, Newson and Krumm 2009 (leuvenmapmatching DistanceMatcher)',
            'matches': b_matches,
            'updates_per_s': hmm.updates_per_s,
            'matched_fraction': float(np.mean([b['way_id'] is not None for b in b_matches])),
        }
        out['summary']['way_agreement_with_baseline'] = (
            float(np.mean([a == b for a, b in both])) if both else None)
        ups, bups = out['summary']['updates_per_s'], hmm.updates_per_s
        out['summary']['speed_ratio_vs_baseline'] = (
            ups / bups if ups and bups and math.isfinite(bups) else None)
    return out


def _main(args: argparse.Namespace) -> int:
    datum = Datum(*args.datum) if args.datum else None
    try:
        out = match_track(args.map, args.fixes, fix_sigma_m=args.fix_sigma, datum=datum,
                          max_segment_m=args.max_segment, fix_topic=args.fix_topic,
                          odom_topic=args.odom_topic, baseline=not args.no_baseline,
                          recover=args.recover)
    except (MapMatchError, RoadMapError) as exc:
        print(f'lvnav mapmatch: {exc}', file=sys.stderr)
        return 2
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1), encoding='utf-8')
    s = out['summary']
    print(f'{out["n_fixes"]} fixes, locked {100 * s["locked_fraction"]:.0f}%, '
          f'{s["updates_per_s"]:.0f} updates/s'
          + (f', HMM {out["baseline"]["updates_per_s"]:.0f} fixes/s, way agreement '
             f'{s["way_agreement_with_baseline"]}' if 'baseline' in out else '')
          + f' -> {args.json}')
    return 0
