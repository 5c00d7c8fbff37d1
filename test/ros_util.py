"""Helpers for node integration tests: isolated DDS domains, real processes, deadlines."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

VENV_BIN = Path(sys.executable).parent
_domain_counter = itertools.count()
MAX_DOMAIN_ID = 101  # highest ROS_DOMAIN_ID whose ports fit the default Linux range
GRACE_SECONDS = 5.0
LOG_TAIL_CHARS = 3000


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID not used by another test of this session (or, likely, process)."""
    return 1 + (os.getpid() * 7 + next(_domain_counter)) % (MAX_DOMAIN_ID - 1)


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment of a node process on its own domain, localhost only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    return env


def start(argv: list[str], domain_id: int, log_dir: Path, name: str) -> subprocess.Popen:
    """Start a node process (an entry point of the venv) with its output in ``log_dir/name.log``."""
    log_dir.mkdir(parents=True, exist_ok=True)
    log = open(log_dir / f"{name}.log", "w")
    exe = argv[0] if os.path.isabs(argv[0]) else str(VENV_BIN / argv[0])
    proc = subprocess.Popen([exe, *argv[1:]], env=ros_env(domain_id), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    proc.log_path = log_dir / f"{name}.log"  # type: ignore[attr-defined]
    return proc


def stop(proc: subprocess.Popen, grace: float = GRACE_SECONDS) -> int:
    """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


def log_text(proc: subprocess.Popen) -> str:
    return Path(proc.log_path).read_text() if hasattr(proc, "log_path") else ""  # type: ignore[attr-defined]


def wait_for(condition: Callable[[], bool], timeout: float, what: str, poll: Callable[[], None] | None = None,
             procs: tuple[subprocess.Popen, ...] = ()) -> None:
    """Call ``poll`` (e.g. spin once) until ``condition()`` holds; AssertionError at the deadline.

    Fails early, with the process's log, if one of ``procs`` exits.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        for p in procs:
            if p.poll() is not None:
                tail = log_text(p)[-LOG_TAIL_CHARS:]
                raise AssertionError(f"process exited ({p.returncode}) while waiting for {what}:\n{tail}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        if poll is not None:
            poll()
        else:
            time.sleep(0.01)
