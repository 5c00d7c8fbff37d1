"""Run nodes: one executor, waiting with ``EventsExecutor.spin_once`` (never ``spin``).

In these rclpy wheels ``EventsExecutor.spin()`` burns a core and fires nothing, so
every process loops on ``spin_once(timeout)`` until its nodes say they are done or the
context shuts down (SIGINT/SIGTERM). Used by every entry point and by composed runs.
"""

from __future__ import annotations

import gc
import signal
import sys
import threading
from collections.abc import Callable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from msg_defs.errors import LdogError
from msg_defs.resources import node_parameters

SPIN_TIMEOUT = 0.1
"""Longest wait (s) between checks of the stop condition."""
EXIT_OK, EXIT_CONFIG = 0, 2


def log_final(node: Node, text: str) -> None:
    """Log a closing line, also after the context has shut down (then to stderr)."""
    if rclpy.ok(context=node.context):
        node.get_logger().info(text)
    else:
        print(f"[{node.get_name()}] {text}", file=sys.stderr)


def spin_until(nodes: Sequence[Node], done: Callable[[], bool], executor: EventsExecutor | None = None) -> None:
    """Process callbacks of ``nodes`` until ``done()`` or shutdown."""
    executor = executor or EventsExecutor(context=nodes[0].context)
    for node in nodes:
        executor.add_node(node)
    try:
        while rclpy.ok(context=nodes[0].context) and not done():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok(context=nodes[0].context):
            raise
        # a callback published while SIGINT/SIGTERM shut the context down: that is the shutdown, not a failure
    finally:
        for node in nodes:
            executor.remove_node(node)


HELP_FLAGS = ("-h", "--help")


class StopFlag:
    """Set by SIGINT/SIGTERM; the spin loop checks it every turn.

    Used instead of rclpy's own handler, which shuts the context down inside the signal and
    so fails a publish that a callback has under way; here the callback finishes, the loop
    ends and the node closes with its summary."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous: dict = {}
        """The handlers ``install`` replaced, by signal number."""

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal = signum

    def install(self) -> None:
        """Take SIGINT and SIGTERM for this flag (``restore`` gives them back); only the main thread
        can, so elsewhere the flag stays unset and the caller's handlers keep the signals."""
        if threading.current_thread() is not threading.main_thread():
            return
        self._previous = {signum: signal.signal(signum, self) for signum in (signal.SIGINT, signal.SIGTERM)}

    def restore(self) -> None:
        """The handlers from before ``install``."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def __enter__(self) -> StopFlag:
        """``with StopFlag() as stop:`` holds the signals for the block, whatever ends it."""
        self.install()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.restore()


def wants_help(args: Sequence[str] | None) -> bool:
    """True when ``-h``/``--help`` stands among a program's own arguments (before ``--ros-args``)."""
    argv = list(sys.argv[1:] if args is None else args)
    own = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    return any(a in HELP_FLAGS for a in own)


def node_usage(program: str, description: str, config_file: str) -> str:
    """Usage of a node's entry point: how to set parameters, and each one's default."""
    params = node_parameters(config_file, program)
    width = max(len(name) for name in params)
    lines = [f"usage: {program} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]",
             "", description, "",
             f"parameters (defaults from config/{config_file}.yaml, section '{program}: ros__parameters:'):"]
    lines += [f"  {name:<{width}}  {value!r}" for name, value in params.items()]
    return "\n".join(lines)


def run_node(program: str, make_node: Callable[[], Node], args: list[str] | None = None,
             description: str = "", config_file: str | None = None) -> int:
    """Entry-point body: init, build the node (config errors -> exit 2), spin, shut down.

    ``-h``/``--help`` prints the usage (with the parameters of ``config/<config_file>.yaml``)
    and returns 0 without starting ROS."""
    if wants_help(args):
        try:
            print(node_usage(program, description, config_file) if config_file else
                  f"usage: {program} [-h] [--ros-args ...]\n\n{description}")
        except LdogError as exc:
            print(f"{program}: error: {exc}", file=sys.stderr)
            return EXIT_CONFIG
        return EXIT_OK
    stop = StopFlag()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:  # e.g. a malformed --params-file: one line, not a traceback
        print(f"{program}: error: cannot start: {str(exc).splitlines()[0]}", file=sys.stderr)
        return EXIT_CONFIG
    stop.install()
    try:
        node = make_node()
    except LdogError as exc:
        print(f"{program}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return EXIT_CONFIG
    # what the node built (model, simulator, plans) stays alive to the end: moved out of the collector's
    # generations, a full collection no longer walks it while the loop runs (shorter pauses per tick)
    gc.freeze()
    try:
        spin_until([node], lambda: stop.signal is not None or getattr(node, "done", False))
        return int(getattr(node, "exit_code", EXIT_OK))
    finally:
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()
        rclpy.try_shutdown()
