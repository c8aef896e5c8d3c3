"""``ros2 run lvnav_sim sim_node``: simulated sensors and truth on ROS topics (``sim_node``).

A thin shell around :mod:`lvnav_sim.simulation`: the run is computed ahead in pieces of
``chunk_s`` sim seconds, encoded by :mod:`lvnav_sim.ros.adapters` (the same bytes
``lvnav simulate`` writes into bags) and published as serialized messages when the sim
clock reaches their stamps. Sim time advances at ``run.real_time_factor`` sim seconds
per wall second; ``/clock`` is published (100 Hz wall) *before* the messages it
covers, so no message ever carries a stamp later than the last ``/clock``. If the
publishers cannot keep up (a very large factor), the clock waits for them.

Parameters
- every configuration key, by its dotted name (``gps.mode``, ``run.duration_s``, ...;
  ``lvnav_sim/config/schema.yaml``); windows (``gps.outages``) as a YAML string
  (``"[[1300, 1500]]"``) or a flat double array ``[start, end, start, end, ...]``;
- ``preset`` (default ``''``: the schema defaults, the thesis baseline with SA on) and
  ``config_file`` (a YAML system description over the preset);
- ``seed`` (default -1: keep ``run.seed``);
- ``wait_for_subscribers`` (default 0): before sim time starts, wait until every sensor
  topic has at least this many matched subscribers (then 0.5 s more for the other side of
  the DDS match), at most ``wait_timeout_s`` (default 15 s) wall seconds, so that
  recorders and filters started first miss nothing;
- ``wait_for_topics`` (string array, default ``[]``: every topic the run publishes): the
  topics that wait, e.g. a filter's inputs only (``ekf_node`` takes neither the truth
  nor ``/lvnav/gyro/imu``); a name that is none of sim_node's topics is a configuration
  error.
An unknown key or a bad value is reported (naming the key and the allowed range) and
the process exits with status 2 before publishing anything.

Topics: docs/contracts.md (``/lvnav/config`` transient-local; sensor topics reliable,
keep-last 1000), ``/clock``, ``/diagnostics`` (1 Hz: sim time, achieved factor, messages
per topic). At the end of ``run.duration_s`` the node publishes a last diagnostic and
exits with status 0; SIGINT/SIGTERM stop it earlier (status 0).
"""

from __future__ import annotations

import sys
import time
from collections import deque

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from lvnav_sim.config import ConfigError
from lvnav_sim.ros.adapters import TOPICS, encode_chunk, encode_clock, merge_time_order
from lvnav_sim.ros.node_params import config_from_parameters, parameter_values
from lvnav_sim.ros.node_runner import run_node
from lvnav_sim.simulation import Simulator
from lvnav_sim.trajectories import TrajectoryError

CHUNK_S = 30.0
__all__ = ['SimNode', 'main']
TICK_S = 0.01
MAX_PER_TICK = 5000
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


def _ros_value(value):
    if isinstance(value, tuple):  # windows
        return yaml.safe_dump([list(w) for w in value], default_flow_style=True).strip()
    return value


