"""``ldog_replay``: republish a bag (directory or bare ``.mcap``) on its topics with its timing.

Messages are published as the recorded CDR bytes (``Publisher.publish`` takes ``bytes`` in
Jazzy), with the QoS the original publishers offered. A topic recorded with another layout of
its type than the installed one (e.g. a TorqueCommand from before the servo fields) is decoded
by its recorded schema and published in the installed layout (``BagReader.current_data``).
``--clock`` publishes ``/clock`` from bag time so ``use_sim_time`` nodes follow the replay. A
damaged bag is replayed as far as it reads.

``--check-controller`` publishes nothing: it feeds the recorded robot states to a fresh
controller in this process and compares its commands with the recorded ones
(``ldog_tools/recording/check_controller.py``). The same code and parameters give bit-identical
commands, hence the default ``--tolerance 0``; another machine's numpy/BLAS may round
differently and need a small tolerance (e.g. 1e-9). Exit 0 on pass, 1 on fail, 2 on
bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ldog_tools.recording.bag import (
    NS_PER_S,
    BagError,
    BagReader,
    TopicInfo,
    message_class,
    parse_qos_yaml,
    qos_from_dict,
)
from msg_defs.contract import TOPICS, clock_qos
from msg_defs.errors import ConfigError, LdogError, check_range

if TYPE_CHECKING:
    from msg_defs.runner import StopFlag

NODE_NAME = "ldog_replay"
DEFAULT_CLOCK_HZ = 100.0
"""Rate of ``/clock`` messages with ``--clock`` (rosbag2's ``--clock`` default is 40 Hz)."""
REPLAY_QOS_DEPTH = 1000
"""Minimum publisher history depth, so a slow subscriber of a reliable topic loses nothing."""
SLEEP_SLICE_S = 0.05
"""Longest single sleep while waiting for a message's time, so signals are seen promptly."""
ACK_TIMEOUT_S = 2.0
"""How long to wait at the end for reliable subscribers to acknowledge the last messages."""
DISCOVERY_POLL_S = 0.01
DEFAULT_CHECK_TOLERANCE = 0.0
"""``--check-controller`` default (in each command field's unit): the same code and parameters reproduce
the commands exactly."""
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
_COMPATIBILITY_KEYS = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")


@dataclass(frozen=True)
class ReplayOptions:
    """What to replay and how. ``start_s``/``end_s`` are seconds from the bag's first message."""

    path: Path
    rate: float = 1.0
    start_s: float | None = None
    end_s: float | None = None
    topics: tuple[str, ...] = ()
    loop: bool = False
    clock: bool = False
    clock_hz: float = DEFAULT_CLOCK_HZ
    wait_for_subscribers_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        object.__setattr__(self, "topics", tuple(self.topics))
        check_range("rate", self.rate, 0.0, low_open=True)
        check_range("clock_hz", self.clock_hz, 0.0, low_open=True)
        check_range("wait_for_subscribers_s", self.wait_for_subscribers_s, 0.0)
        if self.start_s is not None:
            check_range("start_s", self.start_s, 0.0)
        if self.end_s is not None:
            check_range("end_s", self.end_s, self.start_s or 0.0, low_open=self.start_s is not None)


def replay_qos(offered: str) -> Any:
    """The publisher QoS for a topic whose publishers offered ``offered`` (rosbag2's adaptation)."""
    from rclpy.qos import HistoryPolicy, QoSProfile

    profiles = parse_qos_yaml(offered)
    same = bool(profiles) and all(all(p.get(k) == profiles[0].get(k) for k in _COMPATIBILITY_KEYS)
                                  for p in profiles)
    if not same:
        return QoSProfile(depth=REPLAY_QOS_DEPTH)
    base = dict(profiles[0])
    base["history"] = HistoryPolicy.KEEP_LAST.name.lower()
    base["depth"] = max(int(base.get("depth") or 0), REPLAY_QOS_DEPTH)
    return qos_from_dict(base)


@dataclass
class ReplayStats:
    published: Counter
    loops: int = 0
    duration_s: float = 0.0

    def line(self) -> str:
        return (f"{NODE_NAME}: published {sum(self.published.values())} messages on {len(self.published)} "
                f"topics in {self.duration_s:.2f} s ({self.loops} pass(es))")


class Player:
    """Publishes the messages of ``reader`` on ``node`` with bag timing scaled by ``options.rate``."""

    def __init__(self, node: Any, reader: BagReader, options: ReplayOptions) -> None:
        self.node = node
        self.reader = reader
        self.options = options
        self.publishers: dict[str, Any] = {}
        self.warnings: list[str] = list(reader.warnings)
        wanted = options.topics or tuple(reader.topics)
        for name in wanted:
            info = reader.topics.get(name)
            if info is None:
                self.warnings.append(f"{name} is not in the bag")
                continue
            self._add_publisher(info)
        self.clock_publisher = None
        if options.clock:
            from rosgraph_msgs.msg import Clock
            self.clock_publisher = node.create_publisher(Clock, TOPICS.clock, clock_qos())
        self.stats = ReplayStats(Counter())
        self._last_clock_ns = 0

    def _add_publisher(self, info: TopicInfo) -> None:
        try:
            msg_type = message_class(info.type)
            qos = replay_qos(info.offered_qos_profiles)
        except BagError as exc:
            self.warnings.append(f"{info.name} skipped: {exc}")
            return
        self.publishers[info.name] = self.node.create_publisher(msg_type, info.name, qos)

    def window_ns(self) -> tuple[int, int]:
        """Bag times [first, last] to replay."""
        start = self.reader.start_ns + int((self.options.start_s or 0.0) * NS_PER_S)
        end = self.reader.end_ns if self.options.end_s is None else \
            self.reader.start_ns + int(self.options.end_s * NS_PER_S)
        return start, end

    def wait_for_subscribers(self, stop: StopFlag) -> bool:
        """Wait up to ``wait_for_subscribers_s`` until every publisher has a subscriber."""
        deadline = time.monotonic() + self.options.wait_for_subscribers_s
        while stop.signal is None:
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(DISCOVERY_POLL_S)
        return False

    def _publish_clock(self, bag_ns: int) -> None:
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock

        bag_ns = max(bag_ns, self._last_clock_ns)  # never backwards within a pass
        self._last_clock_ns = bag_ns
        sec, nanosec = divmod(bag_ns, NS_PER_S)
        self.clock_publisher.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))

    def _wait_until(self, bag_target: int, wall0: float, bag0: int, stop: StopFlag,
                    next_clock: list[float]) -> None:
        """Sleep until the wall time of bag time ``bag_target``, publishing ``/clock`` on the way."""
        clock_period = 1.0 / self.options.clock_hz
        wall_target = wall0 + (bag_target - bag0) / NS_PER_S / self.options.rate
        while stop.signal is None:
            now = time.monotonic()
            if self.clock_publisher is not None and now >= next_clock[0]:
                bag_now = bag0 + int((now - wall0) * self.options.rate * NS_PER_S)
                self._publish_clock(min(bag_now, bag_target))
                next_clock[0] = now + clock_period
            if now >= wall_target:
                return
            until = wall_target if self.clock_publisher is None else min(wall_target, next_clock[0])
            time.sleep(min(max(until - now, 0.0), SLEEP_SLICE_S))

    def play_once(self, stop: StopFlag) -> int:
        """One pass through the window; returns the number of messages published."""
        bag0, bag1 = self.window_ns()
        self._last_clock_ns = bag0
        wall0 = time.monotonic()
        next_clock = [wall0]
        count = 0
        for message in self.reader.messages(self.publishers, start_ns=bag0, end_ns=bag1):
            self._wait_until(message.log_time_ns, wall0, bag0, stop, next_clock)
            if stop.signal is not None:
                break
            if self.clock_publisher is not None:
                self._publish_clock(message.log_time_ns)
            self.publishers[message.topic].publish(self.reader.current_data(message))
            self.stats.published[message.topic] += 1
            count += 1
        return count

    def play(self, stop: StopFlag) -> ReplayStats:
        """Replay (once, or until stopped with ``loop``); waits for acks before returning."""
        from rclpy.duration import Duration

        started = time.monotonic()
        while stop.signal is None:
            self.play_once(stop)
            self.stats.loops += 1
            if not self.options.loop:
                break
        for pub in self.publishers.values():
            pub.wait_for_all_acked(Duration(nanoseconds=int(ACK_TIMEOUT_S * NS_PER_S)))
        self.stats.duration_s = time.monotonic() - started
        return self.stats


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ldog_replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--rate", "-r", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--start", type=float, default=None, metavar="S", help="seconds from bag start")
    parser.add_argument("--end", type=float, default=None, metavar="S", help="seconds from bag start")
    parser.add_argument("--topics", nargs="+", default=[], metavar="T", help="only these topics")
    parser.add_argument("--loop", "-l", action="store_true", help="repeat until interrupted")
    parser.add_argument("--clock", action="store_true", help="publish /clock from bag time")
    parser.add_argument("--clock-hz", type=float, default=DEFAULT_CLOCK_HZ, metavar="HZ")
    parser.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                        help="wait up to S seconds for a subscriber on every topic before playing")
    check = parser.add_argument_group("controller check (no ROS graph, nothing published)")
    check.add_argument("--check-controller", action="store_true",
                       help="re-run the controller on the recorded states and compare with the recorded commands "
                            "(a bag with the pure-torque command layout from before the servo fields: effort "
                            "only, against a servo: host controller)")
    check.add_argument("--variant", default=None, metavar="V",
                       help="controller variant (default: the one the recorded diagnostics name)")
    check.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                       help="controller parameter override, e.g. kp_knee=20 (repeatable)")
    check.add_argument("--tolerance", type=float, default=DEFAULT_CHECK_TOLERANCE, metavar="TOL",
                       help="largest deviation of any command field (in its unit: N m, rad, rad/s, gains, N) "
                            "that still passes; 0 = bit-identical required (another machine's numpy/BLAS may "
                            "need a small one)")
    return parser


