"""The cost-function map-matcher of thesis Section 4.4 (Eq. 4.1-4.13), vectorized.

Plain numpy + the road map's shapely STRtree; no ROS. Time and the estimate are arguments.

The algorithm as implemented (docs/mapmatch.md has the reasoning):

1. Initialization (Section 4.4, first paragraph): from the first usable estimate
   ``(x^, y^)``, every road point within ``init_radius_m`` (sampled every
   ``init_spacing_m`` along the segments) gives one candidate correction
   ``Delta^j = p_road - (x^, y^)``.
2. Each update k, for every live candidate j at once:
   - corrected position ``c^j = (x^ + Dx^j, y^ + Dy^j)`` (Eq. 4.5-4.6 = 4.9-4.10);
   - for every road segment near any corrected position (one STRtree box query), the road
     point minimizing the position part of the cost on that segment (closed form: the
     cost is quadratic along the segment), then the full cost (Eq. 4.1)
     ``C = psi_x^2 eps_x^2 + psi_xy^2 eps_x eps_y + psi_y^2 eps_y^2
         + psi_theta^2 eps_theta^2 + psi_d^2 eps_d^2 + psi_c^2 eps_c^2 + psi_p^2 eps_p``
     with ``eps = p_map - c`` (Eq. 4.2-4.3) and the heading error
     ``eps_theta = wrap(theta_m - theta^)`` (Eq. 4.4) for the better of the two travel
     directions of the segment (``psi_theta^2`` is lowered by the estimate's heading
     variance, ``1 / (1 / psi_theta^2 + var)``, and while turning, by
     ``1 + (omega / turn_rate_ref)^2``: mid-turn no road has the vehicle's heading);
     driving a one-way segment backwards sets the directionality error ``eps_d = 1``.
     The "..." terms of Eq. 4.1 this map supports:
     ``eps_c = 1`` if the segment is not within ``connect_hops`` graph steps of the
     candidate's previous segment (moving only along connected roads), and
     ``eps_p = Delta^T (P + sigma_map^2 I)^-1 Delta``, the Mahalanobis size of the
     correction against the estimate's own position covariance (a correction much larger
     than the filter's uncertainty is unlikely);
   - ``C*^j`` = the minimum over the road points within ``search_radius_m`` of ``c^j``
     (``no_road_cost`` if there is none);
   - the cumulative cost ``S^j += w_k C*^j`` (Eq. 4.7-4.8), with ``w_k`` = distance moved
     since the last update / ``cost_spacing_m`` (clipped to [0, 2]), so S is a cost per
     distance driven and does not grow while the vehicle stands still or with the rate;
   - the correction steps toward the best road point:
     ``Delta^j += lambda (p*^j - c^j)`` (Eq. 4.11-4.13, lambda ~ 0.7).
3. Elimination: ``S^j - S* > eliminate_margin`` (S* = Eq. 4.8's minimum). The thesis
   compares S^j with a fixed threshold; since every S grows without bound (the correct
   correction too, by noise), the threshold is applied relative to S* (decision D3).
   Merging: of corrections closer than ``merge_distance_m`` only the cheapest survives.
4. Confidence: ``p_j ~ exp(-(S^j - S*) / (2 T))`` (T = ``confidence_temperature``: the
   per-update costs are not independent, so the raw ``exp(-S/2)`` would be
   over-confident); the confidence is the share of the candidates on the best candidate's
   OSM way. Lock (Section 4.4.4) once ``lock_min_updates`` updates have passed, the best
   candidate's recent cost is below ``lock_cost`` and either the confidence reaches
   ``lock_confidence`` or at most ``lock_max_candidates`` remain.
5. Off-road: the best candidate's recent cost (an exponential average with weight
   ``recent_alpha``) above ``offroad_cost`` means no road explains the path (a parking
   lot): the lock is dropped, nothing is published, the candidates are discarded, and
   the matcher re-initializes from the next estimate (re-acquisition).
6. Output (Section 4.4.4): the best candidate's road point, the cross-track unit normal,
   and a covariance tight across the road (``cross_track_sigma_m``) and loose along it
   (``along_track_sigma_m``, or the along-track spread of the candidates on the same
   road, whichever is larger).

Decisions D11-D13 (docs/mapmatch.md; the failure modes of a real 1 Hz track, issue 13):
movement is the filter's speed times dt, the correction step is taken per distance
driven and a way switch without movement pays ``standstill_switch_cost`` (D11); a jump
to an unconnected road keeps the lock off for ``lock_min_updates`` (D12); a candidate
leaving its way for a nearly parallel one that goes on leaves a twin on it, and close
corrections merge only on the same way (D13).

Decision D1 (thesis slip, spec/README.md): the first term of Eq. 4.1 is read as
``psi_x^2 (eps_x)^2``; the printed ``psi_x^2 (eps_y)^2`` would weigh eps_y twice and
leave eps_x without a quadratic term, so the cost would not grow with distance along x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lvnav_mapmatch.errors import MatchInputError
from lvnav_mapmatch.match_types import Estimate, Match, MatcherParams, check_non_negative
from lvnav_mapmatch.road_cost import RoadCost
from lvnav_sim.frames import wrap_angle
from lvnav_sim.roadmap import RoadMap

__all__ = ['CostMatcher', 'Estimate', 'Match', 'MatcherParams', 'check_non_negative']

TWIN_MAX_ANGLE_RAD = math.radians(30.0)  # D13: a branch this close to parallel gets a twin
_REAL = (int, float, np.floating)



@dataclass
class _Candidates:
    delta: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # corrections, m
    S: np.ndarray = field(default_factory=lambda: np.zeros(0))  # cumulative cost (Eq. 4.8)
    recent: np.ndarray = field(default_factory=lambda: np.zeros(0))  # averaged C*
    seg: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # last seg
    point: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # last map point
    reverse: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    # consecutive updates without a jump to an unconnected road (D12)
    run: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    FIELDS = ('delta', 'S', 'recent', 'seg', 'point', 'reverse', 'run')

    def __len__(self) -> int:
        return len(self.S)

    def keep(self, mask: np.ndarray) -> None:
        for name in self.FIELDS:
            setattr(self, name, getattr(self, name)[mask])

    def append_copies(self, rows: np.ndarray) -> None:
        """Append copies of the candidates ``rows`` (twins, D13)."""
        for name in self.FIELDS:
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, a[rows]]))


class CostMatcher:
    """Section 4.4's matcher over a :class:`~lvnav_sim.roadmap.RoadMap` (see module doc)."""

    def __init__(self, roadmap: RoadMap, params: MatcherParams | None = None) -> None:
        self.map = roadmap
        self.p = params or MatcherParams()
        self._cost = RoadCost(roadmap, self.p)  # Eq. 4.1 against the map
        sigma2 = self.p.default_position_sigma_m ** 2
        self._default_inv = self._mahalanobis_inv(sigma2, 0.0, sigma2)
        self.n_reinit = 0  # initializations of the candidates (the first one included)
        self.n_offroad = 0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything but the counts: the next estimate re-initializes the
        candidates (Section 4.4, first paragraph)."""
        self.c = _Candidates()
        self.locked = False
        self.updates_since_init = 0
        self.last_t: float | None = None
        self.last_xy: tuple[float, float] | None = None
        self.last_heading: float | None = None
        self.last_status = 'no_road'

    @property
    def n_candidates(self) -> int:
        return len(self.c)

    def candidate_positions(self, est_xy: np.ndarray) -> np.ndarray:
        """Corrected positions (N, 2) of the live candidates for an estimate position."""
        return np.asarray(est_xy, dtype=float)[None, :] + self.c.delta

    def candidate_points(self) -> np.ndarray:
        """The map points (N, 2) the live candidates matched at the last update."""
        return self.c.point.copy()

    # ------------------------------------------------------------------ input checks
    def _check(self, est: Estimate) -> tuple[tuple[float, float, float], float, float | None,
                                             float | None]:
        vals = (est.t, est.x, est.y)
        if not all([isinstance(v, _REAL) and math.isfinite(v) for v in vals]):
            raise MatchInputError(f'estimate time/position must be finite, got t={est.t}, '
                                  f'x={est.x}, y={est.y}')
        if self.last_t is not None and est.t < self.last_t:
            raise MatchInputError(f'estimate time went backwards: {est.t} < {self.last_t}')
        heading = est.heading_rad
        if heading is not None and not math.isfinite(heading):
            raise MatchInputError(f'estimate heading must be finite, got {heading}')
        speed = est.speed_m_s
        if speed is not None and not math.isfinite(speed):
            raise MatchInputError(f'estimate speed must be finite, got {speed}')
        P = est.covariance
        if P is None:
            return self._default_inv, 0.0, heading, speed
        P = np.asarray(P, dtype=float)
        if P.shape not in ((2, 2), (4, 4)) or not np.isfinite(P).all():
            raise MatchInputError(f'estimate covariance must be a finite 2x2 or 4x4 '
                                  f'matrix, got shape {P.shape}')
        rows = P.tolist()
        # the symmetric part of the position block, 0.5 (P + P^T)
        p00, p01, p11 = 0.5 * (rows[0][0] + rows[0][0]), 0.5 * (rows[0][1] + rows[1][0]), \
            0.5 * (rows[1][1] + rows[1][1])
        tol = -1e-9 * max(1.0, p00 + p11)
        if min(p00, p11, p00 * p11 - p01 ** 2) < tol:
            raise MatchInputError('estimate position covariance is not positive '
                                  'semi-definite')
        var_h = rows[2][2] if len(rows) == 4 else 0.0
        if var_h < 0.0:
            raise MatchInputError('estimate heading variance is negative')
        return self._mahalanobis_inv(p00, p01, p11), var_h, heading, speed

    def _mahalanobis_inv(self, p00: float, p01: float, p11: float
                         ) -> tuple[float, float, float]:
        """``(P + sigma_map^2 I)^-1`` of a position covariance (D5's correction prior): its
        entries (0, 0), (0, 1) = (1, 0), (1, 1)."""
        s2 = self.p.map_sigma_m ** 2
        a, b, c = p00 + s2, p01, p11 + s2
        det = a * c - b * b
        return c / det, -b / det, a / det

    @staticmethod
    def _mahalanobis(delta: np.ndarray, P_inv: tuple[float, float, float]
                     ) -> np.ndarray | float:
        """``Delta^T P_inv Delta`` per correction (D5's ``eps_p``; ``P_inv`` as
        :meth:`_mahalanobis_inv` gives it); one correction in plain floats, summed as numpy's
        einsum sums two (row by row)."""
        a, b, d = P_inv
        if len(delta) == 1:
            dx, dy = delta[0].tolist()
            return (dx * a * dx + dx * b * dy) + (dy * b * dx + dy * d * dy)
        return np.einsum('ni,ij,nj->n', delta, np.array([[a, b], [b, d]]), delta)

    # ------------------------------------------------------------------ the algorithm
    def _initialize(self, xy: np.ndarray) -> None:
        """Candidate corrections to every road point within the radius (Section 4.4)."""
        segs = self.map.segments_within(xy[0], xy[1], self.p.init_radius_m)
        pts, seg = self.map.sample_points(segs, self.p.init_spacing_m)
        inside = np.hypot(*(pts - xy).T) <= self.p.init_radius_m
        pts, seg = pts[inside], seg[inside]
        # one candidate per distinct point (shared segment ends appear twice)
        _, first = np.unique(np.round(pts, 3), axis=0, return_index=True)
        first = np.sort(first)
        pts, seg = pts[first], seg[first]
        n = len(pts)
        self.c = _Candidates(delta=pts - xy, S=np.zeros(n), recent=np.zeros(n),
                             seg=np.full(n, -1, dtype=np.int64), point=pts.copy(),
                             reverse=np.zeros(n, dtype=bool), run=np.zeros(n, dtype=np.int64))
        self.updates_since_init = 0
        self.locked = False
        self.n_reinit += 1

    def update(self, est: Estimate) -> Match:
        """One update of every candidate (Eq. 4.9-4.12), elimination, merging, lock."""
        P_inv, var_h, heading, speed = self._check(est)
        p = self.p
        t, x, y = float(est.t), float(est.x), float(est.y)
        moved, speed_eff, turn_rate = self._motion(t, (x, y), heading, speed)
        xy = np.array([x, y])
        self.last_t, self.last_xy, self.last_heading = t, (x, y), heading
        if len(self.c) == 0:
            self._initialize(xy)
            if len(self.c) == 0:
                self.last_status = 'no_road'
                return Match(t=t, status='no_road', locked=False, confidence=0.0,
                             n_candidates=0)
            weight = 1.0
        else:
            weight = min(2.0, moved / p.cost_spacing_m)
        w_move = min(1.0, weight)  # 0 standing still .. 1 moving one cost spacing or more
        use_heading = heading is not None and abs(speed_eff) >= p.min_speed_m_s
        psi_theta2 = 1.0 / (1.0 / p.psi_theta ** 2 + var_h) if p.psi_theta > 0 else 0.0
        if p.turn_rate_ref_rad_s > 0.0:  # while turning, the road heading is ill-defined
            psi_theta2 /= 1.0 + (turn_rate / p.turn_rate_ref_rad_s) ** 2
        first = self.updates_since_init == 0
        c = self.c
        corr = xy + c.delta  # Eq. 4.9-4.10
        b = self._cost.best(corr, c.seg, heading, psi_theta2, use_heading,
                            0.0 if first else p.standstill_switch_cost * (1.0 - w_move))
        cstar, point, seg, reverse, jump = b.cost, b.point, b.seg, b.reverse, b.jump
        if not first and w_move >= 0.5 and b.any_left:
            cstar, point, seg, reverse, jump = self._add_twins(b)
            corr = xy + c.delta
        if p.psi_p > 0.0:  # the correction's size against the estimate's covariance
            cstar = cstar + p.psi_p ** 2 * self._mahalanobis(c.delta, P_inv)
        c.S += weight * cstar  # Eq. 4.7-4.8 (distance-weighted)
        a = p.recent_alpha
        c.recent = cstar.copy() if first else (1.0 - a) * c.recent + a * cstar
        # Eq. 4.11-4.12, the step per distance driven (D11): lambda after one cost spacing
        lam = p.lam if first else 1.0 - (1.0 - p.lam) ** w_move
        c.delta = c.delta + lam * (point - corr)
        c.seg, c.point, c.reverse = seg, point, reverse
        c.run = np.where(jump, 0, c.run + 1)
        self.updates_since_init += 1
        self._eliminate_and_merge()
        return self._decide(t)

    def _motion(self, t: float, xy: tuple[float, float], heading: float | None,
                speed: float | None) -> tuple[float, float, float]:
        """Distance moved since the last update (D11: at most the filter's speed times dt, not
        the fixes' jitter), the speed used to trust the heading, and the turn rate (rad/s)."""
        if self.last_xy is None:
            return 0.0, (speed if speed is not None else 0.0), 0.0
        moved = float(np.hypot(xy[0] - self.last_xy[0], xy[1] - self.last_xy[1]))
        dt = t - self.last_t
        speed_eff = speed if speed is not None else (moved / dt if dt > 0 else 0.0)
        if speed is not None and dt > 0:
            moved = min(moved, abs(speed) * dt)
        turn_rate = 0.0
        if heading is not None and self.last_heading is not None and dt > 0:
            turn_rate = wrap_angle(float(heading - self.last_heading)) / dt
        return moved, speed_eff, turn_rate

    def _add_twins(self, b) -> tuple[np.ndarray, ...]:
        """D13: a candidate leaving its way for a nearly parallel one (a shallow branch)
        leaves a twin on it (``b.own_*``: its best pair there); both are tracked until the
        cost tells them apart. Returns the per-candidate arrays with the twins appended."""
        c = self.c
        twins = np.flatnonzero(b.left & np.isfinite(b.own_cost))
        if len(twins):
            dh = wrap_angle(self.map.heading[b.seg[twins]] - self.map.heading[c.seg[twins]])
            twins = twins[np.abs(np.abs(dh) - math.pi / 2)
                          >= math.pi / 2 - TWIN_MAX_ANGLE_RAD]
        if len(twins):  # only where the old way goes on (not a street's next way)
            twins = twins[~self._cost.at_way_end(b.own_seg[twins], b.own_point[twins])]
        if not len(twins):
            return b.cost, b.point, b.seg, b.reverse, b.jump
        c.append_copies(twins)
        return (np.concatenate([b.cost, b.own_cost[twins]]),
                np.concatenate([b.point, b.own_point[twins]]),
                np.concatenate([b.seg, b.own_seg[twins]]),
                np.concatenate([b.reverse, b.own_reverse[twins]]),
                np.concatenate([b.jump, np.zeros(len(twins), bool)]))

    def _eliminate_and_merge(self) -> None:
        c, p = self.c, self.p
        if len(c) <= 1:
            return
        alive = c.S - c.S.min() <= p.eliminate_margin
        if np.count_nonzero(alive) < len(c):
            c.keep(alive)
        if p.merge_distance_m > 0.0 and len(c) > 1:
            dd = c.delta[:, None, :] - c.delta[None, :, :]
            close = np.einsum('ijk,ijk->ij', dd, dd) < p.merge_distance_m ** 2
            way = np.where(c.seg >= 0, self.map.way_id[np.maximum(c.seg, 0)], -1)
            close &= way[:, None] == way[None, :]  # D13: two roads are two hypotheses
            if np.count_nonzero(close) > len(c):  # a close pair besides each with itself
                order = np.lexsort((np.arange(len(c)), c.S))
                rank = np.empty(len(c), dtype=np.int64)
                rank[order] = np.arange(len(c))
                better = rank[None, :] < rank[:, None]  # column j is cheaper than row i
                c.keep(~np.any(close & better, axis=1))
        if len(c) > p.max_candidates:
            c.keep(np.argsort(c.S, kind='stable')[:int(p.max_candidates)])

    def _decide(self, t: float) -> Match:
        c, p, m = self.c, self.p, self.map
        n = len(c)
        if n == 0:
            self.locked = False
            self.last_status = 'off_road'
            self.n_offroad += 1
            return Match(t=t, status='off_road', locked=False, confidence=0.0, n_candidates=0)
        j = int(np.argmin(c.S)) if n > 1 else 0  # Eq. 4.7
        seg_j = int(c.seg[j])
        recent = float(c.recent[j])
        if seg_j < 0 or recent > p.offroad_cost:
            # no road explains the path: drop the lock, re-acquire from the next estimate
            self.n_offroad += 1
            self.c = _Candidates()
            self.locked = False
            self.last_status = 'off_road'
            return Match(t=t, status='off_road', locked=False, confidence=0.0,
                         n_candidates=0, best_cost=recent)
        way = int(m.way_id[seg_j])
        conf, w, on_way = 1.0, None, None
        if n > 1:
            w = np.exp(-(c.S - c.S[j]) / (2.0 * p.confidence_temperature))
            on_way = (c.seg >= 0) & (m.way_id[np.maximum(c.seg, 0)] == way)
            conf = float(w[on_way].sum() / w.sum())
        settled = int(c.run[j]) >= p.lock_min_updates  # D12: no unconnected jump lately
        if self.locked:
            self.locked = conf >= p.unlock_confidence and settled
        else:
            self.locked = (self.updates_since_init >= p.lock_min_updates and settled
                           and recent <= p.lock_cost
                           and (conf >= p.lock_confidence or n <= p.lock_max_candidates))
        heading = float(m.heading[seg_j])
        if c.reverse[j]:
            heading = wrap_angle(heading + math.pi)
        self.last_status = 'locked' if self.locked else 'acquiring'
        return Match(t=t, status=self.last_status, locked=self.locked, confidence=conf,
                     n_candidates=n, segment=seg_j, way_id=way, xy=c.point[j].copy(),
                     road_heading_rad=heading, normal=np.array([math.cos(heading),
                                                                -math.sin(heading)]),
                     covariance=self._covariance(heading, j, w, on_way),
                     best_cost=recent, correction=c.delta[j].copy())

    def _covariance(self, heading: float, j: int, w: np.ndarray | None,
                    on_way: np.ndarray | None) -> np.ndarray:
        """D8: ``s_ct^2 n n^T + s_at^2 u u^T`` at the road heading (``u`` along, ``n`` the
        normal to the right of travel), ``s_at`` at least the along-track spread of the
        candidates ``on_way`` (weights ``w``) around candidate ``j``."""
        p, c = self.p, self.c
        ue, un = math.sin(heading), math.cos(heading)  # along-track unit (E, N)
        spread = 0.0
        if w is not None:
            along = (c.point[on_way] - c.point[j]) @ np.array([ue, un])
            spread = math.sqrt(float(np.sum(w[on_way] * along ** 2) / w[on_way].sum()))
        s2_ct, s2_at = p.cross_track_sigma_m ** 2, max(p.along_track_sigma_m, spread) ** 2
        return np.array([[s2_ct * un * un + s2_at * ue * ue, (s2_at - s2_ct) * ue * un],
                         [(s2_at - s2_ct) * ue * un, s2_ct * ue * ue + s2_at * un * un]])
