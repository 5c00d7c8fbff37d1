"""Closed loop on a rough course with an unperceived obstacle (the `make demo` setting), in-process.

LG-F/ID walks `logs` (three perceived logs 3-4 cm high) with an unperceived 1 cm box under
its left feet before the first log, and must reach the goal without a fall. With ``servo: host``
it does; with the on-board servo (the default) it falls near the third log (a stance foot on a log,
lightly loaded, slides off; docs/results.md): that case is a strict expected failure, so the test
reports when it starts to pass. The same walk with eq. (4)'s own force split
(``force_distribution: min_torque``) is the comparison docs/method.md quotes; it is not asserted here
(it falls at about 0.5 m).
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


@pytest.mark.parametrize("servo", ["host", pytest.param("onboard", marks=pytest.mark.xfail(
    strict=True, reason="falls near the third log with the 100 Hz host (docs/results.md)"))])
def test_lg_fid_crosses_logs_with_an_unperceived_obstacle(servo):
    opts = replace(DEMO, servo=servo)
    sim = SimConfig.from_params(opts.sim_params() | {"duration": 0.0})
    rec = run_walk(sim, opts.controller, goal=opts.goal, controller_overrides={"servo": servo})
    n = rec.numbers
    print(f"logs + 1 cm box, LG-F/ID, servo {servo}: {n['outcome']}, {n['distance_m']:.3f} m in "
          f"{n['sim_time_s']:.1f} s, foothold error {n['foothold_error_mm_mean']:.2f} mm mean / "
          f"{n['foothold_error_mm_max']:.2f} max, min margin {n['min_stability_margin_mm']:.1f} mm, "
          f"feed-forward {n['feedforward_share']:.2f}")
    assert rec.outcome == "goal", n
    assert n["distance_m"] > 1.5
    assert n["foothold_error_mm_mean"] < MAX_FOOTHOLD_ERROR_MM