def _options(args: argparse.Namespace) -> ReplayOptions:
    return ReplayOptions(path=Path(args.bag), rate=args.rate, start_s=args.start, end_s=args.end,
                         topics=tuple(args.topics), loop=args.loop, clock=args.clock, clock_hz=args.clock_hz,
                         wait_for_subscribers_s=args.wait_for_subscribers)


def parse_args(argv: list[str] | None) -> ReplayOptions:
    args, _ros_args = _parser().parse_known_args(argv)
    return _options(args)


def check_main(args: argparse.Namespace) -> int:
    """``--check-controller``: compare a fresh controller with the bag; prints the report."""
    from ldog_tools.recording.check_controller import check_controller, parse_overrides

    label = f"{NODE_NAME} --check-controller"
    try:
        check_range("tolerance", args.tolerance, 0.0)
        result = check_controller(Path(args.bag), args.variant, parse_overrides(args.param))
    except LdogError as exc:
        print(f"{label}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    print("\n".join(result.report_lines(args.tolerance)), flush=True)
    return EXIT_OK if result.passed(args.tolerance) else EXIT_FAILURE


def run(options: ReplayOptions, reader: BagReader) -> int:
    """Replay in this process until done or signalled; returns the exit code."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from msg_defs.runner import StopFlag

    stop = StopFlag()
    stop.install()
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node(NODE_NAME, context=context)
        player = Player(node, reader, options)
        for warning in player.warnings:
            node.get_logger().warning(warning)
        if not player.publishers:
            node.get_logger().error("nothing to replay")
            return EXIT_FAILURE
        if options.wait_for_subscribers_s > 0 and not player.wait_for_subscribers(stop):
            node.get_logger().warning("not every topic has a subscriber; replaying anyway")
        stats = player.play(stop)
        print(stats.line(), flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ldog_replay``."""
    args, _ros_args = _parser().parse_known_args(sys.argv[1:] if argv is None else argv)
    if args.check_controller:
        return check_main(args)
    try:
        options = _options(args)
    except ConfigError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    try:
        reader = BagReader(options.path, require_metadata=False)
    except BagError as exc:
        print(f"{NODE_NAME}: error: cannot replay {options.path}: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILURE
    print(reader.summary(), flush=True)
    try:
        return run(options, reader)
    except LdogError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
