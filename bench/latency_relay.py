"""The latency benchmark's baseline: a node that does nothing but answer.

Subscribes (raw) to the inputs ``ekf_node`` takes in ``bench_latency._node_latency`` and,
for every gyro sample, publishes a fixed ``nav_msgs/Odometry`` carrying that sample's
stamp, spun by the same ``EventsExecutor`` loop as ``ekf_node`` (``node_runner``). The
probe measures it exactly as it measures ``ekf_node``: what is left is two DDS hops,
rclpy and both executors on this machine, the floor under any Python node's latency.

    python bench/latency_relay.py        (started by bench_latency.py)
"""

from __future__ import annotations

import sys


def _relay():
    from bench_latency import input_topics  # (this script's directory is on the path)
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    node = Node('latency_relay')
    pub = node.create_publisher(Odometry, '/lvnav/fusion/odometry', 10)
    template = bytearray(serialize_message(Odometry()))

    def answer(data: bytes) -> None:
        template[4:12] = data[4:12]          # header.stamp: bytes 4-12 of both CDRs
        pub.publish(bytes(template))

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    for name, (topic, msg_type) in input_topics().items():     # the probe's inputs
        node.create_subscription(msg_type, topic, answer if name == 'gyro' else
                                 (lambda _data: None), qos, raw=True)
    return node


def main() -> int:
    from lvnav_sim.ros.node_runner import run_node

    return run_node(_relay, 'latency_relay', None, events_executor=True)


if __name__ == '__main__':
    sys.exit(main())
