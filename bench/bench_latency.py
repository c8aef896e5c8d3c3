"""Node latency: ``ekf_node`` against a relay floor, in the same run (``make bench``).

- ``ekf_node_latency_p50/p99``: ``ekf_node`` in its own process; a probe publishes
  gyro volts at 50 Hz, odometer pulses at 10 Hz, a GPS fix and a compass heading at
  1 Hz in real time for 20 s; latency = receipt of ``/lvnav/fusion/odometry`` stamped
  like an input minus that input's publish time (both on the probe's monotonic clock;
  includes two DDS hops on loopback and the probe's own executor: an upper bound of the
  node's latency). Aim (issue 15): p99 within 1.5x the relay's p99 measured in the same
  run (the baseline of the p99 rows; the earlier aim was 2 ms). The relay and the node
  run in turn, ``ROUNDS`` times; the figures are those of the round whose p99 ratio is
  the median (each round's ratio is listed: the host's speed drifts); the 'what' text of
  ``ekf_node_latency_p99`` says whether it is met. ``ekf_node_latency_p99_fix_stamps``:
  the same over the 2 % of samples whose stamp also carries a fix, a compass heading and an
  odometer count (the gyro sample completes them: four inputs applied, then published);
  ``..._odometer_stamps`` and ``..._gyro_only_stamps`` split the rest (18 % with a count,
  80 % a gyro sample alone), each against the relay's p99 over the same stamps.
  ``ekf_node_callback_p50/p99``: the node's own figures from ``/diagnostics`` (callback
  entry of the last input -> estimate published; the filter work without DDS). The node
  and the probe spin rclpy's ``EventsExecutor``. ``latency_floor_relay_p50/p99``: the same
  probe against ``bench/latency_relay.py``, a node that answers each gyro sample with a
  fixed Odometry (no filter): the floor of DDS, rclpy and the executors on this machine.
  TF (issue 12): ``ekf_node`` publishes ``/tf`` (``map -> odom``, ``odom -> base_link``)
  after each odometry by default, so the figures above are with TF on;
  ``ekf_node_tf_latency_p50/p99``: the same probe, publish -> receipt of the ``/tf``
  message of that stamp; ``ekf_node_latency_p50/p99_tf_off``: the odometry latency of a
  second run with ``publish_tf:=false`` (what TF costs). ``latency_load_average``: the
  machine's 1-minute load average at the end (the load behind the numbers).
  Needs the ROS environment (``make bench`` runs inside the network namespace); skipped
  with a note otherwise. The probe starts 1 s (``SETTLE_S``) after the receiver's
  subscriptions match, so that it spins when the first sample comes.

    python bench/run.py latency     (or python bench/bench_latency.py, or make bench)
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Iterator

import numpy as np

SKIPPED: list[str] = []
#: Seconds between the inputs' subscriptions matching and the first sample (relay and
#: node alike): a process's subscriptions match before it spins (ekf_node still sets up
#: its timers and logs), and the first samples published then waited 95-310 ms in some
#: runs, relay's too (a start-up stall of 0.3 s makes 15 late samples, the p99 itself).
SETTLE_S = 1.0
LOG_PATH = None   # set to a Path to keep ekf_node's log


def input_topics() -> dict[str, tuple[str, type]]:
    """The probe's inputs: name -> (topic, message class), ekf_node's default topics."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Imu, JointState, NavSatFix

    return {'compass': ('/lvnav/compass/heading', Imu), 'gps': ('/lvnav/gps/fix', NavSatFix),
            'odo': ('/lvnav/odometer/pulses', JointState),
            'gyro': ('/lvnav/gyro/volts', Vector3Stamped)}


def stamp_kind(k: int) -> str:
    """What sample ``k`` carries besides its gyro volts: ``'fix'`` (a GPS fix, a compass
    heading and an odometer count: every 50th, 1 Hz), ``'odometer'`` (a count: every
    5th, 10 Hz) or ``'gyro_only'``."""
    return 'fix' if k % 50 == 0 else 'odometer' if k % 5 == 0 else 'gyro_only'


