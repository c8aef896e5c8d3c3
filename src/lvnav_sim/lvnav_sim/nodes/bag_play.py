"""``ros2 run lvnav_sim bag_play BAG``: replay a rosbag2 MCAP bag (node ``bag_play``).

The options of ``ros2 bag play`` that an lvnav user needs::

    bag_play BAG [-r RATE] [--topics T ...] [--remap FROM:=TO ...] [--start-offset S]
             [--playback-duration S] [-l] [--clock [HZ]] [--recover]
             [--wait-for-subscribers [S]] [--ros-args -p rate:=10.0 ...]

Messages go out on their topics, as the raw CDR stored in the bag, with the bag's time
differences divided by ``rate``. Publishers use the QoS recorded in the bag (reliable
unless every recorded publisher was best-effort; transient-local when they were, so the
latched ``/lvnav/config`` reaches late subscribers). ``--clock`` publishes
``/clock`` (the bag time being played) at HZ (default 40) and before every message, so
nodes with ``use_sim_time:=true`` follow the bag. With ``--start-offset``, the last
message before the offset of each transient-local topic is still published first.

Topics whose message type is not installed cannot be published (rclpy needs the type
support even for raw bytes): they are skipped and named in the log, with the reason;
so are damaged parts of the bag with ``--recover``. Without ``--recover``, a truncated or
corrupt bag stops the node with exit code 1 and an error naming the file and offset.

The same options exist as ROS parameters (``bag``, ``rate``, ``topics``, ``remap``,
``start_offset``, ``playback_duration``, ``loop``, ``clock_hz``, ``recover``,
``wait_for_subscribers``); a parameter given with ``-p`` wins over the command line.
Started without a bag, the node waits idle (``-p bag:=PATH`` can still be given).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosReliability
from rosgraph_msgs.msg import Clock

from lvnav_sim import bagio
from lvnav_sim.cli import Parser, positive, seconds
from lvnav_sim.nodes.bag_record import message_class, split_ros_args
from lvnav_sim.ros.node_runner import run_node

PUBLISHER_DEPTH = 1000
DEFAULT_CLOCK_HZ = 40.0
MAX_SLEEP_S = 0.05
SETTLE_S = 0.5  # after --wait-for-subscribers saw every subscriber (see there)
#: How long the player waits at the end for reliable subscribers to acknowledge (s): a
#: burst (a bag of 6,074 messages within 2 us) to a subscriber slowed by a loaded machine
#: was still unacknowledged after 5 s, and 30 % of four topics never arrived.
ACK_WAIT_S = 30.0


# --- pure helpers (no ROS graph) --------------------------------------------------------

def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``['/a:=/b']`` -> ``{'/a': '/b'}``; ValueError on a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise ValueError(f'remap {item!r} is not of the form FROM:=TO')
        out[src] = dst
    return out


def publisher_qos(recorded: Sequence[Qos]) -> QoSProfile:
    """The replay QoS for a topic recorded with these offered QoS profiles."""
    best_effort = bool(recorded) and all(
        q.reliability == QosReliability.BEST_EFFORT for q in recorded)
    latched = bool(recorded) and all(
        q.durability == QosDurability.TRANSIENT_LOCAL for q in recorded)
    depth = max([q.depth for q in recorded] + [1]) if latched else PUBLISHER_DEPTH
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class Window:
    """The part of the bag to play, in bag time (int ns)."""

    start_ns: int   # playback starts here (bag start + start offset)
    stop_ns: int    # exclusive


def play_window(bag_start_ns: int, bag_end_ns: int, start_offset_s: float,
                duration_s: float | None) -> Window:
    """Window of ``--start-offset`` and ``--playback-duration`` (seconds, >= 0)."""
    if start_offset_s < 0:
        raise ValueError(f'start offset must be >= 0 s, got {start_offset_s}')
    start = bag_start_ns + round(start_offset_s * 1e9)
    stop = bag_end_ns + 1
    if duration_s is not None and duration_s > 0:
        stop = min(stop, start + round(duration_s * 1e9))
    return Window(start, stop)


def wall_offset_s(t_ns: int, window_start_ns: int, rate: float) -> float:
    """Seconds after playback start at which a message of bag time ``t_ns`` is due."""
    return (t_ns - window_start_ns) / 1e9 / rate


# --- the node ---------------------------------------------------------------------------

def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """The command line, ROS arguments removed."""
    p = Parser(prog='bag_play', description=__doc__.split('\n\n')[0])
    p.add_argument('bag', nargs='?', default='',
                   help='bag directory, .mcap file or ROS 1 .bag file')
    p.add_argument('-r', '--rate', type=positive, default=1.0, help='playback rate (default 1)')
    p.add_argument('--topics', nargs='+', default=[], help='play only these topics')
    p.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                   help='publish topic FROM as TO')
    p.add_argument('--start-offset', type=seconds, default=0.0, metavar='S',
                   help='start S seconds after the first message')
    p.add_argument('--playback-duration', type=seconds, default=0.0, metavar='S',
                   help='play S seconds of the bag (0: to the end)')
    p.add_argument('-l', '--loop', action='store_true', help='play again and again')
    p.add_argument('--clock', nargs='?', type=positive, const=DEFAULT_CLOCK_HZ, default=0.0,
                   metavar='HZ', help=f'publish /clock at HZ (default {DEFAULT_CLOCK_HZ:g})')
    p.add_argument('--recover', action='store_true',
                   help='play the readable part of a truncated or corrupt bag')
    p.add_argument('--wait-for-subscribers', nargs='?', type=seconds, const=30.0, default=0.0,
                   metavar='S', help='before playing, wait up to S s (default 30) until '
                   'every publisher has a subscriber')
    return p.parse_args(list(argv))


class BagPlay(Node):
    """Publish a bag's messages with their original timing scaled by ``rate``."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__('bag_play')
        p = self._declare_options(args)
        self.bag_path: str = p['bag']
        self.rate: float = p['rate']
        if not self.rate > 0:
            raise ValueError(f'rate must be > 0, got {self.rate}')
        self.topics: list[str] = [t for t in p['topics'] if t]
        self.remaps = parse_remaps([r for r in p['remap'] if r])
        self.start_offset_s: float = p['start_offset']
        self.duration_s: float = p['playback_duration']
        self.loop: bool = p['loop']
        self.clock_hz: float = p['clock_hz']
        self.recover: bool = p['recover']
        self.wait_s: float = p['wait_for_subscribers']
        self.pubs: dict[str, object] = {}
        self.skipped: dict[str, str] = {}
        self.published: dict[str, int] = {}
        self.clock_pub = (self.create_publisher(Clock, '/clock', 10)
                          if self.clock_hz > 0 else None)
        self.reader: bagio.BagReader | None = None
        self._problems_logged = 0
        self._last_clock_ns = 0
        self.spinner = SingleThreadedExecutor(context=self.context)
        self.spinner.add_node(self)

    def _declare_options(self, args: argparse.Namespace) -> dict:
        defaults = {
            'bag': args.bag, 'rate': float(args.rate), 'topics': list(args.topics) or [''],
            'remap': list(args.remap) or [''], 'start_offset': float(args.start_offset),
            'playback_duration': float(args.playback_duration), 'loop': bool(args.loop),
            'clock_hz': float(args.clock), 'recover': bool(args.recover),
            'wait_for_subscribers': float(args.wait_for_subscribers),
        }
        return {name: self.declare_parameter(name, value).value
                for name, value in defaults.items()}

    # set-up
    def open_bag(self) -> bool:
        """Open the bag and make the publishers; False if there is nothing to play."""
        self.reader = bagio.BagReader(self.bag_path, recover=self.recover).open()
        log = self.get_logger()
        self._log_problems()
        for name, info in self.reader.topics.items():
            if self.topics and name not in self.topics:
                continue
            if name == '/clock' and self.clock_pub is not None:
                self._skip(name, 'the bag /clock is replaced by --clock')
                continue
            try:
                cls = message_class(info.msgtype)
            except (ImportError, AttributeError, bagio.BagTypeError):
                self._skip(name, f'message type {info.msgtype} is not installed')
                continue
            out = self.remaps.get(name, name)
            self.pubs[name] = self.create_publisher(cls, out, publisher_qos(info.qos))
            self.published[name] = 0
        missing = [t for t in self.topics if t not in self.reader.topics]
        for t in missing:
            log.warning(f'topic {t} is not in the bag')
        if not self.pubs:
            log.error(f'{self.bag_path}: no playable topic')
            return False
        n = sum(self.reader.topics[t].count for t in self.pubs)
        log.info(f'playing {self.bag_path}: {n} messages on {len(self.pubs)} topics at '
                 f'rate {self.rate:g}' + (' (loop)' if self.loop else ''))
        return True

    def _log_problems(self) -> None:
        """Log what the reader skipped of a damaged bag (``--recover``) since last time:
        found when opening (a truncation) or while reading (a corrupt chunk)."""
        assert self.reader is not None
        for problem in self.reader.problems[self._problems_logged:]:
            self.get_logger().warning(f'damaged bag, skipped: {problem}')
        self._problems_logged = len(self.reader.problems)

    def _skip(self, topic: str, why: str) -> None:
        self.skipped[topic] = why
        self.get_logger().warning(f'skipping {topic}: {why}')

    def wait_for_subscribers(self) -> None:
        """Wait (spinning) until every publisher is matched, at most ``wait_s`` seconds.

        Matching is two-sided and only our side is visible: a subscriber that has not
        yet matched our publisher drops what it receives. So after our side matched,
        wait SETTLE_S more (spinning) before the first message.
        """
        pubs = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub else [])
        deadline = time.monotonic() + self.wait_s
        while rclpy.ok(context=self.context) and time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in pubs):
                settle = time.monotonic() + SETTLE_S
                while rclpy.ok(context=self.context) and time.monotonic() < settle:
                    self.spinner.spin_once(timeout_sec=0.05)
                return
            self.spinner.spin_once(timeout_sec=0.05)
        self.get_logger().warning('starting although not every topic has a subscriber')

    # playback
    def play(self) -> None:
        """Play the window once, or forever with ``loop``."""
        assert self.reader is not None
        if self.reader.start_ns is None:
            self.get_logger().warning('the bag holds no message')
            return
        window = play_window(self.reader.start_ns, self.reader.end_ns or 0,
                             self.start_offset_s, self.duration_s or None)
        while rclpy.ok(context=self.context):
            self._play_once(window)
            self._log_problems()
            if not self.loop:
                break
        self.wait_for_acks()
        total = sum(self.published.values())
        self.get_logger().info(f'published {total} messages')

    def wait_for_acks(self, timeout_s: float = ACK_WAIT_S) -> None:
        """Before exiting, let reliable subscribers acknowledge what was published (at
        most ``timeout_s`` in all): what is not acknowledged when the process ends is
        lost, never re-sent."""
        deadline = time.monotonic() + timeout_s
        for topic, pub in self.pubs.items():
            left = max(deadline - time.monotonic(), 0.0)
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warning(f'{topic}: not every message was acknowledged')

    def _messages(self, window: Window) -> Iterator[bagio.BagMessage]:
        """The window's messages, preceded by the last latched message before it."""
        assert self.reader is not None
        latched = {t for t in self.pubs
                   if publisher_qos(self.reader.topics[t].qos).durability
                   == DurabilityPolicy.TRANSIENT_LOCAL}
        last: dict[str, bagio.BagMessage] = {}
        started = False
        for m in self.reader.messages(topics=list(self.pubs), stop_ns=window.stop_ns):
            if m.t_ns < window.start_ns:
                if m.topic in latched:
                    last[m.topic] = m
                continue
            if not started:
                started = True
                for held in last.values():
                    yield held._replace(t_ns=window.start_ns)
            yield m

    def _play_once(self, window: Window) -> None:
        t0 = time.monotonic()
        self._last_clock_ns = 0  # a new pass (loop) may start the clock again
        next_clock = 0.0
        period = 1.0 / self.clock_hz if self.clock_hz > 0 else 0.0
        for m in self._messages(window):
            due = wall_offset_s(m.t_ns, window.start_ns, self.rate)
            while True:  # sleep until due, publishing /clock and serving the executor
                if not rclpy.ok(context=self.context):
                    return
                now = time.monotonic() - t0
                if period and now >= next_clock:
                    self._publish_clock(window.start_ns + round(now * self.rate * 1e9))
                    next_clock = now + period
                if now >= due:
                    break
                self.spinner.spin_once(timeout_sec=0.0)
                wake = min(due, next_clock) if period else due
                time.sleep(min(max(wake - (time.monotonic() - t0), 0.0), MAX_SLEEP_S))
            if period:
                self._publish_clock(m.t_ns)
            self.pubs[m.topic].publish(bytes(m.data))
            self.published[m.topic] += 1

    def _publish_clock(self, t_ns: int) -> None:
        """Publish /clock, never going back within one pass over the bag."""
        t_ns = max(int(t_ns), self._last_clock_ns)
        self._last_clock_ns = t_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 10**9)
        self.clock_pub.publish(msg)


def _play(node: BagPlay) -> int:
    """Play the bag (idle without one); 1 if it cannot be opened."""
    if not node.bag_path:
        node.get_logger().info('no bag given (bag_play BAG, or -p bag:=PATH); idle')
        node.spinner.spin()
        return 0
    if not node.open_bag():
        return 1
    if node.wait_s > 0:
        node.wait_for_subscribers()
    node.play()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run lvnav_sim bag_play``."""
    argv = sys.argv if argv is None else argv
    own, ros = split_ros_args(argv)
    return run_node(lambda: BagPlay(parse_args(own)), 'bag_play', [argv[0], *ros], run=_play,
                    failures=(bagio.BagError, FileNotFoundError, ValueError))

if __name__ == '__main__':
    sys.exit(main())
