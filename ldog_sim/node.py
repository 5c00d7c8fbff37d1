"""``ldog_sim``: the simulator as a ROS 2 node (thin: converts, calls the core, publishes).

Publishes per tick: ``/clock``, RobotState (first, it is what the controller waits
for), JointState, FootForces, Imu, PoseStamped (motion capture), SimStatus; the
perceived height map once (latched). Subscribes to TorqueCommand.

Modes: **lockstep** publishes the state of tick k and steps when the command answering
tick k arrives; if none comes within ``command_timeout`` it holds the last command,
counts a miss and says so. **realtime** steps on a wall-clock timer with the latest
command. A malformed command (NaN/inf, wrong length, unknown joints) is refused: the
previous command is held, the error logged with the values, ``rejected_commands`` counts it.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from ldog_msgs.msg import FootForces, HeightMap, RobotState, SimStatus, TorqueCommand
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from ldog_sim.physics import LittleDogSim, SimState
from ldog_sim.sim_config import RANGES, SimConfig
from msg_defs import contract, convert
from msg_defs.errors import MessageError
from msg_defs.node_params import declare_from_config
from msg_defs.runner import log_final, run_node

NODE_NAME = "ldog_sim"
WAITING_REPUBLISH_PERIOD = 0.1
"""While waiting for the first command, tick 0 is published again this often (s)."""
WATCHDOG_DIVISIONS = 4
"""The lockstep watchdog checks this many times per command timeout."""
DIAGNOSTICS_PERIOD = 1.0
LOG_THROTTLE = 1.0
BODY_FRAME = contract.BASE_LINK


class SimNode(Node):
    """The simulator node; ``done`` turns True when ``duration`` of sim time has run."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.config = SimConfig.from_params(declare_from_config(self, "sim", RANGES))
        self.sim = LittleDogSim(self.config)
        self.done = False
        self.exit_code = 0
        self.missed = 0
        self.rejected = 0
        self.last_rejection = ""
        self.commands_received = 0
        self._running = not self.config.wait_for_controller
        self._tau = np.zeros(contract.NUM_JOINTS)
        self._fresh_command = False
        qos, latched = contract.sensor_qos(), contract.latched_qos()
        t = contract.TOPICS
        self.pub_state = self.create_publisher(RobotState, t.robot_state, qos)
        self.pub_clock = self.create_publisher(Clock, t.clock, contract.clock_qos())
        self.pub_joints = self.create_publisher(JointState, t.joint_states, qos)
        self.pub_forces = self.create_publisher(FootForces, t.foot_forces, qos)
        self.pub_imu = self.create_publisher(Imu, t.imu, qos)
        self.pub_pose = self.create_publisher(PoseStamped, t.base_pose, qos)
        self.pub_status = self.create_publisher(SimStatus, t.sim_status, qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, t.diagnostics, qos)
        self.pub_map = self.create_publisher(HeightMap, t.height_map, latched)
        self.create_subscription(TorqueCommand, t.torque_command, self._on_command, qos)
        self.pub_map.publish(convert.height_map_msg(self.sim.perceived_height_map()))
        self.state: SimState = self.sim.reset()
        self._published_at = time.monotonic()
        self._publish(self.state)
        self.create_timer(WAITING_REPUBLISH_PERIOD, self._republish_while_waiting)
        if self.config.mode == "lockstep":
            self.create_timer(self.config.command_timeout / WATCHDOG_DIVISIONS, self._watchdog)
        else:
            self.create_timer(self.config.control_period, self._realtime_tick)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(
            f"course={self.config.course} mode={self.config.mode} seed={self.config.seed} "
            f"control_period={self.config.control_period} obstacle_height={self.config.obstacle_height}")

    # -- commands ------------------------------------------------------------------------
    def _on_command(self, msg: TorqueCommand) -> None:
        try:
            tau = convert.torques_from_msg(msg)
        except MessageError as exc:
            self.rejected += 1
            self.last_rejection = f"tick {msg.tick}: {exc}"
            self.get_logger().error(f"rejected torque command ({self.rejected} so far): {exc}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        self.commands_received += 1
        if self.config.mode == "realtime":
            self._tau, self._fresh_command, self._running = tau, True, True
            return
        if msg.tick != self.state.tick or self.done:
            return  # an answer to an older tick (or a repeat of tick 0 while waiting)
        self._tau = tau
        self._running = True
        self._advance()

    def _republish_while_waiting(self) -> None:
        if not self._running and not self.done:
            self._publish(self.state)  # a controller may join late: it needs a state to answer

    def _watchdog(self) -> None:
        if self.done or not self._running:
            return
        if time.monotonic() - self._published_at > self.config.command_timeout:
            self.missed += 1
            self.get_logger().warning(f"no command for tick {self.state.tick} within "
                                      f"{self.config.command_timeout} s; holding the last one "
                                      f"({self.missed} missed)", throttle_duration_sec=LOG_THROTTLE)
            self._advance()

    def _realtime_tick(self) -> None:
        if self.done or not self._running:
            return
        if not self._fresh_command:
            self.missed += 1
        self._fresh_command = False
        self._advance()

    def _advance(self) -> None:
        self.state = self.sim.step(self._tau)
        self._published_at = time.monotonic()
        self._publish(self.state)
        if self.config.duration > 0 and self.state.t >= self.config.duration - 1e-9:
            self.done = True

    # -- publishing ----------------------------------------------------------------------
    def _publish(self, s: SimState) -> None:
        stamp = convert.stamp(s.t)
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, BODY_FRAME
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = (float(c) for c in s.imu_quat)
        imu.angular_velocity = convert.vec3(s.imu_gyro)
        imu.linear_acceleration = convert.vec3(s.imu_accel)
        mocap = convert.pose(s.mocap_position, s.mocap_quat)
        self.pub_state.publish(convert.robot_state_msg(s.tick, s.t, s.q, s.v, s.tau_measured, s.foot_forces,
                                                       s.contact, s.imu_quat, s.imu_gyro, s.imu_accel,
                                                       s.mocap_position, s.mocap_quat))
        self.pub_clock.publish(Clock(clock=stamp))
        js = JointState()
        js.header.stamp = stamp
        js.name = list(contract.JOINT_NAMES)
        js.position, js.velocity, js.effort = convert.f64(s.q[7:]), convert.f64(s.v[6:]), convert.f64(s.tau_measured)
        self.pub_joints.publish(js)
        self.pub_forces.publish(convert.foot_forces_msg(s.t, s.foot_forces, s.contact))
        self.pub_imu.publish(imu)
        ps = PoseStamped()
        ps.header.stamp, ps.header.frame_id, ps.pose = stamp, contract.WORLD_FRAME, mocap
        self.pub_pose.publish(ps)
        status = SimStatus()
        status.header.stamp = stamp
        status.tick, status.missed_commands, status.rejected_commands = s.tick, self.missed, self.rejected
        status.last_rejection, status.fallen = self.last_rejection, s.fallen
        status.base_pose_truth = convert.pose(s.truth_q[:3], s.truth_q[3:7])
        self.pub_status.publish(status)

    def _publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = convert.stamp(self.state.t)
        level = DiagnosticStatus.WARN if (self.missed or self.rejected or self.state.fallen) else DiagnosticStatus.OK
        st = DiagnosticStatus(level=level, name=NODE_NAME, hardware_id="pybullet",
                              message="fallen" if self.state.fallen else "running" if self._running else "waiting")
        values = {"tick": self.state.tick, "sim_time": f"{self.state.t:.3f}", "missed_commands": self.missed,
                  "rejected_commands": self.rejected, "commands_received": self.commands_received}
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr.status = [st]
        self.pub_diag.publish(arr)

    def close(self) -> None:
        log_final(self, f"stopping at tick {self.state.tick} (t={self.state.t:.3f} s): "
                        f"{self.missed} missed, {self.rejected} rejected commands")
        self.sim.close()


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, SimNode, args)
