"""Recorder throughput: a talker and the Recorder composed in one process (EventsExecutor).

Publishes RobotState messages in batches and spins until the recorder has written each batch;
prints messages/s and MB/s written, and drops. Usage: ``python bench/bench_recorder.py [N]``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

MESSAGES = 20_000
BATCH = 100
"""Messages published before spinning; below the recorder's QoS depth, so none is overwritten."""
SPIN_TIMEOUT_S = 0.01
BATCH_TIMEOUT_S = 5.0
TOPIC = "/ldog/robot_state"
DOMAIN_ID = 97


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from ldog_msgs.msg import RobotState
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from ldog_tools.recording.record import Recorder, RecordOptions
    from msg_defs.contract import JOINT_NAMES, sensor_qos

    args = sys.argv[1:] if argv is None else argv
    total = int(args[0]) if args else MESSAGES
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    out = Path(tempfile.mkdtemp(prefix="ldog_bench_")) / "bag"
    try:
        talker = rclpy.create_node("ldog_bench_talker", context=context)
        pub = talker.create_publisher(RobotState, TOPIC, sensor_qos())
        recorder = Recorder(context, RecordOptions(out=out, topics=(TOPIC,)))
        executor = EventsExecutor(context=context)
        executor.add_node(talker)
        executor.add_node(recorder.node)
        while pub.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        msg = RobotState(joint_names=list(JOINT_NAMES), q=[0.0] * 19, v=[0.0] * 18, tau_measured=[0.0] * 12)
        started = time.perf_counter()
        for sent in range(BATCH, total + BATCH, BATCH):
            for _ in range(BATCH):
                msg.tick += 1
                pub.publish(msg)
            deadline = time.monotonic() + BATCH_TIMEOUT_S
            while recorder.stats.received[TOPIC] < min(sent, total) and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        elapsed = time.perf_counter() - started
        stats = recorder.close()
        executor.shutdown()
        talker.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    size = recorder.writer.path.stat().st_size
    written = stats.written[TOPIC]
    print(f"messages={written}/{total} dropped={sum(stats.dropped.values())} lost={sum(stats.lost.values())} "
          f"time={elapsed:.2f}s rate={written / elapsed:.0f} msg/s file={size / 1e6:.2f} MB "
          f"({size / elapsed / 1e6:.2f} MB/s compressed) bag={out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
