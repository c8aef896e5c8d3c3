"""Map-matched position (Abbott 1997, Sections 4.4.4, 5.2.2, Eq. 5.30, 5.59-5.62).

- Record ``map``: a map-matched 2-D position ``[east, north]`` m (Eq. 5.30 generalized)
  with its full 2x2 covariance (a cross-track-only fix is :func:`cross_track_covariance`:
  tight across, loose along the road); it can start the filter like a fix.
- Kind ``map_cross_track`` (no record; for :func:`linearize` and the reference system):
  Eq. 5.30 itself, the 1-D cross-track position ``u_cross(road) . p``, R =
  ``filter.map_noise_rms_m^2``.
- ROS input: ``map`` (``geometry_msgs/PoseWithCovarianceStamped`` in frame ``map``).
- Reference: the map bias ``p_m,r`` (Eq. 5.59, with the ``delta Theta_r`` factor the
  thesis drops: ``p_m' = -sin(Theta) dV - V cos(Theta) dTheta``), a kinematic state; the
  map says "on the centerline" (``z = 0``), so a lane change or in-lane wander enters as
  the deterministic ``dz = -H_f xbar_f``; white noise ``map_matching.reference_noise_rms_m``.
  A recorded drive (``ctx.drive.map_rows``, :mod:`lvnav_fusion.analysis.map_rows`): the row
  is the road's unit normal at each nominal point, measured at the bag's map-matched
  poses, ``dz`` the nominal's offset from the centreline, ``R_f`` the poses' covariance
  across the road, and the recorded matcher's error beyond a perfect match one more
  white noise (group ``map-matching``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lvnav_fusion.estimator.state import State
from lvnav_fusion.sensors.base import Input, Kind, Ranks, ReferenceNoise, Sensor, start_or_fuse
from lvnav_fusion.sensors.gps import fix_R

__all__ = ['SENSOR', 'MapParams', 'cross_track_covariance']

NAME = 'map'
CROSS_TRACK = 'map_cross_track'


@dataclass(frozen=True)
class MapParams:
    """The filter's map-matching model, typed (schema ``filter.map_noise_rms_m``)."""

    noise_m: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> MapParams:
        return cls(noise_m=cfg['filter.map_noise_rms_m'])


@dataclass(frozen=True)
class MapReference:
    """The reference map-matching, typed (schema ``map_matching.*``; the road of the
    straight presets is ``trajectory.initial_heading_rad``)."""

    noise_rms_m: float
    road_heading_rad: float

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> MapReference:
        return cls(noise_rms_m=cfg['map_matching.reference_noise_rms_m'],
                   road_heading_rad=float(cfg['trajectory.initial_heading_rad']))


def cross_track_covariance(road_heading_rad: float, cross_rms_m: float,
                           along_rms_m: float) -> np.ndarray:
    """2x2 ENU covariance of a fix known ``cross_rms_m`` across and ``along_rms_m``
    along a road of heading ``road_heading_rad`` (clockwise from North; Section 4.4.4)."""
    along = np.array([np.sin(road_heading_rad), np.cos(road_heading_rad)])
    cross = np.array([np.cos(road_heading_rad), -np.sin(road_heading_rad)])
    return (along_rms_m**2) * np.outer(along, along) + (cross_rms_m**2) * np.outer(cross, cross)


def _measure(model: Any, x: np.ndarray, **_: Any) -> tuple[np.ndarray, np.ndarray]:
    H = np.zeros((2, model.n))                 # Eq. 5.30, 2-D
    H[0, State.PX] = H[1, State.PY] = 1.0
    return H @ x, H


def _measure_cross(model: Any, x: np.ndarray, *, road_heading_rad: float | None = None,
                   **_: Any) -> tuple[np.ndarray, np.ndarray]:
    road = float(x[State.THETA]) if road_heading_rad is None else road_heading_rad
    H = np.zeros((1, model.n))                 # Eq. 5.30 as printed (1-D)
    H[0, State.PX], H[0, State.PY] = np.cos(road), -np.sin(road)
    return H @ x, H


