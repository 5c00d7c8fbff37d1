"""Lockstep loop speed: separate processes vs the bare ping-pong ceiling, recorder cost, composed.

All figures are measured side by side in this one run (medians of REPEATS); nothing is
asserted. The loop figures come from ``ldog_walk`` runs on ``flat`` (sim + planner +
controller [+ recorder]): control ticks per wall second while walking.
"""

from __future__ import annotations

import json
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ldog_tools.processes import NodeProcess, private_domain_id, ros_env

HERE = Path(__file__).parent
REPEATS = 3
PING_ROUND_TRIPS = 3000
WALK_SECONDS = 4.0


def pingpong() -> float:
    domain = private_domain_id()
    with tempfile.TemporaryDirectory() as tmp:
        echo = NodeProcess("echo", [sys.executable, str(HERE / "pingpong.py"), "echo"], domain, Path(tmp))
        try:
            out = subprocess.run([sys.executable, str(HERE / "pingpong.py"), "ping", str(PING_ROUND_TRIPS)],
                                 env=ros_env(domain),
                                 capture_output=True, text=True, timeout=300, check=True).stdout
        finally:
            echo.stop()
    return float(re.search(r"round_trips_per_s ([\d.]+)", out).group(1))


def walk(*flags: str) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        subprocess.run([str(Path(sys.executable).parent / "ldog_walk"), "--course", "flat", "--duration",
                        str(WALK_SECONDS), "--no-report", "--out", str(out), *flags],
                       capture_output=True, text=True, timeout=600, check=False)
        return float(json.loads((out / "result.json").read_text())["ticks_per_second"])


def main() -> None:
    rows = {
        "bare ping-pong, 2 processes (ceiling)": [pingpong() for _ in range(REPEATS)],
        "walk, separate processes, recorder on": [walk() for _ in range(REPEATS)],
        "walk, separate processes, no recorder": [walk("--no-record") for _ in range(REPEATS)],
        "walk, composed (one process), recorder on": [walk("--composed") for _ in range(REPEATS)],
    }
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"{'loop':45s} {'median /s':>10s}   runs")
    for k, v in rows.items():
        print(f"{k:45s} {med[k]:10.0f}   {', '.join(f'{x:.0f}' for x in v)}")
    names = list(rows)
    ceiling, rec, norec, comp = (med[n] for n in names)
    print(f"separate / ceiling         {norec / ceiling:.2f}  (goal >= 0.8)")
    print(f"recorder cost              {100 * (1 - rec / norec):.1f} %  (goal <= 10 %)")
    print(f"composed                   {comp:.0f} ticks/s  (goal >= 5000)")


if __name__ == "__main__":
    main()
