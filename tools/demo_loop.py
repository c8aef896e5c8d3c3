"""``make demo``'s open- against closed-loop comparison (issue 13; docs/demo.md).

The live run is the closed loop: ekf_node fuses mapmatch_node's poses. The open loop is
``lvnav fuse`` on the recorded bag with ``map_matching.enabled=false`` (the same sensor
messages, no map). For each: the fused track's cross-track error RMS against the truth
(the vehicle's left +, at the estimates' stamps), heading error RMS, gyro bias error RMS
(``/lvnav/fusion/sensor_errors`` against ``/lvnav/truth/sensor_errors``); for the poses fed
to the filter, the matched cross-track RMS and how many were on a wrong road: the matched
OSM way (``/lvnav/mapmatch/way``) has no segment within ``WRONG_ROAD_TOL_M`` of the true
position at that stamp (the simulator drives the route's centreline; the tolerance covers
the rounded corners, Oakland's parallel streets are ~100 m apart).
"""

from __future__ import annotations

import json
import math
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lvnav_sim.frames import yaw_of

WRONG_ROAD_TOL_M = 15.0
#: Acceptance (issue 13): fused cross-track RMS within this factor of the matched one.
ACCEPT_FACTOR = 1.5


@dataclass
class Series:
    """Stamped rows (s, then the values) of one topic."""

    t: np.ndarray
    v: np.ndarray

    @classmethod
    def of(cls, rows: list[tuple]) -> Series:
        a = np.asarray(sorted(rows), dtype=float).reshape(len(rows), -1)
        if len(a):                       # the last row of each stamp (the final estimate)
            keep = np.append(np.diff(a[:, 0]) > 0, True)
            a = a[keep]
        return cls(a[:, 0] if len(a) else np.zeros(0), a[:, 1:])


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _value(msg: Any, key: str) -> float | None:
    for st in msg.status:
        for kv in st.values:
            if kv.key == key:
                return float(kv.value)
    return None


def read(bag_path: Path, topics: dict[str, str]) -> dict[str, Series]:
    """``{name: Series}`` of odometry (x, y, yaw), sensor errors (gyro bias), map poses
    (x, y) and ways (way id) from the bag; ``topics`` maps a name to its topic."""
    from lvnav_sim.bagio import BagReader

    rows: dict[str, list] = {name: [] for name in topics}
    by_topic = {t: n for n, t in topics.items()}
    with BagReader(bag_path) as bag:
        present = [t for t in by_topic if t in bag.topics]
        for mm in bag.messages(topics=present):
            msg = bag.deserialize(mm.data, mm.msgtype)
            name = by_topic[mm.topic]
            if mm.msgtype.endswith('Odometry'):
                p = msg.pose.pose
                rows[name].append((_stamp(msg), p.position.x, p.position.y,
                                   yaw_of(p.orientation)))
            elif mm.msgtype.endswith('PoseWithCovarianceStamped'):
                p = msg.pose.pose.position
                rows[name].append((_stamp(msg), p.x, p.y))
            elif mm.msgtype.endswith('String'):
                way = json.loads(msg.data)
                rows[name].append((float(way['stamp_s']), float(way['way_id'])))
            else:
                key = 'gyro.bias_rad_s' if 'truth' in mm.topic else 'gyro_bias_rad_s'
                value = _value(msg, key)
                if value is not None:
                    rows[name].append((_stamp(msg) if msg.header.stamp.sec else
                                       mm.t_ns * 1e-9, value))
    return {name: Series.of(r) for name, r in rows.items()}


def _errors(truth: Series, track: Series) -> tuple[np.ndarray, np.ndarray]:
    """Cross-track (m) and heading (rad) errors of ``track`` at its stamps."""
    t = track.t[(track.t >= truth.t[0]) & (track.t <= truth.t[-1])]
    inside = np.isin(track.t, t)
    yaw = np.unwrap(truth.v[:, 2])
    e = np.interp(t, truth.t, truth.v[:, 0])
    n = np.interp(t, truth.t, truth.v[:, 1])
    th = np.interp(t, truth.t, yaw)
    de, dn = track.v[inside, 0] - e, track.v[inside, 1] - n
    cross = -np.sin(th) * de + np.cos(th) * dn
    head = (track.v[inside, 2] - th + np.pi) % (2 * np.pi) - np.pi if track.v.shape[1] > 2 \
        else np.zeros(0)
    return cross, head


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _gyro_bias_error(truth: Series, est: Series) -> np.ndarray:
    if not len(truth.t) or not len(est.t):
        return np.zeros(0)
    t = est.t[(est.t >= truth.t[0]) & (est.t <= truth.t[-1])]
    return est.v[np.isin(est.t, t), 0] - np.interp(t, truth.t, truth.v[:, 0])