class MapMatching(Sensor):
    """Map-matched position (module docstring)."""

    name = 'map_matching'
    kinds = (
        Kind(NAME, 2, measure=_measure, fixed_jacobian=True, on_record=start_or_fuse,
             start_cov=fix_R),
        Kind(CROSS_TRACK, 1, measure=_measure_cross, record=False,
             default_cov=lambda m: np.array([[m.params['map_matching'].noise_m ** 2]]),
             linearized=lambda m: True,
             linear_kwargs=lambda m, nominal, k, T: {
                 'road_heading_rad': float(nominal.heading[k])}),
    )
    inputs = (Input(NAME, NAME, 'geometry_msgs/msg/PoseWithCovarianceStamped',
                    'pose_position', 'fusion.mapmatch.topic', lambda cfg: True),)
    ranks = Ranks(row=5)
    rows = (NAME,)
    kinematic = ('map_bias',)

    def params(self, cfg: Mapping[str, Any]) -> MapParams:
        return MapParams.from_config(cfg)

    def kinematic_F(self, F: np.ndarray, V: float, th: float, i: int) -> None:
        """The map bias row of the kinematic ``F`` (Eq. 5.59 corrected; compare 5.37)."""
        F[i, 2], F[i, 4] = -math.sin(th), -V * math.cos(th)

    def reference_noise(self, ctx: Any) -> list[ReferenceNoise]:
        noise = [ReferenceNoise(NAME, ctx.typed(MapReference).noise_rms_m ** 2,
                                'map-matching noise', 'map-matching')]
        rows = _map_rows(ctx)
        if rows is not None and rows.matcher_error_m2:
            noise.append(ReferenceNoise(NAME, rows.matcher_error_m2,
                                        'map-matching error of the recorded poses',
                                        'map-matching'))
        return noise

    def filter_R(self, ctx: Any) -> np.ndarray:
        rows = _map_rows(ctx)
        if rows is not None and rows.filter_variance_m2:
            return np.array([[rows.filter_variance_m2]])
        return ctx.model.default_R(CROSS_TRACK)

    def notes(self, ctx: Any) -> list[str]:
        rows = _map_rows(ctx)
        return list(rows.notes) if rows is not None else []

    def reference_step(self, ctx: Any, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        rows = _map_rows(ctx)
        road = (ctx.typed(MapReference).road_heading_rad if rows is None
                else float(rows.road_heading_rad[k]))
        ri, j = ctx.ri, ctx.row(NAME)
        c, s = math.cos(road), math.sin(road)
        H_r[j, ri['px']], H_r[j, ri['py']] = c, -s       # Eq. 5.62: p_x + p_m
        H_r[j, ri['map_bias']] = 1.0
        xbar = ctx.lin.xbar_f[k]
        H_f[j] = ctx.model.measure(CROSS_TRACK, xbar, road_heading_rad=road)[1][0]
        if rows is not None:       # a recorded drive: its road, schedule and map bias
            measured[j] = bool(rows.measured[k])
            dz[j] = float(rows.dz[k])
            return
        measured[j] = True
        # the map says "on the centerline": z = 0, the filter predicts its lateral offset
        dz[j] = 0.0 - float(H_f[j] @ xbar)

    def step_key(self, ctx: Any, k: int) -> tuple | bytes:
        """The road heading (the row's normal, Eq. 5.30: ``_measure_cross`` reads the
        state only without one) and a recorded drive's schedule and map bias at ``k``;
        on a preset's road the nominal filter state (``dz`` is its offset)."""
        rows = _map_rows(ctx)
        if rows is None:
            return ctx.lin.xbar_f[k].tobytes()
        return (rows.road_heading_rad[k].tobytes(), bool(rows.measured[k]),
                rows.dz[k].tobytes())


def _map_rows(ctx: Any) -> Any:
    """The recorded drive's map rows (``MapRows``), or None (a preset's straight road)."""
    return getattr(ctx.drive, 'map_rows', None)


SENSOR = MapMatching()
