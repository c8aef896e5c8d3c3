"""``ros2 run lvnav_mapmatch mapmatch_node``: the Section 4.4 matcher on ROS topics.

Subscribes ``/lvnav/fusion/odometry`` (``nav_msgs/Odometry``, frame ``map``); publishes,
once locked and confident (the match's confidence at least ``min_confidence``, by default
the lock's ``lock_confidence``: Section 4.2.3, a wrong road ruins the calibration, so a
locked match whose rivals have gained is withheld, counted ``withheld_low_confidence``;
so is one whose road runs more than ``max_heading_offset_rad``, default 30 deg, off the
moving vehicle's heading, counted ``withheld_heading``: a junction not yet turned at),
``/lvnav/mapmatch/pose`` (``geometry_msgs/PoseWithCovarianceStamped``:
tight across the road, loose along it: the aid ``ekf_node`` fuses), with each pose
``/lvnav/mapmatch/way``
(``std_msgs/String``, JSON ``{"stamp_s", "way_id", "name", "confidence"}``: the matched
road's OSM way id and name, for other stacks), ``/lvnav/mapmatch/markers`` (roads near
the vehicle, live candidates, the match) and ``/diagnostics`` (accepted / rejected counts
per reason, matcher state) once a second.

Parameters: ``map_file`` (OSM XML, GeoJSON or osmnx GraphML),
``datum_lat_deg``/``datum_lon_deg`` (the ENU origin of frame ``map``; NaN = the map's
centre, which must then equal the fusion's datum), ``max_segment_length_m``,
``frame_id``, ``marker_radius_m``, ``marker_period_s``, ``queue_depth`` (the
subscription's keep-last depth: a burst that fits is not lost), ``match_period_s`` (data
seconds: the first estimate stamped in each period of a grid from stamp 0 is taken, the
others in that period are skipped, counted ``skipped``: which estimates are taken does not
depend on which came first or were lost; ``ekf_node`` publishes after every input, 20-30
per second of data, more than a matcher at 10x real time keeps up with; 0: every one),
``min_confidence``, ``max_heading_offset_rad`` (pi/2: off). On
``/diagnostics`` also ``pose_lag_p50_s``/``p90``/``p99`` (last 1000 poses) and
``pose_lag_max_s``: the node clock at publishing minus the pose's stamp (on sim time:
how far behind the simulation the pose comes). Every
:class:`~lvnav_mapmatch.matcher.MatcherParams` field and every
:class:`~lvnav_mapmatch.ros.input_gate.GateParams` field under its own name (``lam`` is
lambda of Eq. 4.11-4.13).

Bad input (docs/mapmatch.md, "Bad input"): a bad message is rejected, counted per reason
(``rejected_<reason>`` on ``/diagnostics``, WARN while rejections occur) and logged (the
first of each reason at once, then at most every 5 s with the count); the node keeps
going. Messages lost before the callback (queue overflow) are counted as ``dropped``
from the publisher's sequence numbers. An empty ``map_file`` leaves the node up,
rejecting input, with an ERROR diagnostic; a map file that cannot be loaded, or a bad
parameter, is a configuration error: one line on stderr, exit status 2.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import time
from collections import Counter, deque
from dataclasses import fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from lvnav_mapmatch.errors import MapMatchError, MatchInputError
from lvnav_mapmatch.graphml import load_any_map
from lvnav_mapmatch.matcher import CostMatcher, Estimate, Match, MatcherParams
from lvnav_mapmatch.ros.adapters import (
    OdometryRejected,
    SequenceGaps,
    estimate_from_odometry,
    fill_pose_with_covariance,
    stamp_seconds,
)
from lvnav_mapmatch.ros.input_gate import GateParams, InputGate
from lvnav_mapmatch.waynames import way_names
from lvnav_sim.roadmap import Datum, RoadMapError
from lvnav_sim.ros.node_runner import run_node

NODE_NAME = 'mapmatch_node'
ODOMETRY_TOPIC = '/lvnav/fusion/odometry'
WAY_TOPIC = '/lvnav/mapmatch/way'
LOG_PERIOD_S = 5.0  # at most one log line per rejection reason this often (wall time)


class MapMatchNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.declare_parameter('map_file', '')
        self.declare_parameter('datum_lat_deg', math.nan)
        self.declare_parameter('datum_lon_deg', math.nan)
        self.declare_parameter('max_segment_length_m', 20.0)
        self.declare_parameter('frame_id', 'map')
        self.declare_parameter('marker_radius_m', 150.0)
        self.declare_parameter('marker_period_s', 0.5)
        self.declare_parameter('queue_depth', 1000)
        self.declare_parameter('match_period_s', 0.0)
        self.declare_parameter('min_confidence', math.nan)   # NaN: lock_confidence
        self.declare_parameter('max_heading_offset_rad', math.radians(30.0))
        for params in (MatcherParams(), GateParams()):
            for f in fields(params):
                self.declare_parameter(f.name, getattr(params, f.name))
        self.frame_id = self.get_parameter('frame_id').value
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        self.reported: Counter[str] = Counter()  # rejections up to the last diagnostics
        self.logged_at: dict[str, float] = {}
        self.published = 0
        self.gaps = SequenceGaps()
        self.last: Match | None = None
        self.last_marker_t = -math.inf
        self.map_error = ''
        self.matcher: CostMatcher | None = None
        self.names: dict[int, str] = {}
        self.gate = InputGate(_dataclass_from_parameters(self, GateParams))
        self.match_period_s = _seconds(self, 'match_period_s')
        self.taken_t = -math.inf           # stamp of the last estimate taken (s)
        self.skipped = 0
        self.withheld = 0
        self.withheld_heading = 0
        self.lag_s: deque[float] = deque(maxlen=1000)   # node clock - pose stamp, s
        self.lag_max_s = 0.0
        self._load()
        conf = float(self.get_parameter('min_confidence').value)
        if math.isnan(conf):
            conf = _dataclass_from_parameters(self, MatcherParams).lock_confidence
        if not 0.0 <= conf <= 1.0:
            raise MatchInputError(f'parameter min_confidence must be in [0, 1], got {conf}')
        self.min_confidence = conf
        offset = float(self.get_parameter('max_heading_offset_rad').value)
        if not 0.0 <= offset <= math.pi / 2:
            raise MatchInputError('parameter max_heading_offset_rad must be in [0, pi/2] '
                                  f'(pi/2: off), got {offset}')
        self.max_heading_offset_rad = offset
        depth = int(self.get_parameter('queue_depth').value)
        if depth < 1:
            raise MatchInputError(f'parameter queue_depth must be >= 1, got {depth}')
        self.pose_pub = self.create_publisher(PoseWithCovarianceStamped,
                                              '/lvnav/mapmatch/pose', 10)
        self.way_pub = self.create_publisher(String, WAY_TOPIC, 10)
        self.marker_pub = self.create_publisher(MarkerArray, '/lvnav/mapmatch/markers', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        # raw: an estimate thinned out by match_period_s costs its stamp, not a decode
        self.sub = self.create_subscription(Odometry, ODOMETRY_TOPIC, self.on_odometry, qos,
                                            raw=True)
        self.create_timer(1.0, self.publish_diagnostics)

    def _load(self) -> None:
        """The map and the matcher; an empty ``map_file`` leaves the node without them."""
        path = self.get_parameter('map_file').value
        if not path:
            self.map_error = 'parameter map_file is empty: no road map, input is rejected'
            self.get_logger().error(self.map_error)
            return
        lat = float(self.get_parameter('datum_lat_deg').value)
        lon = float(self.get_parameter('datum_lon_deg').value)
        datum = Datum(lat, lon) if math.isfinite(lat) and math.isfinite(lon) else None
        params = _dataclass_from_parameters(self, MatcherParams)
        roadmap = load_any_map(path, datum=datum, max_segment_length_m=float(
            self.get_parameter('max_segment_length_m').value))  # RoadMapError: exit 2
        self.matcher = CostMatcher(roadmap, params)
        self.names = way_names(path)
        dm = roadmap.datum
        self.get_logger().info(f'road map {path}: {roadmap.n_segments} segments, datum '
                               f'{dm.lat_deg:.7f}, {dm.lon_deg:.7f}'
                               + ('' if datum else ' (the map centre: check it equals the '
                                  "fusion's datum)"))

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        self._log(reason, f'rejected odometry ({reason}, {self.rejected[reason]} so far): '
                  f'{detail}')

    def _log(self, key: str, text: str) -> None:
        """A warning, at most one per ``key`` every LOG_PERIOD_S (the first at once)."""
        now = time.monotonic()
        if now - self.logged_at.get(key, -math.inf) >= LOG_PERIOD_S:
            self.logged_at[key] = now
            self.get_logger().warning(text)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _across_the_road(self, est: Estimate, match: Match) -> bool:
        """The moving vehicle's heading is more than ``max_heading_offset_rad`` off the
        matched road's direction (either way along it): the match cannot be the road it
        drives on (a junction the matcher has not yet turned at: the heading cost is
        de-weighted in turns). Unknown heading, or below ``min_speed_m_s``: no test."""
        if (est.heading_rad is None or match.road_heading_rad is None
                or est.speed_m_s is None or est.speed_m_s < self.matcher.p.min_speed_m_s
                or self.max_heading_offset_rad >= math.pi / 2):
            return False
        off = (est.heading_rad - match.road_heading_rad) % math.pi   # either way: mod pi
        return min(off, math.pi - off) > self.max_heading_offset_rad

    def _period_of(self, t: float) -> float:
        """The ``match_period_s`` bin of stamp ``t`` (a grid from stamp 0, so the
        estimates taken do not depend on which messages were lost or came first; NaN
        when thinning is off: no two bins equal)."""
        if self.match_period_s <= 0.0 or not math.isfinite(t):
            return math.nan
        return float(round(t * 1e9) // round(self.match_period_s * 1e9))

    def on_odometry(self, data: bytes, info: dict) -> None:
        """One serialized odometry message and its rclpy message info (two parameters, no
        default: rclpy passes the info only to a callback that needs two arguments)."""
        seq = info.get('publication_sequence_number') if info else None
        lost = self.gaps.see(seq, self.sub.get_publisher_count())
        if lost:
            self._log('dropped', f'{lost} odometry message(s) lost before the callback '
                      f'({self.gaps.lost} so far): queue_depth too small for the bursts?')
        if self.matcher is None:
            self._reject('no_map', self.map_error)
            return
        t = _cdr_stamp_s(data)
        if self.taken_t <= t and self._period_of(t) == self._period_of(self.taken_t):
            self.skipped += 1               # thinned out, not a rejection
            return
        try:
            msg = deserialize_message(data, Odometry)
        except Exception as exc:  # a message that does not decode
            self._reject('undecodable', str(exc))
            return
        t = stamp_seconds(msg.header.stamp)
        try:
            est = estimate_from_odometry(msg, self.frame_id)
        except OdometryRejected as exc:
            self._reject(exc.reason, str(exc))
            return
        verdict = self.gate.check(est, self._now_s())
        if not verdict.accept:
            self._reject(verdict.reason, verdict.detail)
            return
        if verdict.restart:
            self.matcher.reset()
            self._log('restart', f'odometry stream moved ({verdict.reason}): {verdict.detail}')
        try:
            match = self.matcher.update(est)
        except MapMatchError as exc:
            self._reject('matcher_input', str(exc))
            return
        self.gate.commit(est, verdict.restart)
        self.taken_t = t
        self.accepted += 1
        self.last = match
        if match.locked and match.confidence < self.min_confidence:
            self.withheld += 1
        elif match.locked and self._across_the_road(est, match):
            self.withheld_heading += 1
        elif match.locked:
            out = PoseWithCovarianceStamped()
            out.header.stamp = msg.header.stamp
            out.header.frame_id = self.frame_id
            fill_pose_with_covariance(out, match)
            self.pose_pub.publish(out)
            self.published += 1
            now = self._now_s()
            if now > 0:
                self.lag_s.append(now - t)
                self.lag_max_s = max(self.lag_max_s, now - t)
            self.way_pub.publish(String(data=json.dumps({
                'stamp_s': stamp_seconds(msg.header.stamp), 'way_id': match.way_id,
                'name': self.names.get(match.way_id, ''),
                'confidence': round(float(match.confidence), 4)})))
        if t - self.last_marker_t >= float(self.get_parameter('marker_period_s').value) or \
                t < self.last_marker_t:
            self.last_marker_t = t
            self.marker_pub.publish(self._markers(msg, est.x, est.y, match))

    def _markers(self, msg: Odometry, x: float, y: float, match: Match) -> MarkerArray:
        m = self.matcher.map
        arr = MarkerArray()
        roads = Marker()
        roads.header.stamp = msg.header.stamp
        roads.header.frame_id = self.frame_id
        roads.ns, roads.id, roads.type, roads.action = 'roads', 0, Marker.LINE_LIST, Marker.ADD
        roads.scale.x = 1.0
        roads.color.r = roads.color.g = roads.color.b = 0.7
        roads.color.a = 1.0
        roads.pose.orientation.w = 1.0
        for s in m.segments_within(x, y, float(self.get_parameter('marker_radius_m').value)):
            roads.points.append(Point(x=float(m.xy0[s, 0]), y=float(m.xy0[s, 1]), z=0.0))
            roads.points.append(Point(x=float(m.xy1[s, 0]), y=float(m.xy1[s, 1]), z=0.0))
        cands = Marker()
        cands.header = roads.header
        cands.ns, cands.id, cands.type, cands.action = 'candidates', 1, Marker.POINTS, \
            Marker.ADD
        cands.scale.x = cands.scale.y = 2.0
        cands.color.r, cands.color.g, cands.color.b, cands.color.a = 1.0, 0.6, 0.0, 1.0
        cands.pose.orientation.w = 1.0
        for px, py in self.matcher.candidate_points():
            cands.points.append(Point(x=float(px), y=float(py), z=0.0))
        best = Marker()
        best.header = roads.header
        best.ns, best.id, best.type = 'match', 2, Marker.SPHERE
        best.action = Marker.ADD if match.xy is not None else Marker.DELETE
        best.scale.x = best.scale.y = best.scale.z = 5.0
        best.color.g, best.color.a = 1.0, 1.0
        best.color.r = 0.0 if match.locked else 1.0
        best.pose.orientation.w = 1.0
        if match.xy is not None:
            best.pose.position.x, best.pose.position.y = float(match.xy[0]), float(match.xy[1])
        arr.markers = [roads, cands, best]
        return arr

    def publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = f'{NODE_NAME}: map-matching'
        st.hardware_id = 'lvnav'
        new = self.rejected - self.reported
        self.reported = self.rejected.copy()
        if self.matcher is None:
            st.level, st.message = DiagnosticStatus.ERROR, self.map_error
        elif self.last is None:
            st.level, st.message = DiagnosticStatus.WARN, 'no odometry yet'
        else:
            st.level = DiagnosticStatus.OK if self.last.status in ('locked', 'acquiring') \
                else DiagnosticStatus.WARN
            st.message = self.last.status
        if new and self.matcher is not None:
            st.level = max(st.level, DiagnosticStatus.WARN)
            st.message += '; rejected ' + ', '.join(f'{n} {k}' for k, n in sorted(new.items()))
        kv = {'accepted': self.accepted, 'rejected': sum(self.rejected.values()),
              'dropped': self.gaps.lost, 'published_poses': self.published,
              'skipped': self.skipped, 'withheld_low_confidence': self.withheld,
              'withheld_heading': self.withheld_heading,
              'pose_lag_max_s': round(self.lag_max_s, 3),
              'restarts': self.gate.n_restarts}
        kv.update({f'rejected_{k}': v for k, v in sorted(self.rejected.items())})
        if self.lag_s:
            lag = np.percentile(np.array(self.lag_s), [50, 90, 99])
            kv.update({f'pose_lag_p{q}_s': round(float(v), 3)
                       for q, v in zip((50, 90, 99), lag, strict=True)})
        if self.last is not None:
            kv.update({'locked': self.last.locked, 'confidence': round(self.last.confidence, 4),
                       'candidates': self.last.n_candidates,
                       'way_id': self.last.way_id if self.last.way_id is not None else '',
                       'best_recent_cost': round(self.last.best_cost, 4)})
        if self.matcher is not None:
            kv.update({'reinitializations': self.matcher.n_reinit,
                       'off_road_events': self.matcher.n_offroad,
                       'map_segments': self.matcher.map.n_segments})
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in kv.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)


def _cdr_stamp_s(data: bytes) -> float:
    """``header.stamp`` of a serialized message that starts with a Header (CDR: a 4-byte
    encapsulation, then int32 sec, uint32 nanosec), s; NaN when too short."""
    if len(data) < 12:
        return math.nan
    sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec + nsec * 1e-9


def _seconds(node: Node, name: str) -> float:
    """A non-negative number of seconds from parameter ``name`` (else MatchInputError)."""
    raw = node.get_parameter(name).value
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise MatchInputError(f'parameter {name} must be a number, got {raw!r}') from None
    if not value >= 0.0:
        raise MatchInputError(f'parameter {name} must be >= 0 s, got {raw!r}')
    return value


def _dataclass_from_parameters(node: Node, cls):
    """``cls`` (MatcherParams, GateParams) from the node's parameters of the same names,
    each converted to the type of its default; a bad value raises MatchInputError."""
    default = cls()
    values = {}
    for f in fields(cls):
        raw = node.get_parameter(f.name).value
        try:
            values[f.name] = type(getattr(default, f.name))(raw)
        except (TypeError, ValueError):
            raise MatchInputError(f'parameter {f.name} must be a number, got {raw!r}') from None
    return cls(**values)


def main(args=None) -> int:
    """Run the node; SIGINT/SIGTERM (also while the map is loading) end it with exit 0; a
    map that cannot be loaded or a bad parameter: one line on stderr, exit 2."""
    return run_node(MapMatchNode, NODE_NAME, args,
                    config_errors=(RoadMapError, MapMatchError))


if __name__ == '__main__':
    sys.exit(main())
