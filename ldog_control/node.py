"""``ldog_controller``: the whole-body controller as a ROS 2 node (thin: converts, calls the core).

Subscribes to the RobotState of each tick and the latched WalkPlan; publishes the
TorqueCommand answering that tick and a ControllerDiagnostics message with every term
of eq. (6)/(9), the predicted contact forces (eq. 7) and the tracking errors, so a bag
shows why each torque was sent. Without a plan it holds the stance it started in (ID +
PD, four feet down), optionally swaying the body sideways (``sway_amplitude``).

Safety: a state older than ``state_timeout`` (wall clock) or a body tilted past
``tilt_limit`` switches to a damping-only command and says why in the diagnostics;
malformed states (NaN, wrong sizes) are refused and counted.
"""

from __future__ import annotations

import time

import numpy as np
from ldog_msgs.msg import ControllerDiagnostics, RobotState, TorqueCommand
from ldog_msgs.msg import WalkPlan as WalkPlanMsg
from rclpy.node import Node

from ldog_control.control_law import ControlLaw, ControllerConfig, damping_command
from ldog_control.desired_state import whole_body_desired
from ldog_control.node_keys import NODE_KEYS
from ldog_control.robot_model import foot_positions, load_robot
from ldog_control.task_space import TaskTarget
from ldog_planner.plan_msg import plan_from_msg
from ldog_sim.conversions import quat_to_matrix
from msg_defs import contract, convert
from msg_defs.errors import LdogError, MessageError, check_range
from msg_defs.node_params import declare_from_config
from msg_defs.runner import log_final, run_node

NODE_NAME = "ldog_controller"
SAFETY_CHECK_PERIOD = 0.05
LOG_THROTTLE = 1.0
MAX_SWAY_AMPLITUDE = 0.05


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


class ControllerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        values = declare_from_config(self, "controller")
        node_values = {k: values.pop(k) for k in NODE_KEYS}
        self.config = ControllerConfig.from_params(values)
        self.wait_for_plan = bool(node_values["wait_for_plan"])
        self.sway_amplitude = check_range("sway_amplitude", node_values["sway_amplitude"], 0.0, MAX_SWAY_AMPLITUDE)
        self.sway_period = check_range("sway_period", node_values["sway_period"], 0.0, 60.0, low_open=True)
        self.robot = load_robot()
        self.data = self.robot.data()
        self.law = ControlLaw(self.robot, self.config)
        self.plan = None
        self.plan_start = 0.0
        self.plan_id = 0
        self.hold: TaskTarget | None = None
        self.safety_state, self.safety_reason = "ok", ""
        self.bad_states = 0
        self.ticks = 0
        self.done = False
        self._last_state_wall: float | None = None
        self._last_v = np.zeros(contract.NV)
        self._last_tick = 0
        self._q_guess: np.ndarray | None = None
        """Last tick's desired joints: warm start of the IK (1-2 Newton steps instead of ~5)."""
        t, qos = contract.TOPICS, contract.sensor_qos()
        self.pub_cmd = self.create_publisher(TorqueCommand, t.torque_command, qos)
        self.pub_diag = self.create_publisher(ControllerDiagnostics, t.controller_diagnostics, qos)
        self.create_subscription(RobotState, t.robot_state, self._on_state, qos)
        self.create_subscription(WalkPlanMsg, t.plan, self._on_plan, contract.latched_qos())
        self.create_timer(SAFETY_CHECK_PERIOD, self._check_staleness)
        self.get_logger().info(f"variant {self.config.variant.name}; waiting for "
                               f"{'a plan and ' if self.wait_for_plan else ''}robot states")

    def _on_plan(self, msg: WalkPlanMsg) -> None:
        try:
            self.plan, self.plan_start = plan_from_msg(msg)
        except MessageError as exc:
            self.get_logger().error(f"refused plan: {exc}; keeping the previous one")
            return
        self.plan_id = msg.plan_id
        self.get_logger().info(f"plan {msg.plan_id}: {len(self.plan.steps)} steps, starts at t={self.plan_start:.3f}")

    def _set_safety(self, state: str, reason: str) -> None:
        if state != self.safety_state:
            log = self.get_logger().info if state == "ok" else self.get_logger().warning
            log(f"safety state {state}: {reason}")
        self.safety_state, self.safety_reason = state, reason

    def _check_staleness(self) -> None:
        if self._last_state_wall is None or self.safety_state not in ("ok", "no_state"):
            return
        age = time.monotonic() - self._last_state_wall
        if age > self.config.state_timeout:
            self._set_safety("no_state", f"no robot state for {age:.2f} s (timeout {self.config.state_timeout} s)")
            tau = damping_command(self._last_v, self.config)
            self.pub_cmd.publish(convert.torque_command(self._last_tick, 0.0, tau))

    def _on_state(self, msg: RobotState) -> None:
        try:
            s = convert.state_from_msg(msg)
        except MessageError as exc:
            self.bad_states += 1
            self.get_logger().error(f"refused robot state ({self.bad_states} so far): {exc}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if self.wait_for_plan and self.plan is None:
            return
        self._last_state_wall = time.monotonic()
        self._last_v, self._last_tick = s.v, s.tick
        if self.safety_state == "no_state":
            self._set_safety("ok", "robot states are arriving again")
        tilt = float(np.arccos(np.clip(quat_to_matrix(s.q[3:7])[2, 2], -1.0, 1.0)))
        if tilt > self.config.tilt_limit and self.safety_state == "ok":
            self._set_safety("tilt", f"body tilt {tilt:.2f} rad exceeds tilt_limit {self.config.tilt_limit} rad")
        if self.safety_state != "ok":
            tau = damping_command(s.v, self.config)
            self.pub_cmd.publish(convert.torque_command(s.tick, s.t, tau))
            self._publish_diag(s, None, None, None, tau)
            return
        target = self._target(s)
        try:
            q_d, v_d, a_d = whole_body_desired(self.robot, self.data, target, self._q_guess)
            self._q_guess = q_d[7:]
            terms = self.law.compute(s.q, s.v, q_d, v_d, a_d, target.stance, s.foot_forces)
        except LdogError as exc:
            self._set_safety("bad_plan", f"cannot track the target at t={s.t:.3f}: {exc}")
            tau = damping_command(s.v, self.config)
            self.pub_cmd.publish(convert.torque_command(s.tick, s.t, tau))
            self._publish_diag(s, None, None, None, tau)
            return
        self.pub_cmd.publish(convert.torque_command(s.tick, s.t, terms.tau_total))
        self.ticks += 1
        self._publish_diag(s, target, (q_d, v_d), terms, terms.tau_total)

    def _target(self, s: convert.MeasuredState) -> TaskTarget:
        if self.plan is not None:
            return self.plan.sample(s.t - self.plan_start)
        if self.hold is None:
            self.hold = TaskTarget.standing(s.q[:3], foot_positions(self.robot, self.data, s.q), s.t)
        return sway_target(self.hold, s.t - self.hold.t, self.sway_amplitude, self.sway_period)

    def _publish_diag(self, s, target, desired, terms, tau) -> None:
        d = ControllerDiagnostics()
        d.header.stamp = convert.stamp(s.t)
        d.tick = s.tick
        d.variant = self.config.variant.name
        d.safety_state, d.safety_reason = self.safety_state, self.safety_reason
        d.joint_names = list(contract.JOINT_NAMES)
        d.tau_total = convert.f64(tau)
        d.contact_forces_measured = [convert.vec3(f) for f in s.foot_forces]
        if terms is not None:
            q_d, v_d = desired
            d.tau_feedforward = convert.f64(terms.tau_feedforward)
            d.tau_feedback_p = convert.f64(terms.tau_p)
            d.tau_feedback_d = convert.f64(terms.tau_d)
            d.tau_force = convert.f64(terms.tau_force)
            d.q_desired = convert.f64(q_d[7:])
            d.q_error = convert.f64(s.q[7:] - q_d[7:])
            d.v_error = convert.f64(s.v[6:] - v_d[6:])
            d.stance = [bool(x) for x in target.stance]
            d.contact_forces_predicted = [convert.vec3(f) for f in terms.contact_forces_predicted]
            d.id_assumptions_ok = bool(terms.id_assumptions_ok)
            d.plan_time = float(s.t - self.plan_start) if self.plan is not None else 0.0
        self.pub_diag.publish(d)

    def close(self) -> None:
        log_final(self, f"stopping after {self.ticks} control ticks; safety state {self.safety_state}; "
                        f"{self.bad_states} refused states")


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, ControllerNode, args)

