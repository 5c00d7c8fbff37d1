"""``ldog_controller``: the whole-body controller as a ROS 2 node (thin: converts, calls the core).

Subscribes to the RobotState of each tick and the latched WalkPlan; publishes the
TorqueCommand answering that tick (the core's ``ServoCommand``: the whole torque for
``servo: host``, references, gains and feed-forward for the sim's servo for ``onboard``)
and a ControllerDiagnostics message with every term
of eq. (6)/(9), the predicted contact forces (eq. 7) and the tracking errors, so a bag
shows why each torque was sent. Without a plan it holds the stance it started in (ID +
PD, four feet down), optionally swaying the body sideways (``sway_amplitude``).

Safety: a state older than ``state_timeout`` (wall clock) or a body tilted past
``tilt_limit`` switches to a damping-only command and says why in the diagnostics;
malformed states (NaN, wrong sizes) are refused and counted. In the stale-state case the
damping command and a ControllerDiagnostics with ``safety_state=no_state`` are published
at once, and again every ``SAFETY_CHECK_PERIOD`` while it lasts. Ticks skipped between two
received states (lost or late messages) are counted as ``missed_states``; with the stale-
state events and refused states they are published on ``/diagnostics`` once a second.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ldog_msgs.msg import ControllerDiagnostics, RobotState, TorqueCommand
from ldog_msgs.msg import WalkPlan as WalkPlanMsg
from rclpy.node import Node

from ldog_common.plan_msg import plan_from_msg
from ldog_common.robot_model import load_robot
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import TickOutput, WholeBodyController
from ldog_control.node_keys import NODE_KEYS
from msg_defs import contract, convert
from msg_defs.errors import MessageError, check_range
from msg_defs.node_params import declare_from_config
from msg_defs.runner import log_final, run_node
from msg_defs.wire import RobotStateWire, TorqueCommandWire

DESCRIPTION = "The host controller: plan sampling, floating-base inverse dynamics, servo commands."
NODE_NAME = "ldog_controller"
SAFETY_CHECK_PERIOD = 0.05
LOG_THROTTLE = 1.0
MAX_SWAY_AMPLITUDE = 0.05
DIAGNOSTICS_PERIOD = 1.0
MAX_WAIT_FOR_SUBSCRIBERS = 16


class ControllerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        values = declare_from_config(self, "controller")
        node_values = {k: values.pop(k) for k in NODE_KEYS}
        self.config = ControllerConfig.from_params(values)
        self.wait_for_plan = bool(node_values["wait_for_plan"])
        self.wait_for_subscribers = int(check_range("wait_for_subscribers", node_values["wait_for_subscribers"], 0,
                                                    MAX_WAIT_FOR_SUBSCRIBERS))
        self.sway_amplitude = check_range("sway_amplitude", node_values["sway_amplitude"], 0.0, MAX_SWAY_AMPLITUDE)
        self.sway_period = check_range("sway_period", node_values["sway_period"], 0.0, 60.0, low_open=True)
        self.core = WholeBodyController(load_robot(), self.config, self.sway_amplitude, self.sway_period)
        self.plan_id = 0
        self._plan_msg: WalkPlanMsg | None = None
        self.bad_states = 0
        self.missed_states = 0
        """Ticks skipped between consecutive received states (lost or reordered messages)."""
        self.stale_events = 0
        """Times the state stream stopped for longer than ``state_timeout``."""
        self.old_states = 0
        """States older than the last one answered (late duplicates); not answered."""
        self.ticks = 0
        self.done = False
        self._last_state_wall: float | None = None
        self._last_v = np.zeros(contract.NV)
        self._last_tick: int | None = None
        t, qos = contract.TOPICS, contract.sensor_qos()
        out = contract.stream_publisher_qos()
        self.pub_cmd = self.create_publisher(TorqueCommand, t.torque_command, out)
        self._command_wire = TorqueCommandWire()
        self.pub_diag = self.create_publisher(ControllerDiagnostics, t.controller_diagnostics, out)
        self.pub_status = self.create_publisher(DiagnosticArray, t.diagnostics, out)
        self.create_subscription(RobotState, t.robot_state, self._on_state, qos, raw=True)
        self.create_subscription(WalkPlanMsg, t.plan, self._on_plan, contract.latched_qos())
        self.create_timer(SAFETY_CHECK_PERIOD, self._check_staleness)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_status)
        self.get_logger().info(f"variant {self.config.variant.name}, servo {self.config.servo} "
                               f"(control period {self.config.control_period} s); waiting for "
                               f"{'a plan and ' if self.wait_for_plan else ''}robot states")

    def _on_plan(self, msg: WalkPlanMsg) -> None:
        if msg == self._plan_msg:  # the planner sends its plan again to every new subscriber
            self.get_logger().info(f"plan {msg.plan_id} again: the one running, kept as it is")
            return
        try:
            plan, start = plan_from_msg(msg)
        except MessageError as exc:
            self.get_logger().error(f"refused plan: {exc}; keeping the previous one")
            return
        self.core.set_plan(plan, start)
        self.plan_id, self._plan_msg = msg.plan_id, msg
        self.get_logger().info(f"plan {msg.plan_id}: {len(plan.steps)} steps, starts at t={start:.3f}")

    def _set_safety(self, state: str, reason: str) -> None:
        if state != self.core.safety_state:
            # one call site per severity: rclpy refuses a severity change at the same site (that crashed
            # the node when states came back after a stale spell)
            if state == "ok":
                self.get_logger().info(f"safety state {state}: {reason}")
            else:
                self.get_logger().warning(f"safety state {state}: {reason}")
        self.core.set_safety(state, reason)

    @property
    def safety_state(self) -> str:
        return self.core.safety_state

    def _check_staleness(self) -> None:
        if self._last_state_wall is None or self.safety_state not in ("ok", "no_state"):
            return
        age = time.monotonic() - self._last_state_wall
        if age > self.config.state_timeout:
            if self.safety_state == "ok":
                self.stale_events += 1
            self._set_safety("no_state", f"no robot state for {age:.2f} s (timeout {self.config.state_timeout} s)")
            tau = self.core.damping(self._last_v)
            command = self.core.damping_command(0.0, self._last_v)
            self.pub_cmd.publish(self._command_wire.encode(self._last_tick or 0, command))
            d = ControllerDiagnostics(tick=self._last_tick or 0, variant=self.config.variant.name,
                                      safety_state=self.safety_state, safety_reason=self.core.safety_reason,
                                      joint_names=list(contract.JOINT_NAMES), tau_total=convert.f64(tau))
            self.pub_diag.publish(d)

    def _on_state(self, data: bytes) -> None:
        try:
            s = RobotStateWire.decode(data)
        except MessageError as exc:
            self.bad_states += 1
            self.get_logger().error(f"refused robot state ({self.bad_states} so far): {exc}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        if self.wait_for_plan and self.core.plan is None:
            return
        if self.wait_for_subscribers:
            matched = (self.pub_cmd.get_subscription_count(), self.pub_diag.get_subscription_count())
            if min(matched) < self.wait_for_subscribers:
                self.get_logger().info(f"waiting for {self.wait_for_subscribers} subscribers of the commands and "
                                       f"diagnostics (matched {matched})", throttle_duration_sec=LOG_THROTTLE)
                return
            self.wait_for_subscribers = 0  # met: a subscriber that leaves later must not stop the loop
        if self._last_tick is not None and s.tick < self._last_tick and self.safety_state != "no_state":
            self.old_states += 1
            return  # a late state, older than one already answered (a restarted sim comes after no_state)
        if self._last_tick is not None and s.tick > self._last_tick:
            self.missed_states += s.tick - self._last_tick - 1
        self._last_state_wall = time.monotonic()
        self._last_v, self._last_tick = s.v, s.tick
        if self.safety_state == "no_state":
            self._set_safety("ok", "robot states are arriving again")
        before = self.safety_state
        out = self.core.step(s.t, s.q, s.v, s.foot_forces)
        if out.safety_state != before:
            self.get_logger().warning(f"safety state {out.safety_state}: {out.safety_reason}")
        self.pub_cmd.publish(self._command_wire.encode(s.tick, out.command))
        self.ticks += 1
        self._publish_diag(s, out)

    def _publish_diag(self, s: convert.MeasuredState, out: TickOutput) -> None:
        d = ControllerDiagnostics()
        d.header.stamp = convert.stamp(s.t)
        d.tick = s.tick
        d.variant = self.config.variant.name
        d.safety_state, d.safety_reason = out.safety_state, out.safety_reason
        d.joint_names = list(contract.JOINT_NAMES)
        d.tau_total = convert.f64(out.tau)
        d.contact_forces_measured = convert.f64(s.foot_forces)
        terms = out.terms
        if terms is not None:
            q_d, v_d = out.q_d, out.v_d
            d.tau_feedforward = convert.f64(terms.tau_feedforward)
            d.tau_feedback_p = convert.f64(terms.tau_p)
            d.tau_feedback_d = convert.f64(terms.tau_d)
            d.tau_force = convert.f64(terms.tau_force)
            d.q_desired = convert.f64(q_d[7:])
            d.q_error = convert.f64(s.q[7:] - q_d[7:])
            d.v_error = convert.f64(s.v[6:] - v_d[6:])
            d.stance = [bool(x) for x in out.target.stance]
            d.contact_forces_predicted = convert.f64(terms.contact_forces_predicted)
            d.id_assumptions_ok = bool(terms.id_assumptions_ok)
            d.plan_time = float(out.plan_time)
        self.pub_diag.publish(d)

    def _publish_status(self) -> None:
        """The node's counters on ``/diagnostics`` (level WARN outside the ok safety state)."""
        level = DiagnosticStatus.OK if self.safety_state == "ok" else DiagnosticStatus.WARN
        values = {"ticks": self.ticks, "safety_state": self.safety_state, "missed_states": self.missed_states,
                  "old_states": self.old_states, "refused_states": self.bad_states,
                  "stale_events": self.stale_events, "plan_id": self.plan_id}
        st = DiagnosticStatus(level=level, name=NODE_NAME, hardware_id="controller",
                              message=self.core.safety_reason or self.safety_state)
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.pub_status.publish(DiagnosticArray(status=[st]))

    def close(self) -> None:
        log_final(self, f"stopping after {self.ticks} control ticks; safety state {self.safety_state}; "
                        f"{self.bad_states} refused states, {self.missed_states} missed, "
                        f"{self.stale_events} stale-state events")


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, ControllerNode, args, DESCRIPTION, "controller")

