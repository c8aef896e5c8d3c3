"""The map-matching row of a recorded drive's reference system (Abbott 1997, Eq. 5.30,
5.59-5.62, generalized off the straight road).

The thesis's presets drive a straight road through the origin, so its map "measurement"
is the cross-track coordinate ``u_cross(road) . p`` with one road heading (Eq. 5.30 as
printed: ``p_x``, the road due North). A recorded drive follows real roads; at each
nominal point the row is the unit normal of the road there (right of travel, ENU):

    z_map = n_k . p + p_m,     n_k = (cos r_k, -sin r_k),   r_k = the road's heading at
                                                            the point, travel direction

on ``px``, ``py`` of both the reference and the filter (the filter's own
``map_cross_track`` row with ``road_heading_rad = r_k``). The road is the one a perfect
matcher picks (Section 5.2.2: "always produces a cross-track position fix on the correct
road"): of the roads within :data:`MAX_OFFSET_M` of the nominal point and within
:data:`MAX_ANGLE_RAD` of its heading (a crossing street is not the road driven), the
nearest. The map says "on the centreline": the map bias of the nominal is
``n_k . (foot_k - pbar_k)`` (``foot_k`` the nominal point's projection on that road), the
deterministic ``dz = H_r xbar_r - H_f xbar_f`` of Section 2.4 (zero on the centreline,
the rounded corners of a route and a lane offset make it nonzero) -- the same term the
``map-lane-change`` preset has; the map-bias state ``p_m,r`` (Eq. 5.59) is driven by the
kinematic perturbations, which are zero, so it stays zero as in the presets.

The map-matched poses recorded in the bag give two more things: the filter's variance of
the row (``ekf_node`` fuses each pose with its message covariance, so ``R_f`` is the
variance across the road the messages carried, their median), and how far the recorded
matcher was from a perfect one: across the road, ``n . (p_pose - foot)`` at each pose's
stamp (the truth's projection at that instant). Its mean square is an extra white noise
of the row (``map-matching error of the recorded poses``, group ``map-matching``), next
to the configuration's ``map_matching.reference_noise_rms_m`` (Table A.6: 0, the perfect
matcher's map).

Plain numpy (and the road map of :mod:`lvnav_sim.roadmap`); no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ['MAX_ANGLE_RAD', 'MAX_OFFSET_M', 'MapRows', 'PoseTrack', 'RoadPoints', 'map_rows',
           'road_points']

#: A road farther than this from the nominal point is not the road driven (m).
MAX_OFFSET_M = 25.0
#: A road whose direction differs from the nominal heading by more (either way along the
#: road) is a crossing street, not the road driven (rad).
MAX_ANGLE_RAD = math.radians(60.0)


@dataclass(frozen=True)
class PoseTrack:
    """The map-matched poses of a bag: stamps (s), positions ``(N, 2)`` (ENU m), the
    road heading each carried (rad, clockwise from North) and its 2x2 position
    covariance ``(N, 2, 2)`` (m^2)."""

    t: np.ndarray
    xy: np.ndarray
    road_heading_rad: np.ndarray
    covariance: np.ndarray

    @property
    def cross_variance_m2(self) -> np.ndarray:
        """The variance across the road of each pose (``n^T C n``, ``n`` its normal)."""
        n = np.stack([np.cos(self.road_heading_rad), -np.sin(self.road_heading_rad)], axis=-1)
        return np.einsum('ki,kij,kj->k', n, self.covariance, n)


@dataclass(frozen=True)
class RoadPoints:
    """The road a perfect matcher picks at each query point: ``found`` (bool), the
    travel-direction road heading ``heading_rad`` (rad, clockwise from North), the
    projection ``foot`` (ENU m) and the road's ``way_id`` (-1 where none)."""

    found: np.ndarray
    heading_rad: np.ndarray
    foot: np.ndarray
    way_id: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """``(K, 2)`` unit normal of the road, right of travel: ``(cos r, -sin r)``."""
        return np.stack([np.cos(self.heading_rad), -np.sin(self.heading_rad)], axis=-1)


