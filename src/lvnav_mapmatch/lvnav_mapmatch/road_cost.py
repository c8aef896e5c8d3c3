"""The cost of Eq. 4.1 against the road map (thesis Section 4.4): for each candidate's
corrected position, the best road point near it, all candidates at once.

:class:`RoadCost` holds what the map gives once (the weight matrix of the position terms,
one row of constants per segment, the connected pairs within ``connect_hops``, where
ways end); :meth:`RoadCost.best` evaluates every (candidate, segment) pair of one update.
Plain numpy + the road map's shapely STRtree; no ROS.

Speed (``make bench``, docs/mapmatch.md): the candidates of one update usually lie within
a few metres of each other (one to three of them once locked), so one STRtree box query
around them all gives the segments near every candidate, and the segments' boxes,
prepared once per map, pick each candidate's pairs: the same pairs, in the same (the
tree's) order, as one query per candidate, so ties between equal costs break as before.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import shapely

from lvnav_mapmatch.match_types import MatcherParams
from lvnav_sim.frames import wrap_angle
from lvnav_sim.roadmap import RoadMap

SCALAR_MAX_PAIRS = 48  # up to this many (candidate, segment) pairs: the plain-float loop
CLUSTER_SPAN_M = 60.0  # candidates spread at most this far: one box query around them all
_TWO_PI = 2.0 * math.pi


class Best(NamedTuple):
    """Per candidate, the best road pair of one update (:meth:`RoadCost.best`)."""

    cost: np.ndarray  # (N,) C*, no_road_cost where no road is within the search radius
    point: np.ndarray  # (N, 2) the best road point (the corrected position where none)
    seg: np.ndarray  # (N,) its segment, -1 where none
    reverse: np.ndarray  # (N,) driven against the segment's direction
    jump: np.ndarray  # (N,) the segment is not connected to the previous one (eps_c = 1)
    left: np.ndarray  # (N,) the segment is on another way than the previous one
    any_left: bool  # left.any()
    # the best pair on the previous way (D13): C* (N,) (inf where none), point (N, 2),
    # segment (N,), reverse (N,); None when no candidate left its way (not needed)
    own_cost: np.ndarray | None
    own_point: np.ndarray | None
    own_seg: np.ndarray | None
    own_reverse: np.ndarray | None


class RoadCost:
    """Eq. 4.1-4.4 and the connection terms over one :class:`~lvnav_sim.roadmap.RoadMap`."""

    def __init__(self, roadmap: RoadMap, params: MatcherParams) -> None:
        self.map = roadmap
        self.p = params
        reach = roadmap.reachable_within(int(self.p.connect_hops)).tocoo()
        self._reach_csr = reach.tocsr()
        self._reach_cache: dict[int, frozenset] = {}
        # D13: segment ends where their way ends (the vertex is on no other of its segments)
        n = roadmap.n_segments
        keys = np.concatenate([roadmap.way_id, roadmap.way_id]).astype(np.int64)
        verts = np.concatenate([roadmap.start, roadmap.end]).astype(np.int64)
        _, inv, counts = np.unique(np.stack([keys, verts], axis=1), axis=0,
                                   return_inverse=True, return_counts=True)
        once = counts[inv.ravel()] == 1
        self._way_ends = (once[:n], once[n:])  # start vertex, end vertex of each segment
        # sorted keys row * n + col of the connected pairs, for vectorized lookups
        self._reach_keys = np.unique(reach.row.astype(np.int64) * roadmap.n_segments
                                     + reach.col.astype(np.int64))
        W = np.array([[self.p.psi_x ** 2, 0.5 * self.p.psi_xy ** 2],
                      [0.5 * self.p.psi_xy ** 2, self.p.psi_y ** 2]])
        self._W = W  # eps^T W eps = psi_x^2 ex^2 + psi_xy^2 ex ey + psi_y^2 ey^2 (D1)
        d = roadmap.xy1 - roadmap.xy0
        Wd = d @ W
        # one row per segment, gathered once per update: a, d, W d, d^T W d, heading, one-way
        self._seg = np.column_stack([roadmap.xy0, d, Wd, np.einsum('ki,ki->k', Wd, d),
                                     roadmap.heading, roadmap.oneway.astype(float)])
        self._box = np.column_stack([np.minimum(roadmap.xy0, roadmap.xy1),
                                     np.maximum(roadmap.xy0, roadmap.xy1)])  # (n, 4)

    def near(self, corr: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """The (candidate, segment) pairs whose boxes meet the search box (``search_radius_m``
        around each corrected position of ``corr`` (N, 2)): ``(ci, K)`` grouped by candidate,
        ``ci is None`` for one candidate. Candidates within ``CLUSTER_SPAN_M`` of each other
        take one STRtree query around them all, filtered per candidate with the segments'
        boxes; spread ones one query per candidate."""
        r = self.p.search_radius_m
        tree = self.map.tree
        if len(corr) == 1:
            x, y = corr[0].tolist()
            return None, self._query_box(x - r, y - r, x + r, y + r)
        lo, hi = corr.min(axis=0).tolist(), corr.max(axis=0).tolist()
        if max(hi[0] - lo[0], hi[1] - lo[1]) <= CLUSTER_SPAN_M:
            K = self._query_box(lo[0] - r, lo[1] - r, hi[0] + r, hi[1] + r)
            box = self._box[K]  # (M, 4) min x, min y, max x, max y
            low, high = corr - r, corr + r
            meets = ((box[None, :, 0] <= high[:, None, 0]) & (box[None, :, 2] >= low[:, None, 0])
                     & (box[None, :, 1] <= high[:, None, 1]) & (box[None, :, 3] >= low[:, None, 1]))
            ci, kk = np.nonzero(meets)  # row-major: grouped by candidate, tree order kept
            return ci, K[kk]
        # the envelope of the diagonal c - r -> c + r is the search box around c
        ci, K = tree.query(shapely.linestrings(np.stack([corr - r, corr + r], axis=1)))
        if len(ci) > 1 and np.any(ci[1:] < ci[:-1]):  # group by candidate (shapely does)
            o = np.argsort(ci, kind='stable')
            ci, K = ci[o], K[o]
        return ci, K

    def _query_box(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        """The segments whose boxes meet the box, in the STRtree's order (a one-element
        array query: a scalar query costs shapely an ``np.expand_dims``)."""
        query = np.empty(1, dtype=object)
        query[0] = shapely.box(x0, y0, x1, y1)
        return self.map.tree.query(query)[1]

    def best(self, corr: np.ndarray, prev_seg: np.ndarray, heading: float | None,
             psi_theta2: float, use_heading: bool, switch_cost: float = 0.0) -> Best:
        """Eq. 4.1 minimized over the road near each corrected position ``corr`` (N, 2)
        (Eq. 4.9-4.10), all at once; ``prev_seg`` (N,) is each candidate's last segment or -1.

        The pairs of :meth:`near`; costs are computed on the flat pair arrays and reduced
        to the minimum per candidate. ``switch_cost`` is added to every pair off the
        candidate's previous way (D11). Pairs whose road point lies beyond the search
        radius are not candidates' roads (C* = ``no_road_cost`` where none is left).
        """
        ci, K = self.near(corr)
        use_heading = use_heading and heading is not None
        if len(K) <= SCALAR_MAX_PAIRS:  # few pairs: plain floats beat numpy's call costs
            return self._pairs_scalar(corr, prev_seg, ci, K, heading, psi_theta2,
                                      use_heading, switch_cost)
        if ci is None:
            ci = np.zeros(len(K), dtype=np.int64)
        return self._pairs_vector(corr, prev_seg, ci, K, heading, psi_theta2, use_heading,
                                  switch_cost)

    def _pairs_vector(self, corr, prev_seg, ci, K, heading, psi_theta2, use_heading,
                      switch_cost) -> Best:
        """The pairs ``(ci, K)`` (grouped by candidate) on flat numpy arrays, reduced to the
        minimum per candidate and, on the candidate's own way, to the best pair there."""
        p, m = self.p, self.map
        N = len(corr)
        r = p.search_radius_m
        S = self._seg[K]
        a, d, Wd, dWd = S[:, 0:2], S[:, 2:4], S[:, 4:6], S[:, 6]
        W = self._W
        diff = a - corr[ci]
        # minimize (a + t d - c)^T W (a + t d - c) over t in [0, 1]: closed form
        t = -(diff[:, 0] * Wd[:, 0] + diff[:, 1] * Wd[:, 1]) / dWd
        np.clip(t, 0.0, 1.0, out=t)
        eps = diff + t[:, None] * d  # p_map - c, Eq. 4.2-4.3
        ex, ey = eps[:, 0], eps[:, 1]
        cost = W[0, 0] * ex * ex + 2.0 * W[0, 1] * ex * ey + W[1, 1] * ey * ey
        rev = np.zeros(len(K), dtype=bool)
        if use_heading:
            e_f = wrap_angle(S[:, 7] - heading)  # Eq. 4.4, forward along xy0 -> xy1
            e_b = np.where(e_f > 0.0, e_f - math.pi, e_f + math.pi)  # backwards, wrapped
            c_f = psi_theta2 * e_f * e_f
            c_b = psi_theta2 * e_b * e_b + p.psi_d ** 2 * S[:, 8]  # eps_d = 1 if illegal
            rev = c_b < c_f
            cost += np.where(rev, c_b, c_f)
        prev = prev_seg[ci]
        has_prev = prev >= 0
        key = prev * m.n_segments + K
        pos = np.searchsorted(self._reach_keys, key)
        pos = np.minimum(pos, len(self._reach_keys) - 1)
        jump = has_prev & (self._reach_keys[pos] != key)  # eps_c = 1: unconnected jump
        if p.psi_c > 0.0:
            cost += p.psi_c ** 2 * jump
        same_way = has_prev & (m.way_id[K] == m.way_id[np.maximum(prev, 0)])
        if switch_cost > 0.0:
            cost += switch_cost * (has_prev & ~same_way)
        cost[ex * ex + ey * ey > r * r] = np.inf
        starts = np.flatnonzero(np.r_[True, ci[1:] != ci[:-1]])
        out_c, out_pt = np.full(N, p.no_road_cost), corr.copy()
        out_seg, out_rev = np.full(N, -1, np.int64), np.zeros(N, bool)
        out_jump, out_left = np.zeros(N, bool), np.zeros(N, bool)
        rows, first, best_c = self._group_min(ci, cost, starts)
        out_c[rows] = best_c
        out_pt[rows] = corr[rows] + eps[first]
        out_seg[rows] = K[first]
        out_rev[rows] = rev[first]
        out_jump[rows] = jump[first]
        out_left[rows] = has_prev[first] & ~same_way[first]
        own_c, own_pt = np.full(N, np.inf), corr.copy()
        own_seg, own_rev = np.full(N, -1, np.int64), np.zeros(N, bool)
        rows, first, best_c = self._group_min(ci, np.where(same_way, cost, np.inf), starts)
        own_c[rows] = best_c
        own_pt[rows] = corr[rows] + eps[first]
        own_seg[rows] = K[first]
        own_rev[rows] = rev[first]
        return Best(out_c, out_pt, out_seg, out_rev, out_jump, out_left, bool(out_left.any()),
                    own_c, own_pt, own_seg, own_rev)

    def _reach_of(self, seg: int) -> frozenset:
        """The segments within ``connect_hops`` of ``seg`` (cached)."""
        got = self._reach_cache.get(seg)
        if got is None:
            r = self._reach_csr
            got = frozenset(r.indices[r.indptr[seg]:r.indptr[seg + 1]].tolist())
            self._reach_cache[seg] = got
        return got

    def _pairs_scalar(self, corr, prev_seg, ci, K, heading, psi_theta2, use_heading,
                      switch_cost) -> Best:
        """The pair loop of :meth:`best` in plain floats, the same arithmetic in the
        same order as :meth:`_pairs_vector` (``test_matcher`` checks both give the same
        matches). ``ci is None``: one candidate."""
        p, way_id = self.p, self.map.way_id
        W00, W01, W11 = float(self._W[0, 0]), float(self._W[0, 1]), float(self._W[1, 1])
        r2 = p.search_radius_m ** 2
        psi_d2, psi_c2, has_psi_c = p.psi_d ** 2, p.psi_c ** 2, p.psi_c > 0.0
        no_road = p.no_road_cost
        pairs_of = list(zip(K.tolist(), self._seg[K].tolist(), way_id[K].tolist(),
                            strict=True))
        corr_l, prev_l = corr.tolist(), prev_seg.tolist()
        groups = [pairs_of] if ci is None else self._groups(ci.tolist(), pairs_of, len(corr_l))
        out, own, any_left = [], [], False
        for (cx, cy), prev, pairs in zip(corr_l, prev_l, groups, strict=True):
            has_prev = prev >= 0
            prev_way = int(way_id[prev]) if has_prev else None
            reach = self._reach_of(prev) if has_prev else ()
            best = best_own = None
            for k, row, way in pairs:
                x0, y0, dx, dy, wdx, wdy, dwd, seg_h, oneway = row
                diffx, diffy = x0 - cx, y0 - cy
                t = -(diffx * wdx + diffy * wdy) / dwd
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                ex, ey = diffx + t * dx, diffy + t * dy
                if ex * ex + ey * ey > r2:
                    continue
                cost = W00 * ex * ex + 2.0 * W01 * ex * ey + W11 * ey * ey
                rev = False
                if use_heading:
                    e_f = (seg_h - heading + math.pi) % _TWO_PI - math.pi
                    e_b = e_f - math.pi if e_f > 0.0 else e_f + math.pi
                    c_f = psi_theta2 * e_f * e_f
                    c_b = psi_theta2 * e_b * e_b + psi_d2 * oneway
                    rev = c_b < c_f
                    cost += c_b if rev else c_f
                jump = has_prev and k not in reach
                if has_psi_c:
                    cost += psi_c2 * jump
                same_way = has_prev and way == prev_way
                if switch_cost > 0.0:
                    cost += switch_cost * (has_prev and not same_way)
                if best is None or cost < best[0]:
                    best = (cost, cx + ex, cy + ey, k, rev, jump, has_prev and not same_way)
                if same_way and (best_own is None or cost < best_own[0]):
                    best_own = (cost, cx + ex, cy + ey, k, rev)
            if best is None:
                best = (no_road, cx, cy, -1, False, False, False)
            out.append(best)
            own.append(best_own or (math.inf, cx, cy, -1, False))
            any_left = any_left or best[6]
        return self._as_best(out, own, any_left)

    @staticmethod
    def _groups(ci: list, pairs: list, n: int) -> list[list]:
        """The pairs of each of the ``n`` candidates, in order (``ci``: each pair's)."""
        groups: list[list] = [[] for _ in range(n)]
        for j, pair in zip(ci, pairs, strict=True):
            groups[j].append(pair)
        return groups

    @staticmethod
    def _as_best(out: list, own: list, any_left: bool) -> Best:
        """The plain-float loop's per-candidate tuples as the arrays of :class:`Best`."""
        o = np.array(out, dtype=float)
        w = np.array(own, dtype=float) if any_left else None
        return Best(o[:, 0], o[:, 1:3], o[:, 3].astype(np.int64), o[:, 4] != 0.0,
                    o[:, 5] != 0.0, o[:, 6] != 0.0, any_left,
                    *((w[:, 0], w[:, 1:3], w[:, 3].astype(np.int64), w[:, 4] != 0.0)
                      if any_left else (None, None, None, None)))

    @staticmethod
    def _group_min(ci: np.ndarray, cost: np.ndarray, starts: np.ndarray):
        """The minimum per candidate (pairs come grouped by candidate): the candidates
        with a finite one, the index of the first pair reaching it, and its value."""
        gmin = np.minimum.reduceat(cost, starts)
        counts = np.diff(np.r_[starts, len(ci)])
        idx = np.where(cost == np.repeat(gmin, counts), np.arange(len(ci)), len(ci))
        first = np.minimum.reduceat(idx, starts)
        first = np.where(first < len(ci), first, starts)
        best_c = cost[first]
        ok = np.isfinite(best_c)
        return ci[first][ok], first[ok], best_c[ok]

    def at_way_end(self, segs: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Per (segment, point): the point is the end of the segment's way."""
        m = self.map
        s0, s1 = self._way_ends
        at0 = np.hypot(*(pts - m.vertex_xy[m.start[segs]]).T) < 1e-6
        at1 = np.hypot(*(pts - m.vertex_xy[m.end[segs]]).T) < 1e-6
        return (at0 & s0[segs]) | (at1 & s1[segs])
