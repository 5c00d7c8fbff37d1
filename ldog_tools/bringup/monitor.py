"""The walk monitor: watches a run and decides when it is over (goal, fall, time limit).

A small node of the bring-up's own; it reads only topics (SimStatus, the plan, the
controller diagnostics), so it works the same with separate processes or composed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ldog_msgs.msg import ControllerDiagnostics, SimStatus, WalkPlan
from rclpy.node import Node

from msg_defs import contract

NODE_NAME = "ldog_walk_monitor"
OUTCOMES = ("goal", "fell", "time_limit", "interrupted", "error")


@dataclass
class WalkProgress:
    start_x: float | None = None
    start_y: float | None = None
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    tick: int = 0
    sim_time: float = 0.0
    missed: int = 0
    rejected: int = 0
    fallen: bool = False
    plan_id: int = 0
    plan_duration: float = 0.0
    plan_start: float = 0.0
    controller_ticks: int = 0
    safety_state: str = ""
    wall_start: float | None = None
    tick_start: int = 0
    wall_last: float = 0.0

    @property
    def distance(self) -> float:
        return 0.0 if self.start_x is None else self.x - self.start_x

    @property
    def ticks_per_second(self) -> float:
        if self.wall_start is None or self.wall_last <= self.wall_start:
            return 0.0
        return (self.tick - self.tick_start) / (self.wall_last - self.wall_start)


class WalkMonitor(Node):
    """Ends the walk when the body passes ``goal_x``, the robot falls or sim time runs out."""

    def __init__(self, goal_x: float, time_limit: float, control_period: float, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.goal_x = goal_x
        self.time_limit = time_limit
        self.control_period = control_period
        self.progress = WalkProgress()
        self.outcome: str | None = None
        qos = contract.sensor_qos()
        self.create_subscription(SimStatus, contract.TOPICS.sim_status, self._on_status, qos)
        self.create_subscription(WalkPlan, contract.TOPICS.plan, self._on_plan, contract.latched_qos())
        self.create_subscription(ControllerDiagnostics, contract.TOPICS.controller_diagnostics, self._on_diag, qos)

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def _on_plan(self, msg: WalkPlan) -> None:
        p = self.progress
        p.plan_id, p.plan_duration = msg.plan_id, msg.duration
        p.plan_start = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def _on_diag(self, msg: ControllerDiagnostics) -> None:
        self.progress.controller_ticks += 1
        self.progress.safety_state = msg.safety_state

    def _on_status(self, msg: SimStatus) -> None:
        p = self.progress
        pos = msg.base_pose_truth.position
        now = time.monotonic()
        if p.start_x is None:
            p.start_x, p.start_y = pos.x, pos.y
        if p.wall_start is None and msg.tick > 0:
            p.wall_start, p.tick_start = now, msg.tick
        p.wall_last = now
        p.x, p.y, p.z = pos.x, pos.y, pos.z
        p.tick, p.sim_time = msg.tick, msg.tick * self.control_period
        p.missed, p.rejected, p.fallen = msg.missed_commands, msg.rejected_commands, msg.fallen
        if self.outcome is not None:
            return
        if msg.fallen:
            self.outcome = "fell"
        elif pos.x >= self.goal_x - contract.GOAL_TOLERANCE:
            self.outcome = "goal"
        elif p.sim_time >= self.time_limit:
            self.outcome = "time_limit"