@dataclass(frozen=True)
class MapRows:
    """The map-matching row of each filter step of a recorded drive (module docstring).

    ``road_heading_rad`` (K,) the road's travel heading (the row is
    ``(cos r, -sin r)`` on ``px, py``), ``measured`` (K,) whether the row is measured,
    ``dz`` (K,) the nominal's map bias ``n . (foot - pbar)`` (m);
    ``filter_variance_m2``: the filter's ``R`` of the row from the recorded poses (None:
    the configuration's ``filter.map_noise_rms_m``); ``matcher_error_m2``: mean square
    of the recorded poses' error across the road beyond a perfect match (None: no poses
    or no truth); ``notes``: what the budget's notes say."""

    road_heading_rad: np.ndarray
    measured: np.ndarray
    dz: np.ndarray
    filter_variance_m2: float | None = None
    matcher_error_m2: float | None = None
    notes: tuple[str, ...] = ()


def road_points(road_map: Any, xy: np.ndarray, heading_rad: np.ndarray,
                max_offset_m: float = MAX_OFFSET_M,
                max_angle_rad: float = MAX_ANGLE_RAD) -> RoadPoints:
    """For each point ``xy[k]`` (ENU m) with heading ``heading_rad[k]``, the nearest road
    segment of ``road_map`` (a :class:`lvnav_sim.roadmap.RoadMap`) within
    ``max_offset_m`` whose direction is within ``max_angle_rad`` of the heading (one
    vectorized ``STRtree`` query)."""
    import shapely

    xy = np.asarray(xy, float).reshape(-1, 2)
    heading = np.asarray(heading_rad, float).reshape(-1)
    K = len(xy)
    found = np.zeros(K, bool)
    road = np.zeros(K)
    foot = np.full((K, 2), np.nan)
    way = np.full(K, -1, np.int64)
    pt, seg = road_map.tree.query(shapely.points(xy), predicate='dwithin',
                                  distance=max_offset_m)
    if len(pt):
        p, _ = road_map.project(xy[pt], seg)
        dist = np.hypot(*(p - xy[pt]).T)
        d_ang = _wrap(road_map.heading[seg] - heading[pt])        # (-pi, pi]
        reverse = np.abs(d_ang) > math.pi / 2                      # driven against xy0->xy1
        off = np.where(reverse, math.pi - np.abs(d_ang), np.abs(d_ang))
        ok = off <= max_angle_rad
        pt, seg, p, dist, reverse = pt[ok], seg[ok], p[ok], dist[ok], reverse[ok]
        order = np.lexsort((seg, dist, pt))                        # nearest first, per point
        first = order[np.r_[True, pt[order][1:] != pt[order][:-1]]] if len(order) else order
        k = pt[first]
        found[k] = True
        road[k] = road_map.heading[seg[first]] + np.where(reverse[first], math.pi, 0.0)
        foot[k] = p[first]
        way[k] = road_map.way_id[seg[first]]
    return RoadPoints(found=found, heading_rad=_wrap(road), foot=foot, way_id=way)


def map_rows(road_map: Any, t: np.ndarray, xy: np.ndarray, heading_rad: np.ndarray,
             period_s: float, poses: PoseTrack | None, truth: bool,
             source: str = '') -> MapRows:
    """The map rows of a drive on the filter grid ``t`` (s) with nominal positions ``xy``
    (K, 2) and headings (rad); ``poses``: the bag's map-matched poses (their stamps are
    the measurement schedule, as for the other sensors: a step is measured when a pose
    is stamped within half a period of it; None: every step, the presets' schedule);
    ``truth``: whether the nominal is the recorded truth (the matcher's error is only
    measured against it)."""
    t = np.asarray(t, float)
    xy = np.asarray(xy, float)
    heading = np.asarray(heading_rad, float)
    rp = road_points(road_map, xy, heading)
    measured = rp.found.copy()
    notes = []
    if poses is not None:
        k = np.round((np.asarray(poses.t) - t[0]) / period_s).astype(int)
        mask = np.zeros(t.size, bool)
        mask[k[(k >= 0) & (k < t.size)]] = True
        off_road = int(np.count_nonzero(mask & ~rp.found))
        measured &= mask
        notes.append(f'Map-matching schedule: the {len(poses.t)} map-matched poses of the bag '
                     f'({int(np.count_nonzero(measured))} of {t.size} filter steps'
                     + (f'; {off_road} steps with a pose but no road near the nominal left '
                        'out' if off_road else '') + ').')
    else:
        notes.append('Map-matching schedule: the bag has no map-matched poses; every filter '
                     'step with a road near the nominal (the presets\' perfect matcher).')
    dz = np.where(rp.found, np.einsum('ki,ki->k', rp.normal, np.nan_to_num(rp.foot - xy)), 0.0)
    dz = np.where(measured, dz, 0.0)
    f_var, m_err = _pose_statistics(road_map, t, xy, heading, poses, truth, notes)
    big = float(np.max(np.abs(dz))) if dz.size else 0.0
    notes.insert(0, f'Map-matching row (Eq. 5.30 off the straight road): the unit normal of '
                 f'the road at each nominal point, road map {source}; the nominal\'s map bias '
                 f'(its offset from the centreline, deterministic) up to {big:.3g} m.')
    return MapRows(road_heading_rad=rp.heading_rad, measured=measured, dz=dz,
                   filter_variance_m2=f_var, matcher_error_m2=m_err, notes=tuple(notes))


