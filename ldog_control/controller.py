"""The controller of one tick, without ROS: plan or hold -> desired state -> eq. (6)/(9).

``WholeBodyController.step`` takes a measured state and returns the command with all its
terms. The ``ldog_controller`` node only converts messages around it; the in-process
walk runner (``ldog_tools/bringup/batch.py``) calls it directly, so both run the same code.

Targets: with a plan, ``plan.sample(t - plan_start)``; without one, the stance the robot
stood in at its first tick, optionally swaying sideways. Safety: a body tilted past
``tilt_limit``, or a target that cannot be tracked for ``MAX_BAD_TARGET_TIME`` in a
row, latches a damping-only command; shorter spells hold the last trackable posture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_common.fastmath import rotation_rows, tilt_angle, unit_quaternion
from ldog_common.robot_model import RobotModel, foot_positions
from ldog_common.rotations import yaw_of, yaw_quaternion
from ldog_common.task_space import TaskTarget
from ldog_control.control_law import CommandTerms, ControlLaw, ControllerConfig, damping_command
from ldog_control.desired_state import whole_body_desired
from ldog_control.foot_targets import FootTargets
from ldog_control.heading_blend import HeadingBlend
from ldog_control.touchdown import TouchdownWait
from msg_defs.errors import LdogError
from msg_defs.servo_command import ServoCommand

SAFETY_OK = "ok"
SAFETY_BAD_STATE = "bad_state"
"""Reported for a tick whose state is not finite (not latched)."""
MAX_BAD_TARGET_TIME = 0.1
"""s of consecutive ticks with an untrackable target before the safety state (counted in host
ticks of ``control_period``: ``max_bad_target_ticks``); shorter spells hold the last trackable posture."""


def sway_target(base: TaskTarget, t: float, amplitude: float, period: float) -> TaskTarget:
    """``base`` with the body swaying sideways: y = A sin(2 pi t / T), exact derivatives."""
    if amplitude == 0.0:
        return base
    w = 2.0 * np.pi / period
    off = np.array([0.0, amplitude * np.sin(w * t), 0.0])
    vel = np.array([0.0, amplitude * w * np.cos(w * t), 0.0])
    acc = np.array([0.0, -amplitude * w * w * np.sin(w * t), 0.0])
    return TaskTarget(t, base.p_W_body + off, vel, acc, base.quat_WB, base.omega_W, base.alpha_W,
                      base.p_W_feet, base.v_W_feet, base.a_W_feet, base.stance)


@dataclass(frozen=True)
class TickOutput:
    """One tick's command; ``terms``/``target``/desired are None in the safety state.

    ``command`` is what the host sends (``ControlLaw.command``); ``tau`` the law's total torque at
    the measured state (for ``servo: host`` the command itself; for ``onboard`` what the servo
    applies at the command's instant, before it closes its loops).
    """

    tau: np.ndarray
    terms: CommandTerms | None
    target: TaskTarget | None
    q_d: np.ndarray | None
    v_d: np.ndarray | None
    safety_state: str
    safety_reason: str
    plan_time: float
    command: ServoCommand | None = None


class WholeBodyController:
    def __init__(self, robot: RobotModel, config: ControllerConfig, sway_amplitude: float = 0.0,
                 sway_period: float = 1.0, anchor_stance: bool = True) -> None:
        self.robot = robot
        self.anchor_stance = anchor_stance
        self.config = config
        self.law = ControlLaw(robot, config)
        self.data = robot.data()
        self.sway_amplitude, self.sway_period = sway_amplitude, sway_period
        self.plan = None
        self.plan_start = 0.0
        self.hold: TaskTarget | None = None
        self.safety_state, self.safety_reason = SAFETY_OK, ""
        self._q_guess: np.ndarray | None = None
        """Last tick's desired joints: warm start of the IK (1-2 Newton steps instead of ~5)."""
        self._last_desired: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.feet = FootTargets(len(robot.foot_frames), stumble=config.stumble_reflex,
                                follow_down=config.follow_foot_down,
                                anchor_follow_down=config.anchor_follow_down,
                                anchor_rate_limit=config.anchor_rate_limit,
                                blocked_touchdown=config.blocked_touchdown)
        self.heading = HeadingBlend(config.heading_blend_time)
        self.touchdown = TouchdownWait(config.touchdown, len(robot.foot_frames))
        self._clock_started = False
        self._bad_targets = 0
        self.max_bad_target_ticks = max(1, round(MAX_BAD_TARGET_TIME / config.control_period))
        self.bad_target_ticks = 0
        """Ticks on which the target could not be tracked and the last posture was held."""

    def set_plan(self, plan, plan_start: float) -> None:
        self.plan, self.plan_start = plan, plan_start
        self.heading.reset()
        self._clock_started = False

    def set_safety(self, state: str, reason: str) -> None:
        self.safety_state, self.safety_reason = state, reason

    def damping(self, v: np.ndarray) -> np.ndarray:
        return damping_command(v, self.config.damping_kd, self.law.limit)

    def damping_command(self, t: float, v: np.ndarray) -> ServoCommand:
        """The safety state's command for this controller's servo setting (``ControlLaw.damping_servo``)."""
        return self.law.damping_servo(t, v)

    def _safe(self, t: float, v: np.ndarray, state: str, reason: str, plan_time: float) -> TickOutput:
        command = self.damping_command(t, v)
        return TickOutput(self.damping(v), None, None, None, None, state, reason, plan_time, command)

    def plan_time(self, t: float) -> float:
        """The plan's clock at sim time t: t - plan_start, less the time spent waiting for late
        touch-downs (``touchdown``); 0 without a plan."""
        if self.plan is None:
            return 0.0
        if not self.touchdown.params.enabled:
            return t - self.plan_start
        if not self._clock_started or t < self.plan_start:  # before the start nothing waits: the clock is t
            self.touchdown.reset(t - self.plan_start, t)
            self._clock_started = True
            return self.touchdown.plan_time
        return self.touchdown.advance(t)

    def target(self, t: float, q: np.ndarray, plan_time: float | None = None) -> TaskTarget:
        if self.plan is not None:
            s = t - self.plan_start if plan_time is None else plan_time
            return self.heading.apply(self.plan.sample(s), t, q[3:7])
        if self.hold is None:  # stand as found: position and yaw, body level
            self.hold = TaskTarget.standing(q[:3], foot_positions(self.robot, self.data, q), t,
                                            yaw_quaternion(yaw_of(q[3:7])))
        return sway_target(self.hold, t - self.hold.t, self.sway_amplitude, self.sway_period)

    def swing_window(self, i: int, t: float) -> tuple[float, float]:
        """(t_liftoff, t_touchdown) of foot i's planned swing at plan time t; (t - 1, t) if none (no blend)."""
        step = self.plan.swing_at(i, t) if self.plan is not None else None
        return (step.t_liftoff, step.t_touchdown) if step is not None else (t - 1.0, t)

    def adapt_feet(self, target: TaskTarget, t: float, q: np.ndarray, foot_forces: np.ndarray,
                   plan_time: float | None = None) -> TaskTarget:
        """The target with stance feet anchored where they are and swings starting where the foot is
        (``ldog_control.foot_targets``); ``anchor_stance=False`` keeps the plan's feet."""
        if not self.anchor_stance:
            return target
        if plan_time is None:
            plan_time = t - self.plan_start if self.plan is not None else t
        return self.feet.adapt(target, foot_positions(self.robot, self.data, q), foot_forces, plan_time,
                               self.swing_window, t)

    def wait_for_touchdowns(self, target: TaskTarget, t: float, plan_time: float) -> tuple[TaskTarget, np.ndarray]:
        """(target, contact set) with late feet searching for the ground (``touchdown``)."""
        wait = self.touchdown
        if self.plan is None or not wait.params.enabled or not self.anchor_stance or plan_time < 0.0:
            return target, target.stance
        for i, on in enumerate(target.stance.tolist()):
            wait.update(t, i, on, self.feet.awaiting_touchdown(i), plan_time - self.feet.planned_touchdown(i))
        wait.hold = any(self.feet.stumbling(i, t) for i in range(len(wait.late)))
        return wait.apply(target, t)

    def step(self, t: float, q: np.ndarray, v: np.ndarray, foot_forces: np.ndarray) -> TickOutput:
        plan_time = self.plan_time(t)
        if not (np.isfinite(q).all() and np.isfinite(v).all() and np.isfinite(foot_forces).all()):
            # one bad sample (the node refuses these before they get here): damp this tick with
            # the finite part of v and go on; it does not latch, the next good state is tracked
            return self._safe(t, np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0), SAFETY_BAD_STATE,
                              "non-finite robot state (q, v or foot forces)", plan_time)
        tilt = tilt_angle(rotation_rows(*unit_quaternion(q[3:7].tolist()))[2][2])
        if tilt > self.config.tilt_limit and self.safety_state == SAFETY_OK:
            self.set_safety("tilt", f"body tilt {tilt:.2f} rad exceeds tilt_limit {self.config.tilt_limit} rad")
        if self.safety_state != SAFETY_OK:
            return self._safe(t, v, self.safety_state, self.safety_reason, plan_time)
        target = self.adapt_feet(self.target(t, q, plan_time), t, q, foot_forces,
                                 plan_time if self.plan is not None else t)
        target, contact_set = self.wait_for_touchdowns(target, t, plan_time)
        try:
            q_d, v_d, a_d = whole_body_desired(self.robot, self.data, target, self._q_guess,
                                               self.config.damped_rates, self.config.nearest_reach)
            self._bad_targets = 0
        except LdogError as exc:
            self._bad_targets += 1
            if self._last_desired is None or self._bad_targets > self.max_bad_target_ticks:
                self.set_safety("bad_plan", f"cannot track the target at t={t:.3f}: {exc}")
                return self._safe(t, v, self.safety_state, self.safety_reason, plan_time)
            self.bad_target_ticks += 1  # ride it out: hold the last trackable posture, at rest
            q_d, v_d, a_d = self._last_desired[0], np.zeros_like(v), np.zeros_like(v)
        self._last_desired = (q_d, v_d, a_d)
        self._q_guess = q_d[7:]
        terms = self.law.compute(q, v, q_d, v_d, a_d, contact_set, foot_forces)
        return TickOutput(terms.tau_total, terms, target, q_d, v_d, SAFETY_OK, "", plan_time,
                          self.law.command(t, q_d, v_d, terms))
