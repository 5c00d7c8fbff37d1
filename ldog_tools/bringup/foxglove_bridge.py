"""``ldog_foxglove``: watch a live walk in Foxglove without a ROS install (Foxglove WebSocket server).

Subscribes to the viewer's topics (``VIEW_TOPICS``: transforms, robot description, terrain,
obstacle and plan markers, joint states, foot forces) with ``raw=True`` and forwards each
message's CDR bytes unchanged on a Foxglove channel (message encoding ``cdr``, schema encoding
``ros2msg`` with the definition text the recorder writes into bags), so Foxglove decodes them as it
decodes a ROS 2 bag. Open Foxglove, "Open connection", Foxglove WebSocket, ``ws://HOST:PORT``.

Time: the server advertises the ``time`` capability and sends the simulator's ``/clock``, and every
message is logged at the sim time it arrived in, so the viewer's clock and the stamps of ``/tf``
(sim time) agree. Latched topics (``contract.LATCHED_TOPICS``) are subscribed transient-local, and
their last message is logged again whenever a client subscribes to the channel, so a viewer
that connects mid-walk still gets the robot description, the fixed frames and the markers.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any

from foxglove.websocket import ServerListener
from rclpy.node import Node

from ldog_tools.recording.bag import NS_PER_S, message_class, message_definition_text
from msg_defs import contract
from msg_defs.errors import LdogError, check_range

NODE_NAME = "ldog_foxglove"
DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""
DEFAULT_HOST = "127.0.0.1"
"""This machine only; ``--host 0.0.0.0`` serves the network."""
MAX_PORT = 65535
SERVER_NAME = "ldog"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
LATCHED_RESEND_PERIOD = 0.05
"""s (wall): how often latched messages asked for by newly subscribed clients are sent again."""
_T = contract.TOPICS
VIEW_TOPICS: tuple[str, ...] = (_T.tf, _T.tf_static, _T.robot_description, _T.terrain_markers, _T.obstacle_markers,
                                _T.plan_markers, _T.joint_states, _T.foot_forces)
"""What a 3-D view of the walk needs, with the joint and foot-force streams for plots."""


class _Listener(ServerListener):
    """Foxglove server callbacks (called on the server's thread): note latched channels to send again;
    the protocol's other callbacks keep their defaults (do nothing)."""

    def __init__(self, latched: set[str]) -> None:
        self._latched = latched
        self._lock = threading.Lock()
        self._pending: set[str] = set()

    def on_subscribe(self, _client: Any, channel: Any) -> None:
        if channel.topic in self._latched:
            with self._lock:
                self._pending.add(channel.topic)

    def take_pending(self) -> set[str]:
        with self._lock:
            pending, self._pending = self._pending, set()
        return pending


class FoxgloveBridge(Node):
    """Serves ``topics`` on a Foxglove WebSocket server at ``host:port`` (port 0: any free port)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 topics: tuple[str, ...] = VIEW_TOPICS, **node_kwargs) -> None:
        import foxglove
        from foxglove import Channel, Schema
        from foxglove.websocket import Capability
        from rosgraph_msgs.msg import Clock

        super().__init__(NODE_NAME, **node_kwargs)
        latched = {t for t in topics if t in contract.LATCHED_TOPICS}
        self._listener = _Listener(latched)
        self._sim_ns = 0
        """Sim time (ns) of the latest /clock: the log time of what arrives now."""
        self._last: dict[str, bytes] = {}
        """The last message of each latched topic, sent again to newly subscribed clients."""
        self.channels: dict[str, Any] = {}
        for topic in topics:
            type_name = contract.TOPIC_TYPES[topic]
            schema = Schema(name=type_name, encoding=SCHEMA_ENCODING,
                            data=message_definition_text(type_name).encode())
            self.channels[topic] = Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING)
            qos = contract.latched_qos() if topic in latched else contract.sensor_qos()
            self.create_subscription(message_class(type_name), topic, self._forward(topic, topic in latched), qos,
                                     raw=True)
        # the server starts once every channel exists, so a client that connects gets them all in
        # its first advertise, never a channel that is still being added
        try:
            self.server = foxglove.start_server(name=SERVER_NAME, host=host, port=port,
                                                capabilities=[Capability.Time], server_listener=self._listener)
        except (RuntimeError, OSError, ValueError) as exc:
            raise LdogError(f"cannot serve Foxglove WebSocket on {host}:{port}: {exc}") from exc
        self.port = self.server.port
        self.create_subscription(Clock, _T.clock, self._on_clock, contract.clock_qos())
        self.create_timer(LATCHED_RESEND_PERIOD, self._resend_latched)
        self.get_logger().info(f"Foxglove WebSocket on ws://{host}:{self.port} serving {len(topics)} topics")

    def _forward(self, topic: str, latched: bool):
        channel = self.channels[topic]

        def on_message(data: bytes) -> None:
            if latched:
                self._last[topic] = data
            channel.log(data, log_time=self._sim_ns)

        return on_message

    def _on_clock(self, msg: Any) -> None:
        self._sim_ns = msg.clock.sec * NS_PER_S + msg.clock.nanosec
        self.server.broadcast_time(self._sim_ns)

    def _resend_latched(self) -> None:
        for topic in self._listener.take_pending():
            data = self._last.get(topic)
            if data is not None:
                self.channels[topic].log(data, log_time=self._sim_ns)

    def close(self) -> None:
        self.server.stop()


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=NODE_NAME, description=__doc__.splitlines()[0],
                                 epilog=f"topics: {' '.join(VIEW_TOPICS)}")
    ap.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default {DEFAULT_PORT}; 0: any)")
    ap.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    return ap


def main(argv: list[str] | None = None) -> int:
    from msg_defs.runner import EXIT_CONFIG, run_node

    args, rest = parser().parse_known_args(sys.argv[1:] if argv is None else argv)
    try:
        check_range("port", args.port, 0, MAX_PORT)
    except LdogError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    started = time.monotonic()
    code = run_node(NODE_NAME, lambda: FoxgloveBridge(args.host, args.port), [NODE_NAME, *rest])
    print(f"{NODE_NAME}: stopped after {time.monotonic() - started:.1f} s", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
