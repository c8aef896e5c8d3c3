"""``ros2 run lvnav_fusion ekf_node``: the navigation EKF on ROS topics (node ``ekf_node``).

A thin shell around :class:`lvnav_fusion.estimator.fusion.FusionCore`: raw (serialized)
subscriptions on the inputs the configuration selects (``ros.inputs.topic_inputs``: one
subscription per topic, feeding every input configured on it, e.g. an Imu's angular
velocity -> gyro and orientation -> compass; the simulator's raw topics by default, or
standard ``sensor_msgs/Imu``,
``nav_msgs/Odometry`` and any ``sensor_msgs/NavSatFix``), decoded by
:mod:`lvnav_fusion.ros.adapters` (the same code ``lvnav fuse`` runs over bags), applied
at their header stamps; after every input the estimate is published:

- ``/lvnav/fusion/odometry`` (``nav_msgs/Odometry``, ``map`` -> ``base_link``; the
  continuous ``odom`` pose with ``world_frame:=odom``),
- ``/tf`` (``tf2_msgs/TFMessage``, REP-105): ``map -> odom`` and ``odom -> base_link``
  at the estimate's stamp (:mod:`lvnav_fusion.ros.tf`: odom is dead reckoning that never
  jumps, map -> odom takes the corrections),
- ``/lvnav/fusion/fix`` (``sensor_msgs/NavSatFix``, as navsat_transform's
  ``gps/filtered``): the fused position in WGS-84 with its covariance, after every input
  but the gyro's,
- ``/lvnav/fusion/sensor_errors`` (``diagnostic_msgs/DiagnosticArray``; after every
  input but the gyro's: the error estimates change at measurement updates),
- ``/diagnostics`` at 1 Hz (node clock): accepted/rejected counts per input and reason,
  ``flags`` (the reasons rejected since the last one), last innovation test ratio,
  filter health (``replayed``: filter steps redone for late records), callback latency
  (p50/p99 over the last 1000 inputs, from entering the callback to the odometry
  published), ``gc_collections`` (Python's, by generation). While estimates flow it is
  sent right after the next one (the idle time before the next input, not inside it).

Mounts from ``/tf_static`` (``tf2_msgs/TFMessage``, reliable, transient local, as tf2's
static broadcaster publishes): an Imu input whose message's ``header.frame_id`` is below
``base_link_frame`` in the static tree takes that rotation (the chain composed,
:class:`lvnav_fusion.ros.mounting.StaticMounts`) instead of its ``mount_*_deg``
parameters; the parameters are the fallback (no /tf_static, another frame, messages
before the transform arrived). Which one is used is logged once per input and frame. A
bad static transform (NaN, a quaternion not of unit norm, an empty frame) is refused,
counted under input ``tf_static`` on ``/diagnostics`` and logged; ``use_tf_static``
(true) turns the subscription off.

Works on sim time (``use_sim_time:=true``, ``/clock``) and wall time alike: the filter
uses only header stamps; the node clock serves the future-stamp check and the
diagnostics timer. A bad input (NaN, bad covariance, NO_FIX, impossible lat/lon, a gyro
beyond full scale, a map pose in another frame, an odometer count going backwards, a
stale, future or duplicate stamp, a burst, ...) is rejected, counted and logged (the
first 5 of each reason, then every 100th, once the callback's estimate is out); the node
keeps running and never resets on one bad stamp. Every limit and reason:
docs/input_limits.md. The checks that need no other record (``FusionCore.screen``:
future stamps, values, physical limits) run on arrival, so such a message is counted at
once and never waits in the merge.

Input ordering (:class:`lvnav_fusion.ros.input_merge.InputMerge`): each topic arrives in
stamp order, but the executor takes one message per ready topic in turn, so under load a
10 Hz gyro backlog falls seconds behind a 2 Hz fix stream. The node therefore merges its
inputs in stamp order before the filter: a decoded input waits until no input kind can
still deliver an earlier stamp (topics are FIFO, so kind ``k`` cannot before its next
expected stamp, its last stamp plus 98 % of its measured period; a kind heard once has
no period yet and holds nothing back). Without a backlog nothing waits (the next fix is
a period away); with one, the inputs are applied in stamp order. A kind silent for more
than ``input_merge_max_wait_s`` (sim) seconds (a GPS outage) stops holding the others
back, and the inputs are flushed after ``input_flush_idle_s`` wall seconds without input.
What is still late goes to the filter's own reorder window (``filter.reorder_window_s``).
An input with ``fusion.<input>.max_lag_s`` (the map-matched pose, computed from this
node's own output) waits in the merge but holds nothing back, and is fused at its stamp
up to that long late (the core rewinds and replays).
The node spins rclpy's ``EventsExecutor`` where rclpy has it (``node_runner.run_node``),
loads the compiled filter kernels before it subscribes, publishes the odometry first,
and runs Python's garbage collection after an estimate is out, not inside a callback
(``ros.pacing``).

Parameters: every configuration key by its dotted name, ``preset``, ``config_file``
(as ``sim_node``), ``input_reliability`` (``reliable`` | ``best_effort``, default
``reliable``), ``input_merge_max_wait_s`` (default 2.0, [0.01, 3600]) and
``input_flush_idle_s`` (default 0.5, [0.01, 60]); the TF and fix outputs, with
robot_localization's names: ``publish_tf`` (true), ``map_frame`` (``map``),
``odom_frame`` (``odom``), ``base_link_frame`` (``base_link``), ``world_frame`` (the
frame of the odometry's pose: ``map_frame`` (default) or ``odom_frame``) and
``publish_filtered_gps`` (true); out of range: one line, exit 2. Every parameter,
commented: ``config/ekf.yaml`` (``--ros-args --params-file``).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lvnav_fusion import sensors
from lvnav_fusion.errors import InputRejectedError
from lvnav_fusion.estimator.fusion import FusionCore
from lvnav_fusion.ros.adapters import (
    DIAGNOSTICS_TOPIC,
    ODOMETRY_TOPIC,
    SENSOR_ERRORS_TOPIC,
    deserialize,
    finite_estimate,
    odometry_cdr,
    sensor_errors_cdr,
    to_measurement,
    warm_up,
)
from lvnav_fusion.ros.input_merge import NODE_RANGES, InputMerge, node_parameter
from lvnav_fusion.ros.inputs import topic_inputs
from lvnav_fusion.ros.mounting import TF_STATIC_INPUT, TfStaticMounts, transforms_of
from lvnav_fusion.ros.node_diagnostics import NodeDiagnostics
from lvnav_fusion.ros.pacing import IdleGc, warm_up_filter
from lvnav_fusion.ros.tf import (
    FIX_TOPIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    FusionFrames,
    TfSettings,
    datum_of,
    has_absolute_position,
    tf_message_class,
    tf_qos,
    tf_static_qos,
)
from lvnav_sim.config import ConfigError
from lvnav_sim.ros.node_params import config_from_parameters, parameter_values
from lvnav_sim.ros.node_runner import run_node

__all__ = ['NODE_RANGES', 'EkfNode', 'main']

_KIND_OF = {name: spec.kind for name, spec in sensors.INPUTS.items()}  # input -> kind


def _msg_class(msgtype: str) -> Any:
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


class EkfNode(Node):
    """Subscribes to the configured inputs, publishes the estimate (module docstring)."""

    def __init__(self, pace_gc: bool = False) -> None:
        """``pace_gc``: Python's garbage collection between messages from the end of
        the set-up on (``ros.pacing.IdleGc``; process-wide, so ``main`` asks for it)."""
        super().__init__('ekf_node', allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        overrides = parameter_values(self)
        self.frames = FusionFrames(TfSettings.pop_from(overrides))
        reliability = str(overrides.pop('input_reliability', 'reliable'))
        use_tf_static = overrides.pop('use_tf_static', True)
        if not isinstance(use_tf_static, bool):
            raise ConfigError(f'use_tf_static: expected true or false, got {use_tf_static!r}')
        self.merge = InputMerge(node_parameter(overrides, 'input_merge_max_wait_s'),
                                node_parameter(overrides, 'input_flush_idle_s'))
        if reliability not in ('reliable', 'best_effort'):
            raise ConfigError(f'input_reliability: {reliability!r} is not reliable or '
                              'best_effort')
        self.cfg, _ = config_from_parameters(overrides)
        self.core = FusionCore(self.cfg, keep_innovations=False)
        self.datum: tuple[float, float, float] | None = None
        self.rejections: dict[tuple[str, str], int] = {}
        self.pending_warnings: list[str] = []   # said after the estimate (~2 ms a line)
        self.diagnostics = NodeDiagnostics()
        self.resets_seen = 0
        self.published = 0                      # estimates published
        self.idle_gc = IdleGc()
        self._clock = self.get_clock()
        self._sim_time = self._clock.ros_time_is_active       # (_now_s)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=(ReliabilityPolicy.RELIABLE if reliability == 'reliable'
                                      else ReliabilityPolicy.BEST_EFFORT),
                         durability=DurabilityPolicy.VOLATILE)
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry

        # as deep as the inputs: a subscriber (mapmatch_node) that stalls through a burst
        # of estimates (25 a data second) must not lose them from the writer's history
        self.odom_pub = self.create_publisher(Odometry, ODOMETRY_TOPIC, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.errors_pub = self.create_publisher(DiagnosticArray, SENSOR_ERRORS_TOPIC, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.tf_pub = self.fix_pub = None
        if self.frames.settings.publish_tf:
            self.tf_pub = self.create_publisher(tf_message_class(), TF_TOPIC, tf_qos())
        if self.frames.settings.publish_filtered_gps:
            from sensor_msgs.msg import NavSatFix

            self.fix_pub = self.create_publisher(NavSatFix, FIX_TOPIC, 10)
        self.subs = []
        self.mounts = TfStaticMounts(self.frames.settings.base_link_frame)
        if use_tf_static:
            self.subs.append(self.create_subscription(
                tf_message_class('use_tf_static'), TF_STATIC_TOPIC, self._on_tf_static,
                tf_static_qos()))
        inputs = topic_inputs(self.cfg)
        warm_up([msgtype for msgtype, _ in inputs.values()])
        warm_up_filter(self.core.model)
        if pace_gc:      # before subscribing: its full collection would queue inputs
            self.idle_gc.start()
        for topic, (msgtype, names) in inputs.items():
            self.subs.append(self.create_subscription(
                _msg_class(msgtype), topic, self._callback(names, msgtype), qos, raw=True))
            self.get_logger().info(f'input {", ".join(names)}: {topic} ({msgtype})')
        self.diagnostics_due = False       # the timer fired while estimates flow
        self.last_publish_wall_s = -math.inf
        self.timer = self.create_timer(1.0, self._diagnostics_timer)
        self.flush_timer = self.create_timer(0.1, self._flush_if_idle)

    # -- inputs ---------------------------------------------------------------------------
    def _callback(self, names: tuple[str, ...], msgtype: str):
        def handle(data: bytes) -> None:
            self._handle(names, msgtype, data)
        return handle

    def _now_s(self) -> float:
        """The node clock (s): sim time when active, else the system time rcl's ROS
        clock reads (``time.time_ns``, without building an rclpy ``Time``: ~9 us).
        Whether sim time is active is read at start and at each diagnostics timer
        (rclpy's ``ros_time_is_active`` takes the clock's lock: ~15 us in a callback after
        20 ms of idle); for at most that second after ``use_sim_time`` is switched on at
        run time the future-stamp check uses the system time, which only lets more in."""
        if self._sim_time:
            return self._clock.now().nanoseconds * 1e-9
        return time.time_ns() * 1e-9

    def _handle(self, names: tuple[str, ...], msgtype: str, data: bytes) -> None:
        """One message of a topic, for each input it feeds; then the garbage
        collection that is due (``IdleGc``: after the estimate is out)."""
        start = time.perf_counter()
        published = self.published
        self.merge.heard(time.monotonic())
        try:
            msg = deserialize(data, msgtype)
        except Exception as exc:  # a message that does not even decode
            for kind in names:
                name = _KIND_OF.get(kind, kind)
                self._count_rejection(name, 'undecodable', f'{name}: {exc}')
        else:
            for kind in names:
                self._handle_input(kind, msg, start)
        if self.published != published:
            self.last_publish_wall_s = time.monotonic()
            if self.diagnostics_due:
                self._publish_diagnostics()
        self._say_warnings()
        self.idle_gc.after_message(self.published != published)

    def _handle_input(self, kind: str, msg: Any, start: float) -> None:
        name = _KIND_OF.get(kind, kind)
        try:
            if kind == 'gps' and self.datum is None and self.cfg['fusion.datum'] == 'first_fix':
                self._maybe_set_datum(msg)
            meas = to_measurement(kind, msg, self._cfg_for(kind, msg), self.datum)
        except InputRejectedError as exc:
            self._count_rejection(name, exc.reason, str(exc))
            return
        except Exception as exc:  # a message without the fields the input reads
            self._count_rejection(name, 'undecodable', f'{name}: {exc}')
            return
        now = self._now_s()
        reason = self.core.screen(meas, now if now > 0 else None)
        if reason:       # future stamps, limits, ...: counted now, never queued
            self._count_rejection(name, reason, f'{name} at {meas.stamp:.3f} s: {reason}')
            return
        if self._ahead(meas.stamp):     # far ahead of the data clock: the core decides
            self._apply_now(name, meas, now, start)     # now (future, or a jump confirmed)
            return
        self.merge.add(name, meas.stamp, (name, meas, start),
                       holds=meas.kind not in self.core.lag_s,   # lagging: holds nothing
                       exogenous=sensors.KINDS[meas.kind].exogenous)
        self._drain(self.merge.horizon(), now)

    # -- mounts from /tf_static --------------------------------------------------------------
    def _on_tf_static(self, msg: Any) -> None:
        """Store the static transforms; refuse (count, log) the bad ones."""
        stored, refused = self.mounts.add(transforms_of(msg))
        for reason, text in refused:
            self._count_rejection(TF_STATIC_INPUT, reason, text)
        if stored:
            self.get_logger().info(f'tf_static: stored {", ".join(stored)}')
        self._say_warnings()

    def _cfg_for(self, kind: str, msg: Any) -> Any:
        """The configuration an input reads (``TfStaticMounts.config_for``: the mount
        from /tf_static over the ``mount_*_deg`` parameters, said once)."""
        spec = sensors.INPUTS.get(kind)
        cfg, note = self.mounts.config_for(spec, str(msg.header.frame_id), self.cfg)
        if note:
            self.get_logger().info(note)
        return cfg

    def _ahead(self, stamp: float) -> bool:
        """Far ahead of the data clock: of the filter's newest stamp and of every stamp
        waiting in the merge (``fusion.reset_jump_s``)."""
        return (self.core.ahead(stamp)
                and self.merge.beyond_waiting(stamp, self.core.reset_jump_s))

    def _flush_if_idle(self) -> None:
        if self.merge.idle(time.monotonic()):
            self._drain(math.inf, self._now_s())
            self._say_warnings()

    def _drain(self, horizon: float, now: float) -> None:
        """Apply the waiting inputs with stamps <= ``horizon`` in stamp order, then publish
        (``now``: the node clock, s, for the future-stamp check)."""
        last_start = None
        update = False
        for name, meas, start in self.merge.release(horizon):
            self._apply(name, meas, now)
            last_start = start if last_start is None else max(last_start, start)
            update = update or meas.kind != 'gyro'
        if last_start is not None:
            self._publish_estimate(last_start, update)

    def _apply_now(self, name: str, meas: Any, now: float, start: float) -> None:
        """Push past the merge; publish if the estimate moved (a confirmed jump)."""
        before = self.core.estimate()
        self._apply(name, meas, now)
        after = self.core.estimate()
        if after is not None and (before is None or after.stamp != before.stamp):
            self._publish_estimate(start, True)

    def _apply(self, name: str, meas: Any, now: float) -> None:
        result = self.core.push(meas, now=now if now > 0 else None, screened=True)
        if not result.accepted and result.reason not in ('waiting_for_heading',):
            self._log_rejection(name, result.reason, f'{name} at {meas.stamp:.3f} s: '
                                f'{result.reason}')
        if self.core.resets != self.resets_seen:     # the source restarted: merge afresh
            self.resets_seen = self.core.resets
            self.merge.restart()
            self.frames.odom.restart_clock()

    def _publish_estimate(self, arrival: float, update: bool) -> None:
        """Publish the estimate; latency is counted from the last input's arrival. A
        state with a NaN or inf anywhere resets the filter and publishes nothing more:
        the odometry in ``map`` goes out first when the values it carries are finite,
        the whole state is checked before anything else (TF, the odom pose)."""
        est = self.core.estimate(copy=False)     # read here only, then dropped
        if est is None:
            return
        t_ns = round(est.stamp * 1e9)
        frames = self.frames
        base_frame = frames.settings.base_link_frame
        if frames.filter_frame(est):        # the filter's own pose: out first, then TF
            odometry = odometry_cdr(est, t_ns, frames.settings.map_frame, base_frame)
            if odometry is not None:
                self.odom_pub.publish(odometry)
            if odometry is None or not finite_estimate(est):
                self._reset_not_finite()
                return
            map_base, odom_base = frames.advance(est)
        else:                               # the odom pose
            if not finite_estimate(est):
                self._reset_not_finite()
                return
            map_base, odom_base = frames.advance(est)
            frame, odom_est = frames.odometry_estimate(est, map_base, odom_base)
            odometry = odometry_cdr(odom_est, t_ns, frame, base_frame)
            if odometry is None:             # (finite, but the odom pose overflowed)
                self._reset_not_finite()
                return
            self.odom_pub.publish(odometry)
        absolute = has_absolute_position(est)
        if self.tf_pub is not None:
            self.tf_pub.publish(frames.tf_cdr(map_base, odom_base, t_ns, absolute))
        self.diagnostics.latency(time.perf_counter() - arrival)
        self.published += 1
        if update:          # the error estimates and the fused fix change at updates
            self.errors_pub.publish(sensor_errors_cdr(est, t_ns))
            if self.fix_pub is not None and absolute:
                self.fix_pub.publish(frames.fix_cdr(est, datum_of(self.cfg, self.datum), t_ns))

    def _reset_not_finite(self) -> None:
        self.get_logger().error('filter state is not finite: resetting')
        self.core.reset()

    def _maybe_set_datum(self, msg: Any) -> None:
        lat, lon = float(msg.latitude), float(msg.longitude)
        if (int(msg.status.status) >= 0 and np.isfinite(lat) and np.isfinite(lon)
                and abs(lat) <= 90 and abs(lon) <= 180):
            alt = float(msg.altitude) if np.isfinite(msg.altitude) else 0.0
            self.datum = (lat, lon, alt)
            self.get_logger().info(f'datum at the first fix: {lat:.7f}, {lon:.7f}, {alt:.1f}')

    def _count_rejection(self, name: str, reason: str, text: str) -> None:
        self.core.reject(name, reason)
        self._log_rejection(name, reason, text)

    def _log_rejection(self, name: str, reason: str, text: str) -> None:
        n = self.rejections.get((name, reason), 0) + 1
        self.rejections[(name, reason)] = n
        if n <= 5 or n % 100 == 0:        # said at the end of the callback
            self.pending_warnings.append(f'rejected ({n} so far): {text}')

    def _say_warnings(self) -> None:
        """Log the rejections of this callback, now that its estimate is out (rclpy's
        logger takes ~2 ms a line here: it looks up the caller's source line)."""
        for text in self.pending_warnings:
            self.get_logger().warning(text)
        self.pending_warnings.clear()

    # -- diagnostics ------------------------------------------------------------------------
    def _diagnostics_timer(self) -> None:
        """Publish now, or (estimates flowing, nothing due yet) after the next one."""
        self._sim_time = self._clock.ros_time_is_active
        if self.diagnostics_due or time.monotonic() - self.last_publish_wall_s > 0.25:
            self._publish_diagnostics()
        else:
            self.diagnostics_due = True

    def _publish_diagnostics(self) -> None:
        self.diagnostics_due = False
        extra = {'gc_collections': ','.join(map(str, self.idle_gc.collections))}
        t_ns = max(self.get_clock().now().nanoseconds, 0)
        self.diag_pub.publish(self.diagnostics.cdr(self.core, t_ns, extra))


def main(args: list[str] | None = None) -> int:
    """Run the node; exit status 0 on SIGINT/SIGTERM, 2 on a bad configuration."""
    return run_node(lambda: EkfNode(pace_gc=True), 'ekf_node', args, config_errors=(ConfigError,),
                    events_executor=True)


if __name__ == '__main__':
    sys.exit(main())
