"""Node processes: isolated DDS domains, start with logs, stop SIGINT -> SIGTERM -> SIGKILL."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
from pathlib import Path

from msg_defs.resources import config_path

VENV_BIN = Path(sys.executable).parent
MAX_DOMAIN_ID = 101
"""Highest ROS_DOMAIN_ID whose DDS ports fit the default Linux port range."""
GRACE_SECONDS = 5.0
UDP_LOCALHOST_PROFILE = "fastdds_udp_localhost.xml"
"""The Fast DDS profile in ``config/`` that keeps every participant on UDP over 127.0.0.1."""


def udp_localhost_env() -> dict[str, str]:
    """Environment under which Fast DDS talks UDP over loopback only, without shared memory.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` makes rmw_fastrtps add its own shared-memory and UDP
    transports whatever a profile or ``FASTDDS_BUILTIN_TRANSPORTS`` says; ``SYSTEM_DEFAULT`` leaves
    the transports to the profile, which also keeps discovery on this host.
    """
    return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
            "FASTRTPS_DEFAULT_PROFILES_FILE": str(config_path(UDP_LOCALHOST_PROFILE))}


def private_domain_id(rng: random.Random | None = None) -> int:
    """A domain id for one run (1..100); runs on one machine should not share one."""
    return (rng or random.SystemRandom()).randint(1, MAX_DOMAIN_ID - 1)


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment of a node process: its own domain, discovery on this machine only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    return env


class NodeProcess:
    """One node process with its log file."""

    def __init__(self, name: str, argv: list[str], domain_id: int, log_dir: Path) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        exe = argv[0] if os.path.isabs(argv[0]) else str(VENV_BIN / argv[0])
        with open(self.log_path, "w") as log:
            self.popen = subprocess.Popen([exe, *argv[1:]], env=ros_env(domain_id), stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def wait(self, timeout: float | None = None) -> int:
        return self.popen.wait(timeout=timeout)

    def send_signal(self, sig: int) -> None:
        self.popen.send_signal(sig)

    @property
    def returncode(self) -> int | None:
        return self.popen.returncode

    def log(self, tail: int | None = None) -> str:
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return text if tail is None else text[-tail:]

    def kill(self) -> None:
        """SIGKILL at once (fault injection)."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGKILL)
            self.popen.wait()

    def stop(self, grace: float = GRACE_SECONDS) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each after ``grace`` s; the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.popen.poll() is not None:
                break
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                continue
        return self.popen.wait()


def ros_args(params: dict) -> list[str]:
    """``--ros-args -p name:=value ...`` for a parameter mapping."""
    out = ["--ros-args"]
    for name, value in params.items():
        text = ("true" if value else "false") if isinstance(value, bool) else str(value)
        out += ["-p", f"{name}:={text}"]
    return out
