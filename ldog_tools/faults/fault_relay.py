"""``ldog_fault_relay``: a lossy, delaying link between the sim and the controller (thin node).

The sim keeps its topics; the controller is started remapped onto the relay's side::

    ldog_controller --ros-args -r /ldog/robot_state:=/ldog/faulty/robot_state \\
                               -r /ldog/torque_command:=/ldog/faulty/torque_command

and the relay forwards ``/ldog/robot_state`` -> ``/ldog/faulty/robot_state`` and
``/ldog/faulty/torque_command`` -> ``/ldog/torque_command`` as raw CDR bytes through one
:class:`~ldog_tools.faults.fault_inject.FaultInjector` per direction (drop probability, delay in
control ticks, seed). At exit it prints one line of counts and writes them to ``--stats``
(JSON) if given. Exit 2 on bad options.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ldog_sim.sim_config import DEFAULTS as SIM_DEFAULTS
from ldog_tools.faults.fault_inject import FaultInjector, FaultSpec
from msg_defs import contract
from msg_defs.errors import ConfigError, LdogError

NODE_NAME = "ldog_fault_relay"
FAULTY_NAMESPACE = "/ldog/faulty"
STATE_STREAM, COMMAND_STREAM = 0, 1
"""Independent random streams of the two directions."""
DEFAULT_CONTROL_PERIOD = SIM_DEFAULTS.control_period
"""s: the sim's default host tick (config/sim.yaml); ``--control-period`` for another."""
EXIT_USAGE = 2


def faulty_topic(topic: str) -> str:
    """The controller-side name of a sim topic, e.g. /ldog/faulty/robot_state."""
    return f"{FAULTY_NAMESPACE}/{topic.rsplit('/', 1)[-1]}"


def controller_remaps() -> list[str]:
    """``-r`` arguments that put a controller on the relay's side (after ``--ros-args``)."""
    out = []
    for topic in (contract.TOPICS.robot_state, contract.TOPICS.torque_command):
        out += ["-r", f"{topic}:={faulty_topic(topic)}"]
    return out


class FaultRelay:
    """The relay on ``node``: two lossy directions; a timer releases delayed messages."""

    def __init__(self, node: Any, spec: FaultSpec, control_period: float) -> None:
        from ldog_msgs.msg import RobotState, TorqueCommand

        self.node = node
        qos, t = contract.sensor_qos(), contract.TOPICS
        self.links = {"state": FaultInjector(spec, control_period, STATE_STREAM),
                      "command": FaultInjector(spec, control_period, COMMAND_STREAM)}
        self._routes = []
        for name, msg_type, src, dst in (("state", RobotState, t.robot_state, faulty_topic(t.robot_state)),
                                         ("command", TorqueCommand, faulty_topic(t.torque_command),
                                          t.torque_command)):
            pub = node.create_publisher(msg_type, dst, qos)
            link = self.links[name]
            node.create_subscription(msg_type, src, self._forwarder(link, pub), qos, raw=True)
            self._routes.append((link, pub))
        node.create_timer(control_period, self._release)

    @staticmethod
    def _forwarder(link: FaultInjector, pub: Any):
        def forward(data: bytes) -> None:
            for item in link.offer(data, time.monotonic()):
                pub.publish(item)

        return forward

    def _release(self) -> None:
        now = time.monotonic()
        for link, pub in self._routes:
            for item in link.due(now):
                pub.publish(item)

    def stats(self) -> dict[str, dict[str, int]]:
        return {name: link.stats.as_dict() for name, link in self.links.items()}


def parse_args(argv: list[str]) -> tuple[FaultSpec, float, Path | None]:
    ap = argparse.ArgumentParser(prog=NODE_NAME, description=__doc__.splitlines()[0])
    ap.add_argument("--drop", type=float, default=0.0, help="probability a message is lost, [0, 0.9]")
    ap.add_argument("--delay-min", type=int, default=0, help="shortest delay (control ticks)")
    ap.add_argument("--delay-max", type=int, default=0, help="longest delay (control ticks)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--control-period", type=float, default=DEFAULT_CONTROL_PERIOD, help="one tick (s)")
    ap.add_argument("--stats", type=Path, help="write the counts here (JSON) at exit")
    args, _ros_args = ap.parse_known_args(argv)
    spec = FaultSpec(drop=args.drop, delay_min=args.delay_min, delay_max=args.delay_max, seed=args.seed)
    return spec, args.control_period, args.stats


def main(argv: list[str] | None = None) -> int:
    """Entry point; runs until SIGINT/SIGTERM."""
    import rclpy

    from msg_defs.runner import spin_until

    argv = sys.argv[1:] if argv is None else argv
    try:
        spec, period, stats_path = parse_args(argv)
        FaultInjector(spec, period)  # validates the period too, before any ROS set-up
    except (ConfigError, LdogError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    rclpy.init(args=[NODE_NAME, *argv])
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = rclpy.create_node(NODE_NAME)
    relay = FaultRelay(node, spec, period)
    node.get_logger().info(f"relaying with drop={spec.drop} delay={spec.delay_min}..{spec.delay_max} ticks "
                           f"seed={spec.seed}")
    try:
        spin_until([node], lambda: False)
    finally:
        stats = relay.stats()
        print(f"{NODE_NAME}: stats {json.dumps(stats)}", flush=True)
        if stats_path is not None:
            stats_path.write_text(json.dumps(stats, indent=2) + "\n")
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
