"""Per-tick cost of an in-process Table I trial, stage by stage (no asserts; numbers vary with load).

One trial (LG-F/ID, 1 cm obstacle, seed 0: it walks to the goal) is stepped the way
``ldog_tools.bringup.batch.run_walk`` steps it, timing each stage of every tick: the plan sample,
the foot-target correction, the whole-body desired state (IK and rates), the control law
(eq. 6 with the ID of eqs. 3-7) and the simulator step, of which PyBullet's own
``stepSimulation`` calls are the floor no Python change can remove. Prints medians (µs)
and each stage's share of the tick, and the loop's ticks/s next to that floor's.
Run: ``.venv/bin/python bench/bench_trial.py [ticks]``.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pybullet as pb

from ldog_common.robot_model import load_robot
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_control.desired_state import whole_body_desired
from ldog_planner.node_keys import default_start_delay
from ldog_sim.physics import LittleDogSim
from ldog_sim.sim_config import SimConfig
from ldog_tools.bringup.batch import default_controller_params, initial_plan
from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import Trial, trial_spec

DEFAULT_TICKS = 4000
VARIANT = "LG-F/ID"
HEIGHT_CM = 1.0
NS_PER_US = 1e3
STAGES = ("plan sample", "foot targets", "desired state", "control law", "sim step")


def main(ticks: int = DEFAULT_TICKS) -> None:
    cfg = ExperimentConfig.load()
    spec = trial_spec(Trial("table1", VARIANT, 0, height_cm=HEIGHT_CM), cfg)
    robot = load_robot()
    sim = LittleDogSim(SimConfig(**spec["sim"]), robot)
    s = sim.reset()
    plan = initial_plan(sim, s.q, tuple(spec["goal"]), robot)
    ctrl = WholeBodyController(robot, ControllerConfig.from_params(default_controller_params() | {"variant": VARIANT}))
    ctrl.set_plan(plan, s.t + default_start_delay())
    law, data = ctrl.law, ctrl.data
    clock = time.perf_counter_ns
    samples = np.zeros((ticks, len(STAGES)))
    physics = np.zeros(ticks)
    original_step = pb.stepSimulation

    def timed_step(*args, **kwargs):
        t0 = clock()
        out = original_step(*args, **kwargs)
        timed_step.ns += clock() - t0
        return out

    timed_step.ns = 0
    pb.stepSimulation = timed_step
    try:
        wall0 = clock()
        for k in range(ticks):
            t0 = clock()
            target = ctrl.target(s.t, s.q)
            t1 = clock()
            target = ctrl.adapt_feet(target, s.t, s.q, s.foot_forces)
            t2 = clock()
            q_d, v_d, a_d = whole_body_desired(robot, data, target, ctrl._q_guess)
            ctrl._q_guess = q_d[7:]
            t3 = clock()
            terms = law.compute(s.q, s.v, q_d, v_d, a_d, target.stance, s.foot_forces)
            t4 = clock()
            timed_step.ns = 0
            s = sim.step(terms.tau_total)
            t5 = clock()
            samples[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
            physics[k] = timed_step.ns
            if s.fallen:
                samples, physics = samples[:k + 1], physics[:k + 1]
                break
        wall = (clock() - wall0) / 1e9
    finally:
        pb.stepSimulation = original_step
        sim.close()
    n = len(samples)
    med = np.median(samples, axis=0) / NS_PER_US
    total = float(np.median(samples.sum(axis=1))) / NS_PER_US
    floor = float(np.median(physics)) / NS_PER_US
    print(f"{VARIANT}, {HEIGHT_CM:g} cm obstacle, {n} ticks ({n * sim.config.control_period:.1f} s of sim time)")
    print(f"{'stage':16s} {'median µs':>10s} {'share':>7s}")
    for name, m in zip(STAGES, med, strict=True):
        print(f"{name:16s} {m:10.1f} {m / total:7.1%}")
    print(f"{'tick (median)':16s} {total:10.1f}")
    print(f"{'  of which stepSimulation':26s} {floor:.1f} µs ({floor / total:.0%} of the tick)")
    print(f"loop: {n / wall:.0f} ticks/s; PyBullet alone would allow {1e6 / floor:.0f} ticks/s "
          f"(loop / floor = {(n / wall) / (1e6 / floor):.2f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_TICKS)