def wrong_road(truth: Series, ways: Series, roadmap: Any) -> int:
    """How many fed matches name a way with no segment within WRONG_ROAD_TOL_M of the
    true position at their stamp."""
    wrong = 0
    for t, way in zip(ways.t, ways.v[:, 0], strict=True):
        x = float(np.interp(t, truth.t, truth.v[:, 0]))
        y = float(np.interp(t, truth.t, truth.v[:, 1]))
        near = roadmap.segments_within(x, y, WRONG_ROAD_TOL_M)
        wrong += int(way) not in set(roadmap.way_id[near].tolist())
    return wrong


def metrics(truth: dict[str, Series], fused: dict[str, Series]) -> dict[str, float | None]:
    cross, head = _errors(truth['odometry'], fused['odometry'])
    bias = _gyro_bias_error(truth['errors'], fused['errors'])
    return {'cross_track_rms_m': _rms(cross), 'heading_rms_deg':
            None if not head.size else math.degrees(_rms(head)),
            'gyro_bias_error_rms_deg_h':
            None if not bias.size else math.degrees(_rms(bias)) * 3600.0}


def open_loop_bag(bag: Path, out: Path, log: Path) -> Path:
    """``lvnav fuse`` on the recorded bag without the map: the open loop."""
    with log.open('w') as f:
        subprocess.run(['lvnav', 'fuse', '--bag', str(bag), '--out', str(out), '--quiet',
                        '--set', 'map_matching.enabled=false'], check=True, stdout=f,
                       stderr=subprocess.STDOUT, timeout=600)
    return out


def compare(bag: Path, open_bag: Path, cfg: Any) -> dict[str, Any]:
    """The comparison (module docstring) as a dict, with its Markdown table."""
    from lvnav_mapmatch.graphml import load_any_map
    from lvnav_sim.resources import resolve_path
    from lvnav_sim.roadmap import Datum

    truth = read(bag, {'odometry': '/lvnav/truth/odometry',
                       'errors': '/lvnav/truth/sensor_errors'})
    live = read(bag, {'odometry': '/lvnav/fusion/odometry',
                      'errors': '/lvnav/fusion/sensor_errors',
                      'poses': '/lvnav/mapmatch/pose', 'ways': '/lvnav/mapmatch/way'})
    replay = read(open_bag, {'odometry': '/lvnav/fusion/odometry',
                             'errors': '/lvnav/fusion/sensor_errors'})
    roadmap = load_any_map(resolve_path(cfg['trajectory.map_file']),
                           datum=Datum(cfg['datum.latitude_deg'], cfg['datum.longitude_deg']))
    matched, _ = _errors(truth['odometry'], live['poses'])
    fed = len(live['ways'].t)
    out = {'open_loop': metrics(truth, replay), 'closed_loop': metrics(truth, live),
           'matched_cross_track_rms_m': _rms(matched),
           'matched_declared_cross_track_rms_m': _rms(declared_cross_sigma(bag)),
           'fed_poses': fed,
           'wrong_road_fed': wrong_road(truth['odometry'], live['ways'], roadmap),
           'wrong_road_tolerance_m': WRONG_ROAD_TOL_M, 'matcher': matcher_diagnostics(bag)}
    for name, track in (('open_loop', replay), ('closed_loop', live)):
        at = _at(track['odometry'], live['poses'].t)   # where a match was fed
        out[name]['cross_track_rms_at_matches_m'] = _rms(_errors(truth['odometry'], at)[0])
    matched_rms = out['matched_cross_track_rms_m'] or math.nan
    out['fused_over_matched'] = out['closed_loop']['cross_track_rms_m'] / matched_rms
    out['fused_over_matched_at_matches'] = (
        out['closed_loop']['cross_track_rms_at_matches_m'] / matched_rms)
    out['accepted'] = out['fused_over_matched_at_matches'] <= ACCEPT_FACTOR
    out['markdown'] = markdown(out)
    return out


