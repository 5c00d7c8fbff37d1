"""Bare rclpy ping-pong between two processes: the ceiling of any lockstep loop here.

``python bench/pingpong.py echo`` answers every JointState on /ping with one on /pong;
``python bench/pingpong.py ping N`` sends N round trips and prints ``round_trips_per_s``.
Both wait with ``EventsExecutor.spin_once`` (the fastest wait measured on this machine).
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from msg_defs import contract

WARMUP = 200
DISCOVERY_TIMEOUT = 30.0


def main(argv: list[str]) -> int:
    role = argv[1]
    rclpy.init()
    node = rclpy.create_node(f"pingpong_{role}")
    ex = EventsExecutor()
    ex.add_node(node)
    qos = contract.sensor_qos()
    if role == "echo":
        pub = node.create_publisher(JointState, "/pong", qos)
        node.create_subscription(JointState, "/ping", pub.publish, qos)
        try:
            while rclpy.ok():
                ex.spin_once(timeout_sec=0.1)
        except KeyboardInterrupt:
            pass
        return 0
    n = int(argv[2])
    got = []
    pub = node.create_publisher(JointState, "/ping", qos)
    node.create_subscription(JointState, "/pong", got.append, qos)
    msg = JointState(name=list(contract.JOINT_NAMES), position=[0.0] * 12, velocity=[0.0] * 12, effort=[0.0] * 12)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while (pub.get_subscription_count() == 0 or node.count_publishers("/pong") == 0) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    t0 = None
    for k in range(n + WARMUP):
        if k == WARMUP:
            t0 = time.perf_counter()
        before = len(got)
        pub.publish(msg)
        while len(got) == before:
            ex.spin_once(timeout_sec=1.0)
    elapsed = time.perf_counter() - t0
    print(f"round_trips_per_s {n / elapsed:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
