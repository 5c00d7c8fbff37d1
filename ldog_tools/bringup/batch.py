"""A walk without ROS: sim, planner and controller cores in one loop (fast batch runs).

The same cores the nodes call, wired in the same order: the plan is made from the
perceived height map and the feet of the tick-0 state, and starts ``start_delay`` later;
each tick the controller answers the measured state and the simulator steps. Used by
the experiments and to cross-check the node-based walk.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ldog_common.robot_model import RobotModel, foot_positions, load_robot
from ldog_common.walk_plan import WalkPlan
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_control.node_keys import controller_section
from ldog_planner.node_keys import default_start_delay, planner_params_with
from ldog_planner.plan import PlannerParams, make_plan
from ldog_sim.physics import LittleDogSim
from ldog_sim.sim_config import SimConfig
from ldog_tools.analysis.fall_trace import fall_trace
from ldog_tools.analysis.metrics import feedforward_share, kinematics, plan_tracking_numbers
from ldog_tools.analysis.obstacle_contacts import obstacle_numbers
from msg_defs import contract
from msg_defs.errors import ConfigError
from msg_defs.resources import node_parameters

PLAN_END_MARGIN = 2.0
"""The walk may run this long (s) past the plan's end before it counts as timed out."""
PERIOD_TOLERANCE = 1e-12
"""s: the sim's and the controller's control periods must agree to this."""
PLAN_CACHE_SIZE = 8
"""Plans ``initial_plan`` keeps per process (a sweep needs one per seed and course)."""
_PLANS: OrderedDict[tuple, WalkPlan] = OrderedDict()


@dataclass
class WalkRecord:
    """Arrays of one in-process walk (per control tick) and its outcome."""

    outcome: str
    plan: WalkPlan | None
    plan_start: float
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    """Joint torques: ``servo: host`` the command; ``onboard`` the tick's mean the servo applied."""
    tau_ff: np.ndarray
    """Their feed-forward part: u_ID of the command (host) or the servo's applied u_ff (onboard)."""
    forces: np.ndarray
    forces_predicted: np.ndarray
    q_d: np.ndarray
    error: str = ""
    numbers: dict = field(default_factory=dict)
    obstacle_contacts: list = field(default_factory=list)
    """(t, ((link, normal z), ...)) of each tick the robot touched an unperceived obstacle (ground truth)."""
    leg_contacts: list = field(default_factory=list)
    """The same for each tick a link other than a foot touched the terrain (``SimState.leg_contacts``)."""
    obstacle_revealed_tick: int | None = None
    """``LittleDogSim.obstacle_revealed_tick`` at the end of the walk."""
    plan_t: np.ndarray | None = None
    """The controller's plan time at each tick (it stands still while the controller waits for a late
    touch-down, ``ldog_control.touchdown``); None: ``t - plan_start``."""

    def plan_times(self) -> np.ndarray:
        return self.t - self.plan_start if self.plan_t is None else self.plan_t


def default_planner_params() -> PlannerParams:
    return planner_params_with({})


def default_controller_params() -> dict:
    return controller_section(node_parameters("controller", "ldog_controller"))


def initial_plan(sim: LittleDogSim, q: np.ndarray, goal: tuple[float, float], robot: RobotModel,
                 planner_params: PlannerParams | None = None) -> WalkPlan:
    """The walk plan from the sim's perceived height map and the feet at configuration ``q``.

    Plans are kept per process (``PLAN_CACHE_SIZE``, keyed by the map's contents, the feet,
    the goal and the parameters): the trials of a sweep that share a seed share their start
    state and, the obstacle being unperceived, their plan. Consumers only read a plan.
    """
    feet = foot_positions(robot, robot.data(), q)
    params = planner_params or default_planner_params()
    height_map = sim.perceived_height_map()
    key = (height_map.x0, height_map.y0, height_map.resolution, height_map.heights.shape,
           hashlib.blake2b(height_map.heights.tobytes()).digest(), feet.tobytes(), tuple(map(float, goal)), params)
    plan = _PLANS.get(key)
    if plan is None:
        plan = make_plan(height_map, feet, goal, params)
        _PLANS[key] = plan
        while len(_PLANS) > PLAN_CACHE_SIZE:
            _PLANS.popitem(last=False)
    return plan


def plan_time_limit(plan, start_delay: float) -> float:
    """A walk's default sim-time limit: the plan's end plus ``PLAN_END_MARGIN``."""
    return plan.duration + start_delay + PLAN_END_MARGIN