def stamp_messages(k: int) -> Iterator[tuple[str, object]]:
    """The probe's messages of sample ``k`` (stamped 1 s + 20 ms k), each made when the
    one before it is published (a generator: the probe publishes each as it comes, so
    ekf_node starts on the compass heading while the probe makes the fix), the gyro
    sample last: a compass heading and a GPS fix every 50th (1 Hz), an odometer count
    every 5th (10 Hz), gyro volts every one (50 Hz); a drive North at 10 m/s."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Imu, JointState, NavSatFix

    from lvnav_sim.frames import geodetic_from_enu

    sec, nsec = divmod(10**9 + k * 20_000_000, 10**9)
    kind = stamp_kind(k)
    if kind == 'fix':
        c = Imu()
        c.header.stamp.sec, c.header.stamp.nanosec = sec, nsec
        c.orientation.w = np.cos(np.pi / 4)
        c.orientation.z = np.sin(np.pi / 4)     # yaw pi/2: heading North
        c.orientation_covariance = [1e6, 0, 0, 0, 1e6, 0, 0, 0, 0.01]
        c.angular_velocity_covariance[0] = -1.0
        yield 'compass', c
        f = NavSatFix()
        f.header.stamp.sec, f.header.stamp.nanosec = sec, nsec
        la, lo, _ = geodetic_from_enu(0.0, 10.0 * k * 0.02, 0.0, 37.4275, -122.1697, 30.0)
        f.latitude, f.longitude, f.altitude = float(la), float(lo), 30.0
        f.status.status = 0                     # STATUS_FIX (the default is UNKNOWN)
        yield 'gps', f
    if kind != 'gyro_only':
        o = JointState()
        o.header.stamp.sec, o.header.stamp.nanosec = sec, nsec
        o.name, o.position = ['odometer'], [float(k)]   # 10 m/s, 0.2 m/pulse
        yield 'odo', o
    g = Vector3Stamped()
    g.header.stamp.sec, g.header.stamp.nanosec = sec, nsec
    g.vector.z = 2.5
    yield 'gyro', g


def _relay_process():
    """``bench/latency_relay.py`` in its own process (the latency baseline)."""
    import subprocess
    import sys
    from pathlib import Path

    out = open(LOG_PATH.with_suffix('.relay.log'), 'wb') if LOG_PATH else subprocess.DEVNULL  # noqa: SIM115
    return subprocess.Popen([sys.executable, str(Path(__file__).with_name('latency_relay.py'))],
                            stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def _node_latency(duration_s: float = 20.0, relay: bool = False,
                  node_args: tuple[str, ...] = ()) -> dict[str, float] | None:
    try:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage

        from lvnav_sim.testing import launch, require_loopback_env, stop, wait_until
        require_loopback_env()
    except Exception as exc:
        SKIPPED.append(f'no ROS environment: {exc}')
        return None
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node('bench_ekf_latency', context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {name: node.create_publisher(msg_class, topic, qos)
            for name, (topic, msg_class) in input_topics().items()}
    sent: dict[int, float] = {}
    sent_tf: dict[int, float] = {}
    lat: list[float] = []
    lat_tf: list[float] = []
    lat_fix: list[float] = []
    lat_odo: list[float] = []        # stamps with an odometer count (and no fix): in lat too
    lat_plain: list[float] = []      # stamps with a gyro sample only: in lat too
    node_figures: dict[str, float] = {}

    def got(msg) -> None:
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if t in sent:
            dt = time.monotonic() - sent.pop(t)
            kind = stamp_kind((t - 10**9) // 20_000_000)     # (stamps from 1 s, 20 ms)
            if kind == 'fix':
                lat_fix.append(dt)
            else:
                lat.append(dt)
                (lat_odo if kind == 'odometer' else lat_plain).append(dt)

    def got_tf(msg) -> None:
        for tr in msg.transforms:
            t = tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec
            if tr.child_frame_id == 'base_link' and t in sent_tf:
                lat_tf.append(time.monotonic() - sent_tf.pop(t))

    def diagnostics(msg) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key in ('latency_p50_ms', 'latency_p99_ms'):
                    node_figures[kv.key] = float(kv.value)

    node.create_subscription(Odometry, '/lvnav/fusion/odometry', got, 1000)
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics, 10)
    node.create_subscription(TFMessage, '/tf', got_tf, 1000)
    proc = (_relay_process() if relay else
            launch('lvnav_fusion', 'ekf_node',
                   ros_args=['-p', 'compass.enabled:=true', *node_args], log_path=LOG_PATH))
    try:
        spin = lambda: ex.spin_once(timeout_sec=0.001)  # noqa: E731
        if not wait_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                          30.0, spin=spin):
            SKIPPED.append(f"{'relay' if relay else 'ekf_node'} did not subscribe within 30 s")
            return None
        settle = time.monotonic() + SETTLE_S     # the receiver spinning before sample 1
        while time.monotonic() < settle:
            spin()
        gc.collect()        # the probe's own collector off while it measures: a full
        gc.freeze()         # pass of this process takes ~100 ms, and the sample in
        gc.disable()        # flight (of the relay or of ekf_node) would carry it
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < duration_s:
            target = start + k * 0.02
            while time.monotonic() < target:
                spin()
            for name, msg in stamp_messages(k):
                if name == 'gyro':      # (the last: latency from its publish)
                    t_ns = 10**9 + k * 20_000_000
                    sent[t_ns] = sent_tf[t_ns] = time.monotonic()
                pubs[name].publish(msg)
            k += 1
        end = time.monotonic() + 1.5      # the 1 Hz diagnostics after the last input
        while time.monotonic() < end:
            spin()
    finally:
        gc.enable()
        gc.unfreeze()
        stop(proc)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    if len(lat) < 100 or len(lat_fix) < 5:
        SKIPPED.append(f'only {len(lat)} + {len(lat_fix)} latency samples')
        return None
    ms = np.concatenate([lat, lat_fix]) * 1e3
    out = {'p50': float(np.percentile(ms, 50)), 'p99': float(np.percentile(ms, 99)),
           'n': float(ms.size), 'p99_fix': float(np.percentile(np.array(lat_fix) * 1e3, 99)),
           'n_fix': float(len(lat_fix))}
    if len(lat_odo) >= 20:
        odo_ms = np.array(lat_odo) * 1e3
        plain = np.array(lat_plain) * 1e3
        out.update({'p99_odo': float(np.percentile(odo_ms, 99)), 'n_odo': float(odo_ms.size),
                    'p99_gyro_only': float(np.percentile(plain, 99))})
    if len(lat_tf) >= 100:
        ms_tf = np.array(lat_tf) * 1e3
        out.update({'tf_p50': float(np.percentile(ms_tf, 50)),
                    'tf_p99': float(np.percentile(ms_tf, 99)), 'tf_n': float(ms_tf.size)})
    out.update({f'node_{k}': v for k, v in node_figures.items()})
    return out


def _aim(p99_ms: float, relay_p99_ms: float | None) -> str:
    """Whether a p99 meets issue 15's aim, within 1.5x the relay's p99 of the same run
    (and how it stands against the earlier 2 ms aim)."""
    two = 'under' if p99_ms < 2.0 else 'over'
    if not relay_p99_ms:
        return f'no relay figure for the 1.5x aim; {two} 2 ms'
    met = 'met' if p99_ms <= 1.5 * relay_p99_ms else 'NOT met'
    return f'aim <= 1.5x relay ({1.5 * relay_p99_ms:.3g} ms) {met}; {two} 2 ms'


def _ms(value: float, baseline: float | None, what: str) -> dict:
    """A row in ms; ``ratio`` value / baseline when there is one."""
    return {'value': value, 'unit': 'ms', 'baseline': baseline,
            'ratio': value / baseline if baseline else None, 'what': what}


#: Rounds of (relay, node) runs: the host's speed drifts (a p99 moves 1.2-1.6 ms between
#: relay runs), so the ratio is taken within a round and the round of the median ratio
#: is reported, every round's ratio in the 'what' text.
ROUNDS = 3


def _rounds() -> tuple[dict | None, dict | None, list[float]]:
    """``(relay, node)`` figures of the round whose node p99 / relay p99 is the median of
    :data:`ROUNDS` rounds, and every round's ratio (in run order)."""
    runs = [(_node_latency(relay=True), _node_latency()) for _ in range(ROUNDS)]
    paired = [(f, n) for f, n in runs if f is not None and n is not None]
    if not paired:
        return (*runs[0], [])
    ratios = [n['p99'] / f['p99'] for f, n in paired]
    middle = sorted(range(len(paired)), key=ratios.__getitem__)[len(paired) // 2]
    return (*paired[middle], ratios)


def run() -> dict[str, dict]:
    """The latency benchmarks (see the module docstring)."""
    out: dict[str, dict] = {}
    floor, lat, ratios = _rounds()
    tf_off = _node_latency(node_args=('-p', 'publish_tf:=false'))
    rounds = (f'; the round of the median ratio of {len(ratios)} (relay, node) rounds: '
              + ', '.join(f'{r:.2f}x' for r in ratios)) if ratios else ''
    if floor is not None:
        out['latency_floor_relay_p50'] = _ms(
            floor['p50'], None,
            'the same probe against bench/latency_relay.py (answers, no filter)')
        out['latency_floor_relay_p99'] = _ms(
            floor['p99'], None, 'p99 of the same: two DDS hops, rclpy and the executors here')
    base50 = floor['p50'] if floor else None
    base99 = floor['p99'] if floor else None
    if lat is not None:
        out['ekf_node_latency_p50'] = _ms(
            lat['p50'], base50, f"gyro 50 Hz publish -> estimate received ({lat['n']:.0f} "
            'samples); baseline = the relay')
        out['ekf_node_latency_p99'] = _ms(
            lat['p99'], base99,
            f'p99 of the same; baseline = the relay p99; {_aim(lat["p99"], base99)}{rounds}')
        if 'p99_odo' in lat:
            odo_base = floor.get('p99_odo') if floor else None
            gyro_base = floor.get('p99_gyro_only') if floor else None
            out['ekf_node_latency_p99_odometer_stamps'] = _ms(
                lat['p99_odo'], odo_base, f"p99 over the {lat['n_odo']:.0f} stamps with an "
                'odometer count and no fix (the count arrives just before the gyro sample '
                'that completes the stamp); baseline = the relay\'s at the same stamps')
            out['ekf_node_latency_p99_gyro_only_stamps'] = _ms(
                lat['p99_gyro_only'], gyro_base, 'p99 over the stamps with only a gyro '
                "sample; baseline = the relay's at the same stamps")
        out['ekf_node_latency_p99_fix_stamps'] = _ms(
            lat['p99_fix'], base99, f"p99 over the {lat['n_fix']:.0f} stamps with a fix, "
            'heading and count; baseline = the relay p99')
        for q in ('p50', 'p99'):
            if f'node_latency_{q}_ms' in lat:
                out[f'ekf_node_callback_{q}'] = _ms(
                    lat[f'node_latency_{q}_ms'], None, "the node's own figure (/diagnostics): "
                    'callback entry -> estimate and /tf published')
    if lat is not None and 'tf_p50' in lat:
        out['ekf_node_tf_latency_p50'] = _ms(
            lat['tf_p50'], base50, f"gyro publish -> /tf of that stamp received "
            f"({lat['tf_n']:.0f}); baseline = the relay")
        out['ekf_node_tf_latency_p99'] = _ms(
            lat['tf_p99'], base99,
            f'p99 of the same; baseline = the relay p99; {_aim(lat["tf_p99"], base99)}')
    if tf_off is not None:
        for q in ('p50', 'p99'):
            out[f'ekf_node_latency_{q}_tf_off'] = _ms(
                tf_off[q], lat[q] if lat else None, f'{q} of the odometry latency with '
                'publish_tf:=false; baseline = the same with TF on')
    out['latency_load_average'] = {
        'value': os.getloadavg()[0], 'unit': '', 'baseline': None, 'ratio': None,
        'what': '1-minute load average at the end (2 cores): the load behind the figures'}
    for note in SKIPPED:
        print(f'# bench_latency: {note}')
    return out


if __name__ == '__main__':
    for name, row in run().items():
        base = '-' if row['baseline'] is None else f"{row['baseline']:.4g}"
        ratio = '-' if row['ratio'] is None else f"{row['ratio']:.3g}"
        print(f"{name:28s} {row['value']:10.4g} {row['unit']:9s} base {base:>8s} "
              f"ratio {ratio:>6s}  {row['what']}")
