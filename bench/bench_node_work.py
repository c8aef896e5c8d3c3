"""``ekf_node``'s own work per stamp, with its caches cold and warm (``make bench``).

The latency rows (``bench_latency.py``) hold two DDS hops, both executors and the node's
work. This one times the work alone: an ``EkfNode`` (as ``ros2 run`` makes it) in this
process, its raw-subscription callbacks called directly with the bytes rmw delivered for
``bench_latency``'s messages (captured once over a loopback topic: the same CDR, padding
included), one stamp's messages in turn, as the executor would hand them over. No DDS,
no executor.

- cold (the value): the stamps 20 ms apart in real time, as the probe sends them; this
  process sleeps in between, as ``ekf_node`` waits for its next input.
- warm (the baseline): the next stamps of the same stream back to back.

``ratio`` = cold / warm. Each row is the median over the stamps of one kind
(``bench_latency``'s split): a gyro sample alone (80 %), an odometer count and the gyro
sample (18 %), a fix, a compass heading, a count and the gyro sample (2 %: the stamps
that make ``ekf_node_latency_p99``). The work is the whole of the stamp's callbacks: the
filter, the odometry, ``/tf``, and at updates the sensor errors and the fused fix.

On this machine (a 2-vCPU virtual machine) the same work takes ~4x as long after 20 ms of
sleep as back to back: the latency is bounded by what the node's code and data must
bring back into the caches each sample, not by its instruction count (docs/validation.md,
session 10). Needs the ROS environment (skipped with a note otherwise).

    python bench/run.py node_work
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

SKIPPED: list[str] = []
WARM_UP, COLD, WARM = 100, 750, 750       # stamps: discarded, 20 ms apart, back to back
PERIOD_S = 0.02
_KINDS = ('gyro_only', 'odometer', 'fix')       # bench_latency.stamp_kind's


def _captured(n: int) -> list[list[tuple[str, bytes]]]:
    """rmw's bytes of the first ``n`` stamps' messages: ``[[(topic, bytes), ...], ...]``
    (published on loopback topics of their own and taken by raw subscriptions)."""
    import rclpy
    from bench_latency import input_topics, stamp_messages
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from lvnav_sim.testing import wait_until

    topics = input_topics()
    node = Node('bench_node_work_capture')
    qos = QoSProfile(depth=n + 10, reliability=ReliabilityPolicy.RELIABLE)
    got: dict[str, list[bytes]] = {name: [] for name in topics}
    pubs = {}
    for name, (_, msg_class) in topics.items():
        pubs[name] = node.create_publisher(msg_class, f'/bench_node_work/{name}', qos)
        node.create_subscription(msg_class, f'/bench_node_work/{name}', got[name].append,
                                 qos, raw=True)
    try:
        spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731
        if not wait_until(lambda: all(p.get_subscription_count() for p in pubs.values()),
                          10.0, spin=spin):
            raise RuntimeError('the capture topics did not match within 10 s')
        order: list[list[str]] = []
        for k in range(n):
            order.append([])
            for name, msg in stamp_messages(k):
                order[-1].append(name)
                pubs[name].publish(msg)
        want = {name: sum(names.count(name) for names in order) for name in topics}
        if not wait_until(lambda: all(len(got[m]) == want[m] for m in topics), 30.0,
                          spin=spin):
            raise RuntimeError(f'captured {({m: len(v) for m, v in got.items()})} of {want}')
    finally:
        node.destroy_node()
    queues = {name: iter(got[name]) for name in topics}
    return [[(topics[name][0], next(queues[name])) for name in names] for names in order]


def _work(stamps: list[list[tuple[str, bytes]]]) -> dict[str, dict[str, list[float]]]:
    """Seconds of each stamp's callbacks, cold and warm, by kind of stamp."""
    from bench_latency import stamp_kind

    from lvnav_fusion.nodes.ekf_node import EkfNode

    node = EkfNode(pace_gc=True)                  # as main() makes it
    try:
        handlers = {sub.topic_name: sub.callback for sub in node.subs}
        out: dict[str, dict[str, list[float]]] = {
            phase: {kind: [] for kind in _KINDS} for phase in ('cold', 'warm')}
        start = 0.0
        for k, messages in enumerate(stamps):
            phase = 'cold' if WARM_UP <= k < WARM_UP + COLD else 'warm'
            if k == WARM_UP:
                start = time.perf_counter() + PERIOD_S      # the first cold stamp waits too
            if phase == 'cold':
                time.sleep(max(0.0, start + (k - WARM_UP) * PERIOD_S - time.perf_counter()))
            t0 = time.perf_counter()
            for topic, data in messages:
                handlers[topic](data)
            if k >= WARM_UP:
                out[phase][stamp_kind(k)].append(time.perf_counter() - t0)
        if node.published < len(stamps) - WARM_UP:
            raise RuntimeError(f'ekf_node published {node.published} estimates for '
                               f'{len(stamps)} stamps')
        return out
    finally:
        node.destroy_node()


def run() -> dict[str, dict]:
    """The rows (module docstring)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))      # bench_latency
    try:
        import rclpy

        from lvnav_sim.testing import require_loopback_env
        require_loopback_env()
    except Exception as exc:
        print(f'# bench_node_work: no ROS environment: {exc}')
        return {}
    rclpy.init(args=['--ros-args', '-p', 'compass.enabled:=true'])
    try:
        times = _work(_captured(WARM_UP + COLD + WARM))
    finally:
        rclpy.shutdown()
    labels = {'gyro_only': 'a gyro sample alone', 'odometer': 'an odometer count and the '
              'gyro sample', 'fix': 'a fix, a compass heading, a count and the gyro sample'}
    out = {}
    for kind in _KINDS:
        cold = float(np.median(times['cold'][kind])) * 1e6
        warm = float(np.median(times['warm'][kind])) * 1e6
        out[f'ekf_node_work_{kind}_stamps'] = {
            'value': cold, 'unit': 'us', 'baseline': warm, 'ratio': cold / warm,
            'what': f"ekf_node's callbacks of a stamp with {labels[kind]}, in this process "
                    f'(no DDS), median of {len(times["cold"][kind])}; stamps 20 ms apart '
                    f'(cold); baseline: back to back (warm, {len(times["warm"][kind])})'}
    return out


if __name__ == '__main__':
    for name, row in run().items():
        print(f"{name:36s} {row['value']:8.1f} us  warm {row['baseline']:7.1f} us  "
              f"ratio {row['ratio']:.2f}")