def run_walk(sim_config: SimConfig, variant: str, goal: tuple[float, float] | None = None,
             controller_overrides: dict | None = None, planner_params: PlannerParams | None = None,
             time_limit: float | None = None, robot: RobotModel | None = None,
             controller_robot: RobotModel | None = None, start_delay: float | None = None,
             push: tuple[float, np.ndarray, float] | None = None,
             on_reveal: Callable[[LittleDogSim], None] | None = None) -> WalkRecord:
    """Walk ``sim_config``'s course with ``variant``; ``controller_robot`` may be a perturbed model.

    ``push`` = (time s, force N in W, duration s) applies an external force to the body.
    ``on_reveal(sim)`` is called once, after the tick at which the sim's hidden obstacle is due to
    enter the world and before it does (``SimConfig.obstacle_reveal_distance``): the walk so far
    does not depend on the obstacle's height, which the call may still change (``shared_prefix``).
    """
    from ldog_common.terrain import load_course

    robot = robot or load_robot()
    sim = LittleDogSim(sim_config, robot)
    try:
        s = sim.reset()
        goal = goal or (load_course(sim_config.course).goal_x, 0.0)
        delay = default_start_delay() if start_delay is None else start_delay
        try:
            plan = initial_plan(sim, s.q, goal, robot, planner_params)
        except Exception as exc:
            return WalkRecord("plan_failed", None, 0.0, *(np.zeros((0,)) for _ in range(8)), error=str(exc))
        params = default_controller_params() | {"variant": variant} | (controller_overrides or {})
        config = ControllerConfig.from_params(params)
        if abs(config.control_period - sim_config.control_period) > PERIOD_TOLERANCE:
            raise ConfigError(f"the sim's control_period={sim_config.control_period} s differs from the controller's "
                              f"{config.servo}_control_period={config.control_period} s (config/controller.yaml)")
        ctrl = WholeBodyController(controller_robot or robot, config)
        onboard = config.servo == "onboard"
        ctrl.set_plan(plan, s.t + delay)
        limit = time_limit if time_limit is not None else plan_time_limit(plan, delay)
        rows = []
        plan_times: list[float] = []
        contacts, leg_contacts = [], []
        outcome = "time_limit"
        while s.t < limit + (ctrl.touchdown.paused_time if time_limit is None else 0.0):  # waits extend the plan
            out = ctrl.step(s.t, s.q, s.v, s.foot_forces)
            ff = out.terms.tau_feedforward if out.terms is not None else np.zeros(12)
            fp = out.terms.contact_forces_predicted if out.terms is not None else np.zeros((4, 3))
            qd = out.q_d[7:] if out.q_d is not None else np.full(12, np.nan)
            row = (s.t, s.truth_q, s.truth_v, out.tau, ff, s.foot_forces, fp, qd)
            plan_times.append(out.plan_time)
            if push is not None and push[0] <= s.t < push[0] + push[2]:
                for _ in range(sim_config.substeps):
                    sim.apply_push(push[1])
            s = sim.step(out.command)
            if onboard:  # what the servo applied over the tick (mean), and its feed-forward part
                row = (*row[:3], s.tau_measured, s.servo_ff, *row[5:])
            rows.append(row)
            if on_reveal is not None and sim.obstacle_reveal_pending:
                on_reveal(sim)
                on_reveal = None
            if s.obstacle_contacts:
                contacts.append((s.t, s.obstacle_contacts))
            if s.leg_contacts:
                leg_contacts.append((s.t, s.leg_contacts))
            if s.fallen:
                outcome = "fell"
                break
            if s.truth_q[0] >= goal[0] - contract.GOAL_TOLERANCE:
                outcome = "goal"
                break
        cols = [np.array(c) for c in zip(*rows, strict=True)] if rows else [np.zeros((0,))] * 8
        rec = WalkRecord(outcome, plan, delay, *cols, obstacle_contacts=contacts, leg_contacts=leg_contacts,
                         obstacle_revealed_tick=sim.obstacle_revealed_tick, plan_t=np.array(plan_times))
        rec.numbers = walk_numbers(rec, robot, sim_config.contact_threshold)
        return rec
    finally:
        sim.close()


def walk_numbers(rec: WalkRecord, robot: RobotModel, contact_threshold: float | None = None) -> dict:
    """Distance, foothold error at touch-down, minimum margin, feed-forward share; for a fall its
    trace (``fall_trace``: feet with |F| above ``contact_threshold``, default the sim's, count as loaded)."""
    out = {"outcome": rec.outcome, "distance_m": float(rec.q[-1, 0] - rec.q[0, 0]) if len(rec.q) else 0.0,
           "sim_time_s": float(rec.t[-1]) if len(rec.t) else 0.0}
    if rec.plan is None or not len(rec.q):
        return out
    feet, com = kinematics(robot, rec.q)
    plan_t = rec.plan_times()
    threshold = SimConfig().contact_threshold if contact_threshold is None else contact_threshold
    out.update(plan_tracking_numbers(rec.plan, plan_t, feet, com, rec.forces, threshold))
    out["feedforward_share"] = feedforward_share(rec.tau_ff, rec.tau - rec.tau_ff)
    out.update(obstacle_numbers(rec.obstacle_contacts, rec.plan, rec.t, plan_t, rec.outcome == "fell",
                                out["sim_time_s"]))
    out["leg_contact_ticks"] = len(rec.leg_contacts)
    if rec.outcome == "fell":
        out["fall_trace"] = fall_trace(rec.t, plan_t, rec.plan, feet, com, rec.forces,
                                       rec.obstacle_contacts, threshold, rec.leg_contacts)
    return out