class SimNode(Node):
    """Publishes the simulated run (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('sim_node', allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        overrides = parameter_values(self)
        self.cfg, given = config_from_parameters(overrides)
        for key, value in self.cfg.items():  # show the resolved configuration
            if key not in overrides:
                self.declare_parameter(key, _ros_value(value))
        for name, default in (('preset', ''), ('config_file', ''), ('seed', -1),
                              ('wait_for_subscribers', 0), ('wait_timeout_s', 15.0)):
            if name not in overrides:
                self.declare_parameter(name, default)
        if 'wait_for_topics' not in overrides:
            self.declare_parameter('wait_for_topics', Parameter.Type.STRING_ARRAY)
        self.sim = Simulator(self.cfg)
        self.rtf = float(self.cfg['run.real_time_factor'])
        self.duration_ns = round(float(self.cfg['run.duration_s']) * 1e9)
        from rosgraph_msgs.msg import Clock

        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.config_pub = self.create_publisher(String, '/lvnav/config', LATCHED_QOS)
        self.config_pub.publish(String(data=self.cfg.to_yaml()))
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.pubs = {}
        self.counts: dict[str, int] = {}
        self.pending: deque = deque()
        self._fill()
        self.wall0: float | None = None  # sim time 0 is the first timer tick
        self.wait_for = int(self.get_parameter('wait_for_subscribers').value)
        self.waiting = self._waiting_publishers()
        self.wait_until = time.monotonic() + float(self.get_parameter('wait_timeout_s').value)
        self.matched_at: float | None = None
        self.clock_ns = -1
        self.finished = False
        self.create_timer(TICK_S, self._tick)
        self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(
            f'simulating {self.cfg["run.duration_s"]:g} s (preset {self.cfg.preset or "-"}, '
            f'seed {self.cfg["run.seed"]}) at {self.rtf:g}x real time; '
            f'overrides: {sorted(given) or "none"}')

    def _publisher(self, topic: str):
        pub = self.pubs.get(topic)
        if pub is None:
            pub = self.create_publisher(_msg_class(TOPICS[topic][0]), topic, SENSOR_QOS)
            self.pubs[topic] = pub
            self.counts[topic] = 0
        return pub

    def _fill(self) -> None:
        """Simulate the next piece when the buffer runs low."""
        while not self.sim.done and len(self.pending) < MAX_PER_TICK:
            chunk = self.sim.advance(self.sim.time_s + CHUNK_S)
            streams = encode_chunk(chunk, self.sim)
            for s in streams:
                self._publisher(s.topic)
            self.pending.extend(merge_time_order(streams))

    def _tick(self) -> None:
        if self.finished:
            return
        if self.wall0 is None:
            if not self._subscribers_ready():
                return
            self.wall0 = time.monotonic()
        target = min(round((time.monotonic() - self.wall0) * self.rtf * 1e9), self.duration_ns)
        batch = []
        while self.pending and self.pending[0][0] <= target and len(batch) < MAX_PER_TICK:
            batch.append(self.pending.popleft())
            if not self.pending:
                self._fill()
        behind = bool(self.pending) and self.pending[0][0] <= target
        clock = batch[-1][0] if behind else target
        if clock > self.clock_ns:
            self.clock_pub.publish(encode_clock([clock])[0])
            self.clock_ns = clock
        for _, topic, data in batch:
            self.pubs[topic].publish(data)
            self.counts[topic] += 1
        self._fill()
        if not self.pending and self.sim.done and self.clock_ns >= self.duration_ns:
            self.finished = True
            self._diagnostics()
            self.get_logger().info(f'run complete: {sum(self.counts.values())} messages')

    def _waiting_publishers(self) -> dict:
        """The publishers ``wait_for_subscribers`` waits on (``wait_for_topics``)."""
        # declared with a type and no value when not given: get_parameter would raise
        topics = self.get_parameter_or('wait_for_topics', None).value or ()
        if isinstance(topics, str) or not all(isinstance(t, str) for t in topics):
            raise ConfigError(f'wait_for_topics: a list of topic names, got {topics!r}')
        unknown = sorted(set(topics) - set(TOPICS))
        if unknown:
            raise ConfigError(f'wait_for_topics: sim_node publishes no {", ".join(unknown)} '
                              f'(its topics: {", ".join(sorted(TOPICS))})')
        return {t: self._publisher(t) for t in topics} or self.pubs

    def _subscribers_ready(self) -> bool:
        """True once every waiting topic has ``wait_for_subscribers`` matched subscribers
        (plus a 0.5 s settle), or when the wait times out (logged)."""
        if self.wait_for <= 0:
            return True
        now = time.monotonic()
        if now > self.wait_until:
            short = sorted(t for t, p in self.waiting.items()
                           if p.get_subscription_count() < self.wait_for)
            self.get_logger().warning(f'starting without {self.wait_for} subscriber(s) on '
                                      f'{", ".join(short)}')
            self.wait_for = 0
            return True
        if all(p.get_subscription_count() >= self.wait_for for p in self.waiting.values()):
            if self.matched_at is None:
                self.matched_at = now
            return now - self.matched_at >= 0.5
        self.matched_at = None
        return False

    def _diagnostics(self) -> None:
        wall = 0.0 if self.wall0 is None else time.monotonic() - self.wall0
        sim_s = max(self.clock_ns, 0) * 1e-9
        values = [KeyValue(key='sim_time_s', value=f'{sim_s:.3f}'),
                  KeyValue(key='real_time_factor_target', value=f'{self.rtf:g}'),
                  KeyValue(key='real_time_factor_achieved',
                           value=f'{sim_s / wall:.2f}' if wall > 0 else '0'),
                  KeyValue(key='backlog_messages', value=str(len(self.pending))),
                  KeyValue(key='finished', value=str(self.finished).lower())]
        values += [KeyValue(key=f'published {t}', value=str(n))
                   for t, n in sorted(self.counts.items())]
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='sim_node',
                                  message='run complete' if self.finished else 'publishing',
                                  hardware_id='lvnav_sim', values=values)
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec = int(sim_s)
        msg.header.stamp.nanosec = int(max(self.clock_ns, 0) % 1_000_000_000)
        self.diag_pub.publish(msg)


def _run_to_end(node: SimNode) -> None:
    """Spin until the run is published, then let the last messages leave."""
    while rclpy.ok() and not node.finished:
        rclpy.spin_once(node, timeout_sec=0.1)
    if node.finished:
        end = time.monotonic() + 0.5
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)


def main(args=None) -> int:
    """Run the node; exit status 0 at the end of the run or on SIGINT/SIGTERM, 2 on a bad
    configuration."""
    return run_node(SimNode, 'sim_node', args, config_errors=(ConfigError, TrajectoryError),
                    run=_run_to_end)

if __name__ == '__main__':
    sys.exit(main())

