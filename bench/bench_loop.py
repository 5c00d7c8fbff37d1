"""Loop speed of both servo settings: separate processes vs the bare ping-pong and the bare in-process loop.

All figures are measured side by side in this one run (medians of REPEATS); nothing is
asserted. The loops run in rounds, one run of each per round, and the share of the in-process
loop is also given per round: on a host whose speed drifts over minutes, a round's figures
drift together. The walk figures come from ``ldog_walk`` runs on ``flat`` (sim + planner +
controller [+ recorder], each its own process): simulated seconds per wall second while
walking (``real_time_factor`` in ``result.json``). The bare in-process loop steps the sim and
controller cores of the same setting in one Python loop, without ROS. The ping-pong is the
ceiling of one state/command round trip between two processes (per host tick).
"""

from __future__ import annotations

import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ldog_tools.bringup.processes import NodeProcess, private_domain_id, ros_env

HERE = Path(__file__).parent
REPEATS = 5
PING_ROUND_TRIPS = 3000
WALK_SECONDS = 4.0
INPROCESS_SECONDS = 4.0
SERVO_SETTINGS = ("onboard", "host")
GOAL_REAL_TIME = 3.0
GOAL_SHARE_OF_INPROCESS = 0.6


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


def walk(servo: str, *flags: str) -> float:
    """Sim seconds per wall second of an ``ldog_walk`` between processes."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        subprocess.run([str(Path(sys.executable).parent / "ldog_walk"), "--course", "flat", "--duration",
                        str(WALK_SECONDS), "--no-report", "--servo", servo, "--out", str(out), *flags],
                       capture_output=True, text=True, timeout=600, check=False)
        return float(json.loads((out / "result.json").read_text())["real_time_factor"])


def inprocess(servo: str, follow_plan: bool = False) -> float:
    """Sim seconds per wall second of the sim and controller cores in one loop (no ROS).

    The controller sways in place, or with ``follow_plan`` walks the plan of the ``flat`` walk that
    ``walk`` runs (planned before the clock starts, started after the planner node's start delay),
    which is the controller's work per tick between processes.
    """
    from dataclasses import replace

    from ldog_common.robot_model import load_robot
    from ldog_common.terrain import load_course
    from ldog_control.control_law import ControllerConfig
    from ldog_control.controller import WholeBodyController
    from ldog_planner.node_keys import default_start_delay
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.batch import default_controller_params, initial_plan

    config = ControllerConfig.from_params(default_controller_params() | {"servo": servo})
    robot = load_robot()
    sim = LittleDogSim(replace(SimConfig(), control_period=config.control_period), robot)
    ctrl = WholeBodyController(robot, config, sway_amplitude=0.02, sway_period=1.0)
    try:
        s = sim.reset()
        if follow_plan:
            goal = (load_course(sim.config.course).goal_x, 0.0)
            ctrl.set_plan(initial_plan(sim, s.q, goal, robot), s.t + default_start_delay())
        t0 = time.perf_counter()
        while s.t < INPROCESS_SECONDS:
            s = sim.step(ctrl.step(s.t, s.q, s.v, s.foot_forces).command)
        return s.t / (time.perf_counter() - t0)
    finally:
        sim.close()


def measure_round(servo: str) -> dict[str, float]:
    """One run of each loop of a setting, back to back, so that they see the same host."""
    return {f"{servo}: walk, separate processes, recorder on": walk(servo),
            f"{servo}: walk, separate processes, no recorder": walk(servo, "--no-record"),
            f"{servo}: bare in-process loop (cores, no ROS)": inprocess(servo),
            f"{servo}: bare in-process loop, walking the plan": inprocess(servo, True)}


def main() -> None:
    rows: dict[str, list[float]] = {}
    ping = [pingpong() for _ in range(REPEATS)]
    for _ in range(REPEATS):  # rounds: a host whose speed drifts shifts a round's figures together
        for servo in SERVO_SETTINGS:
            for k, x in measure_round(servo).items():
                rows.setdefault(k, []).append(x)
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"bare ping-pong, 2 processes: {statistics.median(ping):.0f} round trips/s "
          f"({', '.join(f'{x:.0f}' for x in ping)})")
    print(f"{'loop (sim seconds per wall second)':55s} {'median':>7s}   runs")
    for k, v in rows.items():
        print(f"{k:55s} {med[k]:7.2f}   {', '.join(f'{x:.2f}' for x in v)}")
    for servo in SERVO_SETTINGS:
        rec, bare, walking = (rows[f"{servo}: {name}"] for name in (
            "walk, separate processes, recorder on", "bare in-process loop (cores, no ROS)",
            "bare in-process loop, walking the plan"))
        shares = [r / b for r, b in zip(rec, bare, strict=True)]
        print(f"{servo}: processes+recorder {statistics.median(rec):.2f}x real time (goal >= {GOAL_REAL_TIME:g} "
              f"for onboard), {statistics.median(rec) / statistics.median(bare):.2f} of the bare in-process loop "
              f"(goal >= {GOAL_SHARE_OF_INPROCESS:g}; per round {', '.join(f'{x:.2f}' for x in shares)}, median "
              f"{statistics.median(shares):.2f}), {statistics.median(rec) / statistics.median(walking):.2f} of it "
              f"walking the plan")


if __name__ == "__main__":
    main()
