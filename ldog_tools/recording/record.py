"""``ldog_record``: record ROS 2 topics into a rosbag2-compatible MCAP bag.

The recorder discovers topics periodically, subscribes with ``raw=True`` and a QoS adapted to the
publishers' offers (as rosbag2 does: reliable only if every publisher is, transient-local only if
every publisher is), and writes the CDR bytes straight into a :class:`~ldog_tools.recording.bag.BagWriter`
stamped with the receive time. :class:`Recorder` runs on any node, so it can be composed with
other nodes in one process; :func:`main` is the stand-alone process.

Storage failures (disk full, quota, I/O error: any ``OSError`` from the bag file) stop the
recording cleanly instead of crashing or dropping silently: ``Recorder.error`` says what
happened, later messages are counted as dropped, the bag keeps everything flushed before
(readable to its last complete chunk) and ``ldog_record`` exits with code 1 naming the error.
An unwritable output folder is refused before anything is recorded (exit 2).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ldog_tools.recording.bag import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_PERIOD_S, BagError, BagWriter, prepare_bag_dir
from msg_defs.errors import ConfigError, LdogError, check_range

NODE_NAME = "ldog_record"
DISCOVERY_PERIOD_S = 0.1
"""How often the graph is polled for new topics (rosbag2's default polling interval)."""
SPIN_TIMEOUT_S = 0.05
"""Longest wait of one executor turn, so signals and the duration limit are seen promptly."""
RECORD_QOS_DEPTH = 1000
"""Subscription history depth: large, so a slow turn of the recorder does not lose messages."""
DRAIN_QUIET_S = 0.05
"""At shutdown, stop taking messages after a turn this long brings none."""
DRAIN_MAX_S = 1.0
"""At shutdown, never spend longer than this taking already-delivered messages."""
STATS_FILE = "record_stats.json"
IGNORED_TOPICS = ("/rosout", "/parameter_events")
"""Topics left out of discovery unless named with ``--topics``."""
LATCHED_SUFFIX = "@latched"
EXPECTED_OFFER_DEPTH = 10
"""Depth written as the offered QoS of an ``--expect``-ed topic (its publisher's is not known yet)."""
LOST_LOG_THROTTLE_S = 1.0
"""At most one warning per this many seconds about messages the middleware lost."""
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


@dataclass(frozen=True)
class RecordOptions:
    """What to record and where. ``topics`` empty and ``regex`` None mean every topic."""

    out: Path
    topics: tuple[str, ...] = ()
    regex: str | None = None
    exclude: str | None = None
    flush_period_s: float = DEFAULT_FLUSH_PERIOD_S
    max_duration_s: float | None = None
    discovery_period_s: float = DISCOVERY_PERIOD_S
    chunk_size: int = DEFAULT_CHUNK_SIZE
    expect: dict[str, str] = field(default_factory=dict)
    """Topics to subscribe to at once, before any publisher exists: ``{topic: type}``; a type
    ending in ``@latched`` is subscribed reliable + transient-local, else reliable + volatile."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for topic, type_name in self.expect.items():
            if not topic.startswith("/") or type_name.count("/") != 2:
                raise ConfigError(f"--expect {topic}={type_name}: need an absolute topic and a type pkg/msg/Type")
        object.__setattr__(self, "topics", tuple(self.topics))
        check_range("flush_period_s", self.flush_period_s, 0.0, low_open=True)
        check_range("discovery_period_s", self.discovery_period_s, 0.0, low_open=True)
        if self.max_duration_s is not None:
            check_range("max_duration_s", self.max_duration_s, 0.0, low_open=True)
        if self.chunk_size <= 0:
            raise ConfigError(f"chunk_size={self.chunk_size} must be > 0")
        bad = [t for t in self.topics if not t.startswith("/")]
        if bad:
            raise ConfigError(f"topics must be absolute names (start with '/'): {', '.join(bad)}")
        for name in ("regex", "exclude"):
            pattern = getattr(self, name)
            if pattern is not None:
                try:
                    re.compile(pattern)
                except re.error as exc:
                    raise ConfigError(f"--{name} {pattern!r} is not a valid regular expression: {exc}") from exc

    def selects(self, topic: str) -> bool:
        """True if ``topic`` is to be recorded."""
        if self.exclude is not None and re.search(self.exclude, topic):
            return False
        if topic in self.topics or topic in self.expect:
            return True
        if self.regex is not None:
            return re.search(self.regex, topic) is not None
        return not self.topics and topic not in IGNORED_TOPICS


@dataclass
class RecordStats:
    """Per-topic counts: received by the subscription, written to the bag, dropped on the way."""

    received: Counter = field(default_factory=Counter)
    written: Counter = field(default_factory=Counter)
    dropped: Counter = field(default_factory=Counter)
    lost: Counter = field(default_factory=Counter)
    """Messages of a stream topic the middleware reports lost before they reached the recorder."""
    superseded: Counter = field(default_factory=Counter)
    """Samples of a latched topic the middleware reports lost: a newer sample replaced each in the
    publisher's keep-last history before it arrived, so the topic's latest value is still recorded
    (e.g. the sim's height map, published again whenever a subscriber joins)."""
    started: float = field(default_factory=time.monotonic)
    stopped: float | None = None

    @property
    def duration_s(self) -> float:
        return (self.stopped or time.monotonic()) - self.started

    def as_dict(self) -> dict[str, Any]:
        total_written = sum(self.written.values())
        return {
            "received": sum(self.received.values()), "written": total_written,
            "dropped": sum(self.dropped.values()), "lost": sum(self.lost.values()),
            "superseded": sum(self.superseded.values()),
            "duration_s": round(self.duration_s, 3),
            "rate_msgs_per_s": round(total_written / self.duration_s, 1) if self.duration_s > 0 else 0.0,
            "topics": {t: {"received": self.received[t], "written": self.written[t],
                           "dropped": self.dropped[t], "lost": self.lost[t], "superseded": self.superseded[t]}
                       for t in sorted(self.received)},
        }

    def line(self) -> str:
        d = self.as_dict()
        return (f"{NODE_NAME}: stats topics={len(d['topics'])} received={d['received']} written={d['written']} "
                f"dropped={d['dropped']} lost={d['lost']} superseded={d['superseded']} duration={d['duration_s']:.1f}s "
                f"rate={d['rate_msgs_per_s']} msg/s")


def is_latched(offers: list[Any]) -> bool:
    """True if every publisher offers transient-local durability: a latched, latest-value topic."""
    from rclpy.qos import DurabilityPolicy

    return bool(offers) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)


def adapt_qos(offers: list[Any]) -> Any:
    """The subscription QoS that matches every offer (rosbag2's ``adapt_request_to_offers``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(offers) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = is_latched(offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_QOS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def expected_subscription(topic: str, type_spec: str) -> tuple[str, str, list[Any]]:
    """(topic, type, [offered QoS]) for a topic named in ``--expect`` (no publisher needed)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    latched = type_spec.endswith(LATCHED_SUFFIX)
    type_name = type_spec.removesuffix(LATCHED_SUFFIX)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=EXPECTED_OFFER_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    return topic, type_name, [qos]


class Recorder:
    """Records the topics ``options`` selects on ``node`` (or on a new node in ``context``).

    Spin the node with any executor; call :meth:`close` to finish the bag.
    """

    def __init__(self, node_or_context: Any, options: RecordOptions, writer: BagWriter | None = None) -> None:
        from rclpy.node import Node

        self._own_node = not isinstance(node_or_context, Node)
        self.node = Node(NODE_NAME, context=node_or_context) if self._own_node else node_or_context
        self.options = options
        self.writer = writer or BagWriter(options.out, chunk_size=options.chunk_size,
                                          flush_period_s=options.flush_period_s)
        self.stats = RecordStats()
        self._subscriptions: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self.closed = False
        self.error: str | None = None
        """Why recording stopped early (a storage failure), or None."""
        self._discovery_timer = self.node.create_timer(options.discovery_period_s, self.discover)
        self._flush_timer = self.node.create_timer(options.flush_period_s, self._flush)
        for topic, type_name in options.expect.items():
            self._subscribe(*expected_subscription(topic, type_name))
        self.discover()

    @property
    def logger(self) -> Any:
        return self.node.get_logger()

    @property
    def topics(self) -> list[str]:
        return sorted(self._subscriptions)

    @property
    def expired(self) -> bool:
        """True once ``max_duration_s`` has passed."""
        limit = self.options.max_duration_s
        return limit is not None and self.stats.duration_s >= limit

    def discover(self) -> list[str]:
        """Subscribe to selected topics that have publishers now; returns the new ones."""
        if self.closed:
            return []
        new = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions or topic in self._skipped or not self.options.selects(topic):
                continue
            offers = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not offers:
                continue  # no publisher yet: its QoS decides ours, so wait for it
            if len(types) != 1:
                self.logger.warning(f"{topic} has several types {types}; not recorded")
                self._skipped.add(topic)
                continue
            if self._subscribe(topic, types[0], offers):
                new.append(topic)
        return new

    def _subscribe(self, topic: str, type_name: str, offers: list[Any]) -> bool:
        from rclpy.event_handler import SubscriptionEventCallbacks

        from ldog_tools.recording.bag import message_class

        try:
            msg_type = message_class(type_name)
            self.writer.add_topic(topic, type_name, offers)
        except BagError as exc:
            self.logger.error(f"{topic} not recorded: {exc}")
            self._skipped.add(topic)
            return False
        latched = is_latched(offers)
        events = SubscriptionEventCallbacks(message_lost=lambda status, t=topic: self._on_lost(t, status, latched))
        self._subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, self._make_callback(topic), adapt_qos(offers), raw=True, event_callbacks=events)
        self.stats.received[topic] += 0
        self.logger.info(f"recording {topic} [{type_name}] from {len(offers)} publisher(s)")
        return True

    def _make_callback(self, topic: str) -> Any:
        received, written, dropped, write = self.stats.received, self.stats.written, self.stats.dropped, \
            self.writer.write

        def on_message(data: bytes) -> None:
            stamp = time.time_ns()
            received[topic] += 1
            if self.error is not None:
                dropped[topic] += 1
                return
            try:
                write(topic, data, stamp)
            except OSError as exc:
                dropped[topic] += 1
                self._fail(exc)
                return
            except (BagError, ValueError) as exc:
                dropped[topic] += 1
                if dropped[topic] == 1:
                    self.logger.error(f"dropping messages of {topic}: {exc}")
                return
            written[topic] += 1

        return on_message

    def _fail(self, exc: OSError) -> None:
        """A storage failure: stop writing, keep what is on disk, say so once."""
        if self.error is None:
            self.error = f"cannot write {self.writer.path}: {exc.strerror or exc}"
            self.logger.error(f"{self.error}; recording stops, the bag keeps every chunk flushed before "
                              f"({self.writer.flush_count} flushes)")

    def _flush(self) -> None:
        if self.error is not None or self.writer.closed:
            return
        try:
            self.writer.flush()
        except OSError as exc:
            self._fail(exc)

    def _on_lost(self, topic: str, status: Any, latched: bool) -> None:
        if latched:  # the newer sample that replaced it arrives (or has arrived): nothing to warn about
            self.stats.superseded[topic] += int(status.total_count_change)
            return
        self.stats.lost[topic] += int(status.total_count_change)
        self.logger.warning(f"the middleware lost {self.stats.lost[topic]} message(s) of {topic} so far: a "
                            "publisher's history overflowed while this recorder fell behind",
                            throttle_duration_sec=LOST_LOG_THROTTLE_S)

    def close(self) -> RecordStats:
        """Stop recording, finish the bag (``metadata.yaml``) and write ``record_stats.json``."""
        if self.closed:
            return self.stats
        self.closed = True
        self.stats.stopped = time.monotonic()
        for sub in self._subscriptions.values():
            self.node.destroy_subscription(sub)
        self.node.destroy_timer(self._discovery_timer)
        self.node.destroy_timer(self._flush_timer)
        try:
            self.writer.close()
        except OSError as exc:
            self._fail(exc)
        stats = self.stats.as_dict() | {"bag": str(self.writer.path), "flushes": self.writer.flush_count,
                                        "error": self.error}
        try:
            (self.writer.directory / STATS_FILE).write_text(json.dumps(stats, indent=2) + "\n")
        except OSError as exc:
            self.logger.error(f"cannot write {STATS_FILE}: {exc.strerror or exc}; stats: {json.dumps(stats)}")
        if self._own_node:
            self.node.destroy_node()
        return self.stats