def _at(track: Series, t: np.ndarray) -> Series:
    """``track``'s position interpolated at the stamps ``t`` inside it."""
    t = t[(t >= track.t[0]) & (t <= track.t[-1])] if len(track.t) else t[:0]
    return Series(t, np.column_stack([np.interp(t, track.t, track.v[:, 0]),
                                      np.interp(t, track.t, track.v[:, 1])]))


def declared_cross_sigma(bag_path: Path) -> np.ndarray:
    """The cross-track standard deviation (m) each fed pose declares: the square root of
    its 2x2 position covariance's smaller eigenvalue (tight across the road)."""
    from lvnav_sim.bagio import BagReader

    out = []
    with BagReader(bag_path) as bag:
        for mm in bag.messages(topics=['/lvnav/mapmatch/pose']):
            c = np.asarray(bag.deserialize(mm.data, mm.msgtype).pose.covariance).reshape(6, 6)
            out.append(math.sqrt(max(float(np.linalg.eigvalsh(c[:2, :2])[0]), 0.0)))
    return np.asarray(out)


def matcher_diagnostics(bag_path: Path) -> dict[str, str]:
    """mapmatch_node's last /diagnostics values in the bag (pose lag, skipped, ...)."""
    from lvnav_sim.bagio import BagReader

    last: dict[str, str] = {}
    with BagReader(bag_path) as bag:
        for mm in bag.messages(topics=['/diagnostics']):
            for st in bag.deserialize(mm.data, mm.msgtype).status:
                if st.name.startswith('mapmatch_node'):
                    last = {kv.key: kv.value for kv in st.values}
    return last


def _f(v: float | None, digits: int = 3) -> str:
    return '-' if v is None else f'{v:.{digits}g}'


def markdown(c: dict[str, Any]) -> str:
    o, k, m = c['open_loop'], c['closed_loop'], c['matcher']
    share = c['wrong_road_fed'] / c['fed_poses'] if c['fed_poses'] else 0.0
    lines = [
        '## Open loop against closed loop (map-matched positions fed to ekf_node)', '',
        '| | open loop (lvnav fuse, no map) | closed loop (live) |', '| --- | ---: | ---: |',
        f'| fused cross-track RMS, m (whole drive) | {_f(o["cross_track_rms_m"])} | '
        f'{_f(k["cross_track_rms_m"])} |',
        f'| fused cross-track RMS, m (at the fed matches) | '
        f'{_f(o["cross_track_rms_at_matches_m"])} | {_f(k["cross_track_rms_at_matches_m"])} |',
        f'| heading RMS, deg | {_f(o["heading_rms_deg"])} | {_f(k["heading_rms_deg"])} |',
        f'| gyro bias error RMS, deg/h | {_f(o["gyro_bias_error_rms_deg_h"])} | '
        f'{_f(k["gyro_bias_error_rms_deg_h"])} |', '',
        f'Matched cross-track RMS {_f(c["matched_cross_track_rms_m"])} m (the poses '
        f'declare {_f(c["matched_declared_cross_track_rms_m"])} m RMS across the road); '
        f'fused / matched '
        f'{c["fused_over_matched_at_matches"]:.2f} at the fed matches (acceptance <= '
        f'{ACCEPT_FACTOR}: {"met" if c["accepted"] else "NOT met"}), '
        f'{c["fused_over_matched"]:.2f} over the whole drive (start-up before the first '
        f'lock and the poses too late for the filter included). Poses fed: '
        f'{c["fed_poses"]}, on a wrong road: {c["wrong_road_fed"]} ({100 * share:.1f} %; '
        f'the matched way farther than {c["wrong_road_tolerance_m"]:g} m from the true '
        f'position). Pose lag behind the simulation (mapmatch_node): p50 '
        f'{m.get("pose_lag_p50_s", "-")} s, p90 {m.get("pose_lag_p90_s", "-")} s, p99 '
        f'{m.get("pose_lag_p99_s", "-")} s, max {m.get("pose_lag_max_s", "-")} s; matches '
        f'withheld at low confidence: {m.get("withheld_low_confidence", "-")}, across the '
        f'vehicle\'s heading: {m.get("withheld_heading", "-")}.', '']
    return '\n'.join(lines)
