"""Helpers for node integration tests: isolated DDS domains, real processes, deadlines."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable
from pathlib import Path

from ldog_tools.bringup.processes import GRACE_SECONDS, MAX_DOMAIN_ID, VENV_BIN, NodeProcess, ros_env, udp_localhost_env
from ldog_tools.recording.bag import BagError, BagReader

_domain_counter = itertools.count()
LOG_TAIL_CHARS = 3000
__all__ = ["GRACE_SECONDS", "VENV_BIN", "flushed", "flushed_count", "fresh_domain_id", "log_text", "ros_env", "start",
           "stop", "use_udp_localhost", "wait_for"]


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID not used by another test of this pytest run (or, likely, process)."""
    return 1 + (os.getpid() * 7 + next(_domain_counter)) % (MAX_DOMAIN_ID - 1)


def use_udp_localhost(monkeypatch) -> None:
    """This test's probes and node processes talk UDP over loopback, without shared memory.

    A SIGKILLed Fast DDS participant leaves shared-memory state in /dev/shm; a process restarted
    beside it was seen in CI to never receive the sim's height map (eProsima/Fast-DDS#5053).
    """
    for key, value in udp_localhost_env().items():
        monkeypatch.setenv(key, value)


def start(argv: list[str], domain_id: int, log_dir: Path, name: str) -> NodeProcess:
    """Start a node process (an entry point of the venv) with its output in ``log_dir/name.log``."""
    return NodeProcess(name, argv, domain_id, log_dir)


def stop(proc: NodeProcess) -> int:
    return proc.stop()


def log_text(proc: NodeProcess) -> str:
    return proc.log()


def flushed(bag_file: Path, min_bytes: int = 0) -> BagReader | None:
    """A reader of what a live recorder has flushed to ``bag_file`` (a growing file reads as a cut one);
    None while the file is missing, smaller than ``min_bytes`` or not yet readable."""
    if not bag_file.is_file() or bag_file.stat().st_size < min_bytes:
        return None
    try:
        return BagReader(bag_file, require_metadata=False)
    except BagError:
        return None


def flushed_count(bag_file: Path, topic: str, min_bytes: int = 0) -> int:
    """Messages of ``topic`` a live recorder has flushed to ``bag_file`` (see ``flushed``)."""
    reader = flushed(bag_file, min_bytes)
    info = reader.topics.get(topic) if reader is not None else None
    return 0 if info is None else info.count


def wait_for(condition: Callable[[], bool], timeout: float, what: str, poll: Callable[[], None] | None = None,
             procs: tuple[NodeProcess, ...] = ()) -> None:
    """Call ``poll`` (e.g. spin once) until ``condition()`` holds; AssertionError at the deadline.

    Fails early, with the process's log, if one of ``procs`` exits.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        for p in procs:
            if p.poll() is not None:
                raise AssertionError(f"{p.name} exited ({p.poll()}) while waiting for {what}:\n"
                                     f"{p.log(LOG_TAIL_CHARS)}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        if poll is not None:
            poll()
        else:
            time.sleep(0.01)


class GraphProbe:
    """A node of the test's own on a run's domain: subscribe, publish, spin once, close.

    Each probe has its own rclpy Context, so several runs (domains) never mix.
    """

    SPIN_TIMEOUT = 0.05

    def __init__(self, domain_id: int, name: str = "test_probe") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def subscribe(self, msg_type, topic: str, qos, callback) -> None:
        self.node.create_subscription(msg_type, topic, callback, qos)

    def publisher(self, msg_type, topic: str, qos):
        return self.node.create_publisher(msg_type, topic, qos)

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=self.SPIN_TIMEOUT)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