def _parse_expect(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        topic, sep, type_name = item.partition("=")
        if not sep:
            raise ConfigError(f"--expect {item!r}: write TOPIC=pkg/msg/Type (append {LATCHED_SUFFIX} for latched)")
        out[topic] = type_name
    return out


def parse_args(argv: list[str] | None) -> RecordOptions:
    parser = argparse.ArgumentParser(prog="ldog_record", description=__doc__.splitlines()[0])
    parser.add_argument("--out", "-o", required=True, help="new bag directory (must not exist or be empty)")
    parser.add_argument("--topics", nargs="+", default=[], metavar="T", help="topics to record")
    parser.add_argument("--regex", "-e", help="also record topics matching this regular expression")
    parser.add_argument("--exclude", "-x", help="never record topics matching this regular expression")
    parser.add_argument("--flush-period", type=float, default=DEFAULT_FLUSH_PERIOD_S, metavar="S",
                        help="write the open chunk out at least this often (seconds)")
    parser.add_argument("--max-duration", type=float, default=None, metavar="S", help="stop after S seconds")
    parser.add_argument("--discovery-period", type=float, default=DISCOVERY_PERIOD_S, metavar="S")
    parser.add_argument("--expect", action="append", default=[], metavar="TOPIC=TYPE",
                        help=f"subscribe at once, before a publisher exists (TYPE{LATCHED_SUFFIX} for latched)")
    args, _ros_args = parser.parse_known_args(argv)
    return RecordOptions(out=Path(args.out), topics=tuple(args.topics), regex=args.regex, exclude=args.exclude,
                         flush_period_s=args.flush_period, max_duration_s=args.max_duration,
                         discovery_period_s=args.discovery_period, expect=_parse_expect(args.expect))


def drain(executor: Any, recorder: Recorder) -> None:
    """Take what the middleware already delivered: spin until a turn brings nothing new."""
    deadline = time.monotonic() + DRAIN_MAX_S
    while time.monotonic() < deadline:
        before = sum(recorder.stats.received.values())
        executor.spin_once(timeout_sec=DRAIN_QUIET_S)
        if sum(recorder.stats.received.values()) == before:
            return


def run(options: RecordOptions) -> int:
    """Record in this process until a signal or ``max_duration_s``; returns the exit code."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from msg_defs.runner import StopFlag

    stop = StopFlag()
    stop.install()
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    recorder = None
    try:
        recorder = Recorder(context, options)
        executor = EventsExecutor(context=context)
        executor.add_node(recorder.node)
        recorder.logger.info(f"recording to {recorder.writer.path}")
        while stop.signal is None and not recorder.expired and context.ok() and recorder.error is None:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        if recorder.error is None:
            drain(executor, recorder)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if recorder is not None:
            stats = recorder.close()
            print(stats.line(), flush=True)
            print(f"{NODE_NAME}: wrote {recorder.writer.directory}", flush=True)
        rclpy.try_shutdown(context=context)
    if recorder is not None and recorder.error is not None:
        print(f"{NODE_NAME}: error: {recorder.error}; the bag holds what was flushed before", file=sys.stderr,
              flush=True)
        return EXIT_FAILURE
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ldog_record``; exit code 2 for bad options or an unusable output folder."""
    try:
        options = parse_args(sys.argv[1:] if argv is None else argv)
        prepare_bag_dir(options.out)
    except (ConfigError, BagError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    try:
        return run(options)
    except LdogError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