def _pose_statistics(road_map: Any, t: np.ndarray, xy: np.ndarray, heading: np.ndarray,
                     poses: PoseTrack | None, truth: bool, notes: list[str],
                     ) -> tuple[float | None, float | None]:
    """The filter's ``R`` (median cross-road variance of the poses) and the recorded
    matcher's mean-square error across the road beyond a perfect match."""
    if poses is None or len(poses.t) == 0:
        return None, None
    var = poses.cross_variance_m2
    f_var = float(np.median(var))
    notes.append(f'Map-matching filter R: the poses\' covariance across the road, median '
                 f'{math.sqrt(f_var):.3g} m RMS (range {math.sqrt(max(var.min(), 0)):.3g}-'
                 f'{math.sqrt(max(var.max(), 0)):.3g} m), as ekf_node fuses them.')
    if not truth:
        return f_var, None
    inside = (poses.t >= t[0]) & (poses.t <= t[-1])
    ts = np.asarray(poses.t)[inside]
    p_true = np.stack([np.interp(ts, t, xy[:, 0]), np.interp(ts, t, xy[:, 1])], axis=-1)
    rp = road_points(road_map, p_true, np.interp(ts, t, heading))
    err = np.einsum('ki,ki->k', rp.normal, poses.xy[inside] - np.nan_to_num(rp.foot))[rp.found]
    if err.size == 0:
        return f_var, None
    m_err = float(np.mean(err ** 2))
    notes.append(f'Map-matching error of the recorded poses across the road, beyond a '
                 f'perfect match (pose minus the truth\'s projection on its road, {err.size} '
                 f'poses): RMS {math.sqrt(m_err):.3g} m, {np.mean(np.abs(err) > 5.0):.1%} '
                 'over 5 m; a white noise of the row in the budget (a wrong-road stretch is '
                 'correlated in fact, and ekf_node\'s innovation gate is not modelled).')
    return f_var, m_err


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2 * np.pi)


def road_map_of(cfg: Mapping[str, Any]) -> tuple[Any, str]:
    """The road map the configuration's drive used and its name: ``trajectory.map_file``
    at the configuration's datum (as the simulator loads it), or, when it names none
    (the thesis's trajectories), the straight road of the presets: through the origin
    with heading ``trajectory.initial_heading_rad``."""
    from lvnav_sim.roadmap import Datum, RoadMap, _Way, load_roadmap

    datum = Datum(cfg['datum.latitude_deg'], cfg['datum.longitude_deg'], cfg['datum.altitude_m'])
    path = cfg['trajectory.map_file']
    if path:
        return load_roadmap(path, datum=datum), str(path)
    h0 = float(cfg['trajectory.initial_heading_rad'])
    half = float(cfg['trajectory.speed_m_s']) * float(cfg['run.duration_s']) + 1000.0
    ends = np.array([[-half * math.sin(h0), -half * math.cos(h0)],
                     [half * math.sin(h0), half * math.cos(h0)]])
    lat, lon = datum.to_geodetic(ends[:, 0], ends[:, 1])
    nodes = {1: (float(lat[0]), float(lon[0])), 2: (float(lat[1]), float(lon[1]))}
    road = RoadMap.from_ways(nodes, [_Way(1, (1, 2), False, 'primary')], datum=datum,
                             max_segment_length_m=2 * half + 1.0, source='straight road')
    return road, (f'none (trajectory.map_file empty): the presets\' straight road through '
                  f'the origin, heading {math.degrees(h0):.4g} deg')
