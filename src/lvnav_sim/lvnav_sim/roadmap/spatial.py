"""Spatial queries on the road map: a shapely 2 ``STRtree`` over the segments for nearest /
within-distance / box queries, projection onto segments, points along them."""

from __future__ import annotations

import math

import numpy as np
import shapely

from lvnav_sim.roadmap.base import NearestSegment, RoadMapError


class SpatialIndex:
    """Spatial methods of :class:`~lvnav_sim.roadmap.RoadMap` (its ``xy0``, ``xy1``,
    ``length``, ``heading``, ``way_id`` columns)."""

    def _build_index(self) -> None:
        """The segments as shapely line strings and their ``STRtree``."""
        self.geoms = shapely.linestrings(np.stack([self.xy0, self.xy1], axis=1))
        self.tree = shapely.STRtree(self.geoms)

    def project(self, xy: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest points of ``segments`` to ``xy`` (broadcast): (points (..., 2), t in [0,1])."""
        a = self.xy0[segments]
        d = self.xy1[segments] - a
        t = np.einsum('...i,...i->...', np.asarray(xy) - a, d) / self.length[segments] ** 2
        t = np.clip(t, 0.0, 1.0)
        return a + t[..., None] * d, t

    def segments_within(self, x: float, y: float, radius_m: float) -> np.ndarray:
        """Indices of the segments within ``radius_m`` of ``(x, y)`` (sorted)."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(radius_m)):
            raise RoadMapError(f'query point ({x}, {y}) / radius {radius_m} is not finite')
        idx = self.tree.query(shapely.points(x, y), predicate='dwithin', distance=radius_m)
        return np.sort(np.asarray(idx, dtype=np.int64))

    def segments_in_box(self, min_x: float, min_y: float, max_x: float,
                        max_y: float) -> np.ndarray:
        """Indices of the segments whose bounding boxes meet the box (sorted)."""
        idx = self.tree.query(shapely.box(min_x, min_y, max_x, max_y))
        return np.sort(np.asarray(idx, dtype=np.int64))

    def nearest(self, x: float, y: float,
                max_distance_m: float | None = None) -> NearestSegment | None:
        """The nearest road point to ``(x, y)``, or ``None`` if none within the distance."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise RoadMapError(f'query point ({x}, {y}) is not finite')
        idx = self.tree.query_nearest(shapely.points(x, y), max_distance=max_distance_m)
        if len(idx) == 0:
            return None
        i = int(np.min(idx))
        p, _ = self.project(np.array([x, y]), np.array(i))
        return NearestSegment(segment=i, way_id=int(self.way_id[i]), point=np.asarray(p),
                              distance_m=float(np.hypot(p[0] - x, p[1] - y)),
                              heading_rad=float(self.heading[i]))

    def sample_points(self, segments: np.ndarray, spacing_m: float
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Points every ~``spacing_m`` along ``segments`` (both ends included).

        Returns (points (m, 2), their segment index (m,)).
        """
        segments = np.asarray(segments, dtype=np.int64)
        if len(segments) == 0:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        counts = np.maximum(1, np.ceil(self.length[segments] / spacing_m).astype(int)) + 1
        seg_rep = np.repeat(segments, counts)
        # np.linspace(0, 1, c) per segment, all at once (the same floats: i * (1 / (c - 1)))
        ends = np.cumsum(counts)
        offsets = (np.arange(ends[-1]) - np.repeat(ends - counts, counts)) \
            * np.repeat(1.0 / (counts - 1), counts)
        offsets[ends - 1] = 1.0
        pts = self.xy0[seg_rep] + offsets[:, None] * (self.xy1[seg_rep] - self.xy0[seg_rep])
        return pts, seg_rep
