"""The budget of a recorded drive: its configuration, nominal trajectory and
measurement schedule read from a bag."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from lvnav_fusion.analysis.budget.compute import Budget, BudgetError, _ordered
from lvnav_fusion.analysis.sensitivity import AnalysisSystem, run
from lvnav_sim.frames import yaw_of

#: Topics whose stamps give the measurement schedule of a recorded drive.
SCHEDULE_TOPICS = {
    'gps': '/lvnav/gps/fix',
    'compass': '/lvnav/compass/heading',
    'gps_heading': '/lvnav/gps/heading',
    'odometer': '/lvnav/odometer/pulses',
}
#: Nominal trajectory of a recorded drive: the truth if recorded, else the estimate.
TRAJECTORY_TOPICS = ('/lvnav/truth/odometry', '/lvnav/fusion/odometry')
#: The map-matched poses (``geometry_msgs/PoseWithCovarianceStamped``) ekf_node fuses.
MAP_POSE_TOPIC = '/lvnav/mapmatch/pose'


def message_time_s(msg: Any, log_ns: int) -> float:
    """A bag message's time (s): its header stamp, or its log time when it has no header
    or a zero stamp."""
    header = getattr(msg, 'header', None)
    if header is not None:
        st = header.stamp
        if st.sec or st.nanosec:
            return st.sec + st.nanosec * 1e-9
    return log_ns * 1e-9


def _read_trajectory(bag: Any, topic: str) -> tuple[list[float], ...]:
    """Stamps, ROS yaw, speed and ENU position of the odometry on ``topic``."""
    ts, yaw, speed, xy = [], [], [], []
    for mm in bag.messages(topics=[topic]):
        od = bag.deserialize(mm.data, mm.msgtype)
        ts.append(message_time_s(od, mm.t_ns))
        yaw.append(yaw_of(od.pose.pose.orientation))
        speed.append(od.twist.twist.linear.x)
        xy.append((od.pose.pose.position.x, od.pose.pose.position.y))
    return ts, yaw, speed, xy


def _read_poses(bag: Any):
    """The bag's map-matched poses (:class:`~lvnav_fusion.analysis.map_rows.PoseTrack`),
    or None if it has none."""
    from lvnav_fusion.analysis.map_rows import PoseTrack

    if MAP_POSE_TOPIC not in bag.topics:
        return None
    ts, xy, road, cov = [], [], [], []
    for mm in bag.messages(topics=[MAP_POSE_TOPIC]):
        msg = bag.deserialize(mm.data, mm.msgtype)
        ts.append(message_time_s(msg, mm.t_ns))
        xy.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
        road.append(math.pi / 2 - yaw_of(msg.pose.pose.orientation))
        cov.append(np.asarray(msg.pose.covariance, float).reshape(6, 6)[:2, :2])
    if not ts:
        return None
    return PoseTrack(t=np.asarray(ts), xy=np.asarray(xy, float).reshape(-1, 2),
                     road_heading_rad=np.asarray(road), covariance=np.asarray(cov))


def drive_from_bag(path: str, cfg: Mapping[str, Any], recover: bool = False,
                   problems: list[str] | None = None):
    """The nominal trajectory and measurement schedule recorded in a bag.

    Trajectory: ``/lvnav/truth/odometry`` if present, else ``/lvnav/fusion/odometry``
    (ROS yaw converted to the thesis heading, ``Theta = pi/2 - yaw``; speed = twist
    ``linear.x``), interpolated on the filter grid from its first to its last stamp.
    Schedule: a sensor is measured at a step when one of its messages is stamped within
    half a filter period of it; a gap in its messages is an outage. With
    ``map_matching.enabled``, the map-matching rows (:mod:`lvnav_fusion.analysis.map_rows`:
    the road normal at each nominal position on the configuration's road map, the
    schedule of the bag's map-matched poses).

    A damaged bag raises ``bagio.BagCorruptError`` (naming the file and the offset);
    ``recover=True`` reads its readable part, and what it skipped is appended to
    ``problems`` (when given).
    """
    from lvnav_fusion.analysis.reference_system import RecordedDrive
    from lvnav_fusion.sensors.map_matching import SENSOR as MAP_MATCHING
    from lvnav_sim.bagio import BagReader

    T = float(cfg['run.filter_period_s'])
    with_map = MAP_MATCHING.enabled(cfg)
    with BagReader(path, recover=recover) as bag:
        topic = next((tp for tp in TRAJECTORY_TOPICS if tp in bag.topics), None)
        if topic is None:
            raise BudgetError(f'bag {path}: no trajectory ({" or ".join(TRAJECTORY_TOPICS)})')
        ts, yaw, speed, xy = _read_trajectory(bag, topic)
        stamps: dict[str, list[float]] = {}
        for sensor, tp in SCHEDULE_TOPICS.items():
            if tp in bag.topics:
                stamps[sensor] = [message_time_s(bag.deserialize(mm.data, mm.msgtype), mm.t_ns)
                                  for mm in bag.messages(topics=[tp])]
        poses = _read_poses(bag) if with_map else None
        if problems is not None:
            problems.extend(p for p in bag.problems if p not in problems)
    if len(ts) < 2:
        raise BudgetError(f'bag {path}: {topic} has fewer than two messages')
    ts_a = np.asarray(ts)
    order = np.argsort(ts_a)
    ts_a = ts_a[order]
    heading = np.unwrap(math.pi / 2 - np.asarray(yaw)[order])
    spd = np.asarray(speed)[order]
    t = np.arange(ts_a[0], ts_a[-1] + 1e-9, T)
    measured = {}
    for sensor, st in stamps.items():
        k = np.round((np.asarray(st) - t[0]) / T).astype(int)
        mask = np.zeros(t.size, bool)
        mask[k[(k >= 0) & (k < t.size)]] = True
        measured[sensor] = mask
    heading_t = np.interp(t, ts_a, heading)
    rows = None
    if with_map:
        pos = np.asarray(xy, float)[order]
        pos_t = np.stack([np.interp(t, ts_a, pos[:, 0]), np.interp(t, ts_a, pos[:, 1])], -1)
        rows = _map_rows(path, cfg, t, pos_t, heading_t, poses,
                         truth=topic == TRAJECTORY_TOPICS[0])
    return RecordedDrive(t=t, speed=np.interp(t, ts_a, spd), heading=heading_t,
                         measured=measured, source=f'{path} ({topic})', map_rows=rows)


def _map_rows(path: str, cfg: Mapping[str, Any], t: np.ndarray, xy: np.ndarray,
              heading: np.ndarray, poses: Any, truth: bool):
    """The map-matching rows of the drive on the road map its configuration names."""
    from lvnav_fusion.analysis.map_rows import map_rows, road_map_of
    from lvnav_sim.roadmap import RoadMapError

    try:
        road_map, source = road_map_of(cfg)
    except RoadMapError as exc:
        raise BudgetError(f'bag {path}: map-matching needs the road map of the drive: '
                          f'{exc}') from None
    return map_rows(road_map, t, xy, heading, float(cfg['run.filter_period_s']), poses,
                    truth, source)


def compute_bag(path: str, overrides: Mapping[str, Any] | None = None,
                recover: bool = False) -> Budget:
    """The budget of a recorded drive: configuration ``/lvnav/config`` of the bag (plus
    ``overrides``), trajectory and schedule from its messages (:func:`drive_from_bag`).

    A missing or damaged bag raises ``bagio.BagError`` (its message names the file);
    with ``recover=True`` the readable part is analysed, and what was skipped is in
    ``Budget.bag_problems`` and the notes."""
    from lvnav_fusion.analysis.reference_system import (
        ReferenceSystemError,
        land_vehicle_problem,
    )
    from lvnav_sim.bagio import BagReader
    from lvnav_sim.config import Config, ConfigError

    with BagReader(path, recover=recover) as bag:
        text = bag.config_text()
        problems = list(bag.problems)
    if text is None:
        raise BudgetError(f'bag {path} holds no /lvnav/config; it cannot be analysed')
    try:
        cfg = Config.from_yaml(text)
        if overrides:
            cfg = cfg.replace(**overrides)
        drive = drive_from_bag(path, cfg, recover=recover, problems=problems)
        problem, units, factors, notes = land_vehicle_problem(cfg, drive=drive)
    except (ConfigError, ReferenceSystemError) as exc:
        raise BudgetError(str(exc)) from None
    notes = [*notes, *(f'damaged bag read with recover, skipped: {p}' for p in problems)]
    system = AnalysisSystem(problem=problem, units=units, display_factors=factors,
                            notes=notes, description=f'recorded drive {path}')
    from pathlib import Path

    return Budget(preset=f'bag:{Path(path).name}', system=system,
                  result=_ordered(run(problem)), bag_problems=tuple(problems))
