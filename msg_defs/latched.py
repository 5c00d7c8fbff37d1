"""A latched publisher that also sends its last message again whenever a subscriber joins.

Transient-local durability alone should hand a late subscriber the last message, but a
restarted planner over UDP was seen to never receive the sim's (large) height map that
way. Publishing the same message again on every new match costs a copy
per join; subscribers that already had it see a duplicate (the controller ignores a plan
it already runs; the recorder counts a copy a newer one replaced as ``superseded``).
"""

from __future__ import annotations

from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node

from msg_defs import contract


class LatchedPublisher:
    """``publish`` like a publisher; the last message goes out again on each new subscription."""

    def __init__(self, node: Node, msg_type: Any, topic: str) -> None:
        self._last: Any = None
        self.publisher = node.create_publisher(msg_type, topic, contract.latched_qos(),
                                               event_callbacks=PublisherEventCallbacks(matched=self._on_matched))

    def publish(self, msg: Any) -> None:
        self._last = msg
        self.publisher.publish(msg)

    def republish(self) -> None:
        """Send the last message again (nothing if none was published yet)."""
        if self._last is not None:
            self.publisher.publish(self._last)

    def _on_matched(self, info: Any) -> None:
        if info.current_count_change > 0:
            self.republish()
