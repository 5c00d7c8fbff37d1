"""Closed loop on rough courses (the `make demo` setting: sensor noise, no jitter), in-process.

LG-F/ID must cross `steps` (two 5 cm steps up to a 10 cm platform and down) with either servo
setting: the planner keeps the legs off the steps' edges (docs/method.md#planner). It must walk
up and down `slope` (a 10-degree ramp, 7.9 cm up) with the on-board servo.

It walks `logs` (three perceived logs 3-4 cm high) with an unperceived 1 cm box under its left
feet before the first log, with both settings (the `make demo` walk). The plan puts a front foot on
the second log's top, 5 mm before its crest; there the anchor of the lightly loaded foot must
catch up with it slowly after a slip (``anchor_rate_limit``), or each catch-up steps the leg's
reference, the foot springs off and slides further down, and the robot falls at 0.70 m
(docs/method.md#controller, the anchor catching up after a slip).
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from ldog_sim.sim_config import SimConfig
from ldog_tools.bringup.batch import run_walk
from ldog_tools.bringup.walk import WalkOptions

pytestmark = pytest.mark.slow

DEMO = WalkOptions(course="logs", obstacle_height=0.01, controller="LG-F/ID")
MAX_FOOTHOLD_ERROR_MM = 10.0
"""Mean touch-down error allowed (measured 1.8 mm); a walk that reaches the goal with worse
tracking has stepped where it was not meant to."""


def _walk(opts: WalkOptions):
    sim = SimConfig.from_params(opts.sim_params() | {"duration": 0.0})
    rec = run_walk(sim, opts.controller, goal=opts.goal, controller_overrides={"servo": opts.servo})
    n = rec.numbers
    print(f"{opts.course}, LG-F/ID, servo {opts.servo}: {n['outcome']}, {n['distance_m']:.3f} m in "
          f"{n['sim_time_s']:.1f} s, foothold error {n['foothold_error_mm_mean']:.2f} mm mean, "
          f"min margin {n['min_stability_margin_mm']:.1f} mm")
    return rec, n


@pytest.mark.parametrize("servo", ["host", "onboard"])
def test_lg_fid_crosses_steps(servo):
    rec, n = _walk(WalkOptions(course="steps", controller="LG-F/ID", servo=servo))
    assert rec.outcome == "goal", n
    assert n["distance_m"] > 1.6
    assert n["foothold_error_mm_mean"] < MAX_FOOTHOLD_ERROR_MM


def test_lg_fid_walks_up_and_down_the_slope():
    # the 10-degree ramp is a height field: the feet's friction on it must be read with the sign
    # Bullet reports for concave shapes (docs/method.md), or the force control pushes the feet off it
    rec, n = _walk(WalkOptions(course="slope", controller="LG-F/ID"))
    assert rec.outcome == "goal", n
    assert n["distance_m"] > 1.7
    assert n["foothold_error_mm_mean"] < MAX_FOOTHOLD_ERROR_MM


@pytest.mark.parametrize("servo", ["host", "onboard"])
def test_lg_fid_crosses_logs_with_an_unperceived_obstacle(servo):
    rec, n = _walk(replace(DEMO, servo=servo))
    assert rec.outcome == "goal", n
    assert n["distance_m"] > 1.5
    assert n["foothold_error_mm_mean"] < MAX_FOOTHOLD_ERROR_MM
