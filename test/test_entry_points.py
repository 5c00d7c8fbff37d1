"""Every console script of setup.py resolves, and ``--help`` prints a usage and starts nothing.

The scripts are read from setup.py's source (not hard-coded here), so a new one is checked too.
"Starts nothing" is observed: the help run of a node joins no ROS graph, which a listener on
the same private domain would see as a node name.
"""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_util import fresh_domain_id

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
HELP_TIMEOUT = 60.0
POLL_PERIOD = 0.05
NODE_SCRIPTS = {"ldog_sim": "sim", "ldog_controller": "controller", "ldog_planner": "planner"}
"""Node entry points and the config file whose parameters their help lists."""


def console_scripts() -> dict[str, str]:
    """``name -> module:function`` of setup.py's console_scripts."""
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    specs = [ast.literal_eval(v) for v in value.elts]
                    return {s.split("=")[0].strip(): s.split("=")[1].strip() for s in specs}
    raise AssertionError("setup.py declares no console_scripts")


SCRIPTS = console_scripts()


def test_setup_declares_the_documented_scripts() -> None:
    assert {"ldog_walk", "ldog_experiment", "ldog_report", *NODE_SCRIPTS} <= set(SCRIPTS)


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_entry_point_resolves(name: str) -> None:
    module, func = SCRIPTS[name].split(":")
    assert callable(getattr(importlib.import_module(module), func)), SCRIPTS[name]
    assert (VENV_BIN / name).is_file(), f"{name} is not installed in {VENV_BIN} (make setup)"


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_prints_usage_and_exits_zero(name: str) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    done = subprocess.run([str(VENV_BIN / name), "--help"], capture_output=True, text=True, env=env,
                          timeout=HELP_TIMEOUT, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith(f"usage: {name}") or f"usage: {name}" in done.stdout.splitlines()[0], done.stdout
    if name in NODE_SCRIPTS:
        # the node's own parameters with their defaults, from its config file
        from msg_defs.resources import node_parameters

        params = node_parameters(NODE_SCRIPTS[name], name)
        listed = {line.split()[0] for line in done.stdout.splitlines() if line.startswith("  ")}
        assert set(params) <= listed, sorted(set(params) - listed)


@pytest.mark.ros
@pytest.mark.parametrize("name", sorted(NODE_SCRIPTS))
def test_node_help_joins_no_ros_graph(name: str) -> None:
    """While ``--help`` runs, a listener on the same domain never sees the node."""
    import rclpy

    domain = fresh_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        listener = rclpy.create_node("help_listener", context=context)
        proc = subprocess.Popen([str(VENV_BIN / name), "--help"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
        seen: set[str] = set()
        deadline = time.monotonic() + HELP_TIMEOUT
        while proc.poll() is None and time.monotonic() < deadline:
            seen |= set(listener.get_node_names())
            time.sleep(POLL_PERIOD)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
            pytest.fail(f"{name} --help still ran after {HELP_TIMEOUT} s (it started the node)")
        seen |= set(listener.get_node_names())
        assert proc.returncode == 0
        assert name not in seen, seen
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize(("outcome", "code"), [("goal", 0), ("fell", 1), ("time_limit", 1), ("error", 3),
                                                ("interrupted", 3)])
def test_ldog_walk_exit_status_tells_a_result_from_a_failed_run(outcome, code, monkeypatch, tmp_path, capsys):
    """``make demo`` accepts 0 and 1 (a walk that falls is a result) and fails on 3 (the run broke)."""
    from ldog_tools.bringup import walk as walk_module

    result = walk_module.WalkResult(outcome, 0.5, 10.0, 5.0, 1000, 200.0, 2.0, 0, 0, (0.5, 0.0, 0.15), False, 7)
    monkeypatch.setattr(walk_module, "walk", lambda opts: result)
    assert walk_module.main(["--course", "flat", "--no-record", "--out", str(tmp_path / "run")]) == code
    assert f"outcome            {outcome}" in capsys.readouterr().out


def test_ldog_walk_turns_a_signal_into_an_interrupted_walk_and_restores_the_handlers() -> None:
    """A stop signal ends the wait as KeyboardInterrupt (the runners' "interrupted"), also when the
    executor's wait broke with an error because of it; without a signal the error propagates."""
    import signal as signals

    from ldog_tools.bringup.walk import _Graph
    from msg_defs.runner import StopFlag

    class BrokenWait:
        def spin_once(self, timeout_sec: float) -> None:
            raise RuntimeError("the executor's wait failed")

    before = signals.getsignal(signals.SIGINT)
    with StopFlag() as stop:
        assert signals.getsignal(signals.SIGINT) is stop
        graph = _Graph(None, BrokenWait(), stop)
        with pytest.raises(RuntimeError, match="wait failed"):
            graph.spin()
        stop(signals.SIGINT, None)
        with pytest.raises(KeyboardInterrupt):
            graph.spin()
    assert signals.getsignal(signals.SIGINT) is before


@pytest.mark.ros
@pytest.mark.slow
def test_an_unexpected_error_in_ldog_walk_leaves_no_node_process_running(monkeypatch, tmp_path):
    """Whatever ends the walk, its node processes are stopped (a leftover controller would drive
    the next run that draws the same ROS domain)."""
    from ldog_tools.bringup import processes
    from ldog_tools.bringup import walk as walk_module

    started: list = []
    real_init = processes.NodeProcess.__init__

    def recording_init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        started.append(self)

    def broken_end(*_args, **_kwargs):
        raise RuntimeError("the executor's wait failed")

    import signal as signals

    monkeypatch.setattr(processes.NodeProcess, "__init__", recording_init)
    monkeypatch.setattr(walk_module, "_await_end", broken_end)
    opts = walk_module.parse_args(["--course", "flat", "--no-record", "--no-report", "--out", str(tmp_path / "run")])
    before = signals.getsignal(signals.SIGINT)
    with pytest.raises(RuntimeError, match="wait failed"):
        walk_module.walk(opts)
    assert {p.name for p in started} == {"sim", "planner", "controller"}
    assert all(p.poll() is not None for p in started), [(p.name, p.poll()) for p in started]
    assert signals.getsignal(signals.SIGINT) is before  # the walk's stop flag gave the signal back
