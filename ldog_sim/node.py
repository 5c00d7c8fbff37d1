"""``ldog_sim``: the simulator as a ROS 2 node (thin: converts, calls the core, publishes).

Publishes per tick: ``/clock``, RobotState (first, it is what the controller waits
for), JointState, FootForces, Imu, PoseStamped (motion capture), SimStatus, and on ticks
the robot touches an unperceived obstacle ObstacleContacts (ground truth, for analysis); the
perceived height map once (latched, and again to each new subscriber: ``msg_defs.latched``).
For a viewer (``msg_defs.viz``, ``ldog_sim.scene``): ``/tf`` every ``tf_period`` (``world`` -> ``body``
from the ground-truth base pose, ``body`` -> each moving URDF link from the true joint angles), and
latched once: ``/tf_static`` (the fixed joints: the feet), ``/robot_description`` (the URDF text), the
perceived terrain as a triangle-list marker and the unperceived obstacles (ground truth) as cubes.
Subscribes to TorqueCommand: references, gains and feed-forward for the simulator's servo, or a
pure torque (``msg_defs.convert.servo_command_from_msg``); SimStatus carries what the servo
applied in the tick, split into feed-forward, PD and force terms.

Modes: **lockstep** publishes the state of tick k and steps when the command answering
tick k arrives. **realtime** steps on a wall-clock timer with the latest command. A
malformed command (NaN/inf, wrong length, unknown joints) is refused: the previous command
is held, the error logged with the values, ``rejected_commands`` counts it.

Safe stop: when no command comes within ``command_timeout`` (wall clock) the
tick is stepped with a safe command: the last command fading into torque-limited joint
damping (no spike; the fade clock runs while no command comes, so one lost message steps
with the held command). A held pure torque command fades per tick here
(``ldog_sim/safe_stop.py``); any other is handed to the servo with ``fade``, which fades
it every servo period (its PD and force loops keep running at the measured state) until a
new command is applied. Every such tick is a missed command (``SimStatus.missed_commands``).
After ``FREE_RUN_AFTER_MISSES`` in a row the controller counts as gone and the sim keeps
stepping in real time (lockstep would crawl at one tick per timeout). Each safe stop is logged and published at once on
``/diagnostics`` (``command_timeouts``, ``safe_stop``). A valid command for one of the last
``RESUME_TICK_WINDOW`` ticks ends the safe stop: lockstep resumes and the sim waits for the
answer to the current tick (a late command is never applied to a newer state: with the
delays of a lossy link that destabilised the stance), so a restarted controller takes over
from the current state.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from ldog_msgs.msg import FootForces, HeightMap, ObstacleContacts, RobotState, SimStatus, TorqueCommand
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ldog_sim.physics import LittleDogSim, SimState
from ldog_sim.safe_stop import KEYS as SAFE_STOP_KEYS
from ldog_sim.safe_stop import SafeStopParams, safe_torques
from ldog_sim.scene import LinkFrames, height_colors, terrain_triangles
from ldog_sim.sim_config import RANGES, SimConfig
from msg_defs import contract, convert, viz
from msg_defs.errors import MessageError
from msg_defs.latched import LatchedPublisher
from msg_defs.node_params import declare_from_config
from msg_defs.resources import urdf_path
from msg_defs.runner import log_final, run_node
from msg_defs.servo_command import ServoCommand
from msg_defs.wire import RobotStateWire, SimStreamWire, TorqueCommandWire

DESCRIPTION = "The simulated LittleDog: PyBullet physics, the on-board servo, sensors and the safe stop."
NODE_NAME = "ldog_sim"
WAITING_REPUBLISH_PERIOD = 0.1
"""While waiting for the first command, tick 0 is published again this often (s)."""
WATCHDOG_DIVISIONS = 10
"""The watchdog checks this many times per command timeout (a loss is seen within 1.1 timeouts)."""
DIAGNOSTICS_PERIOD = 1.0
LOG_THROTTLE = 1.0
RESUME_TICK_WINDOW = 100
"""A free-running sim takes an answer to one of this many latest ticks (1 s at 100 Hz) as the controller's
return (the answer lags the sim by the round trip; it is not applied, the sim waits for the current tick's)."""
FREE_RUN_AFTER_MISSES = 3
"""Lockstep: after this many consecutive timed-out ticks the controller counts as gone and the sim
steps in real time (single misses, e.g. a lost message, cost one timeout each and stay in lockstep)."""


class SimNode(Node):
    """The simulator node; ``done`` turns True when ``duration`` of sim time has run."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        values = declare_from_config(self, "sim", RANGES)
        self.safe_params = SafeStopParams.from_params({k: values.pop(k) for k in SAFE_STOP_KEYS})
        self.config = SimConfig.from_params(values)
        self.sim = LittleDogSim(self.config)
        self.done = False
        self.exit_code = 0
        self.missed = 0
        self.rejected = 0
        self.last_rejection = ""
        self.commands_received = 0
        self.states_published = 0
        """RobotState messages sent (tick 0 repeats while waiting included): what a recorder must hold."""
        self.command_timeouts = 0
        """Times the controller was lost (each starts a safe stop)."""
        self.safe_ticks = 0
        self._pace_start: tuple[float, float] | None = None
        """(wall clock, sim time) of the first real-time tick."""
        self.max_behind = 0.0
        """s: the largest lag of the sim's clock behind the wall clock in real-time mode."""
        self.missed_servo_periods = 0
        self._safe_since_tick: int | None = None
        """Tick at which the current safe stop began (None: a controller is in charge)."""
        self._tau_held = np.zeros(contract.NUM_JOINTS)
        """The held pure torque command of a safe stop, as the physics clamps it."""
        self._fade: tuple[float, float, float, float] | None = None
        """The servo's fade (t_lost, ramp, kd, limit) from a safe stop that held a servo command until the
        next command is applied (kept over a late answer, so a second loss continues the fade), else None."""
        self._last_command_wall = time.monotonic()
        self._running = not self.config.wait_for_controller
        self._command: ServoCommand | np.ndarray = ServoCommand.torque(0.0, np.zeros(contract.NUM_JOINTS))
        """What the next step applies: the latest command, or a safe-stop tick's torques."""
        self._fresh_command = False
        qos, out = contract.sensor_qos(), contract.stream_publisher_qos()
        t = contract.TOPICS
        self.pub_state = self.create_publisher(RobotState, t.robot_state, out)
        self.pub_clock = self.create_publisher(Clock, t.clock, contract.clock_qos(contract.STREAM_PUBLISHER_DEPTH))
        self.pub_joints = self.create_publisher(JointState, t.joint_states, out)
        self.pub_forces = self.create_publisher(FootForces, t.foot_forces, out)
        self.pub_imu = self.create_publisher(Imu, t.imu, out)
        self.pub_pose = self.create_publisher(PoseStamped, t.base_pose, out)
        self.pub_status = self.create_publisher(SimStatus, t.sim_status, out)
        self.pub_contacts = self.create_publisher(ObstacleContacts, t.obstacle_contacts, out)
        self.pub_diag = self.create_publisher(DiagnosticArray, t.diagnostics, out)
        self.pub_map = LatchedPublisher(self, HeightMap, t.height_map)  # sent again to each new subscriber
        self._state_wire, self._stream_wire = RobotStateWire(), SimStreamWire()
        self.create_subscription(TorqueCommand, t.torque_command, self._on_command, qos, raw=True)
        height_map = self.sim.perceived_height_map()
        self.pub_map.publish(convert.height_map_msg(height_map))
        self._publish_scene(height_map)
        self.create_service(Trigger, contract.HEIGHT_MAP_REQUEST_SERVICE, self._on_map_request)
        self.state: SimState = self.sim.reset()
        self._published_at = time.monotonic()
        self._publish(self.state)
        self.create_timer(WAITING_REPUBLISH_PERIOD, self._republish_while_waiting)
        self.create_timer(self.config.command_timeout / WATCHDOG_DIVISIONS, self._watchdog)
        if self.config.mode == "lockstep":
            self._safe_timer = self.create_timer(self.config.control_period, self._safe_tick)
            self._safe_timer.cancel()
        else:
            self.create_timer(self.config.control_period, self._realtime_tick)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(
            f"course={self.config.course} mode={self.config.mode} seed={self.config.seed} "
            f"control_period={self.config.control_period} obstacle_height={self.config.obstacle_height}")

    def _publish_scene(self, height_map) -> None:
        """The /tf publisher and the latched robot description, fixed frames, terrain and obstacles."""
        t, zero = contract.TOPICS, convert.stamp(0.0)
        self.link_frames = LinkFrames(self.sim.robot)
        self._tf = viz.TfBuilder(self.link_frames.moving_links)
        self._tf_tick = -1
        """The tick of the last /tf message (tick 0 is published again while waiting: once is enough)."""
        self.pub_tf = self.create_publisher(TFMessage, t.tf, contract.stream_publisher_qos())
        vertices = terrain_triangles(height_map)
        latched = ((TFMessage, t.tf_static, viz.static_tf(zero, self.link_frames.fixed_links)),
                   (String, t.robot_description, String(data=Path(self.config.urdf or urdf_path()).read_text())),
                   (MarkerArray, t.terrain_markers, viz.terrain_markers(zero, vertices, height_colors(vertices[:, 2]))),
                   (MarkerArray, t.obstacle_markers, viz.obstacle_markers(zero, self.sim.course.obstacle_boxes)))
        self._scene_publishers = []
        for msg_type, topic, msg in latched:
            pub = LatchedPublisher(self, msg_type, topic)  # sent again to each new subscriber
            pub.publish(msg)
            self._scene_publishers.append(pub)

    def _publish_tf(self, s: SimState, stamp) -> None:
        """``world`` -> ``body`` -> links at the true state, every ``tf_ticks`` ticks (each tick once)."""
        if s.tick % self.config.tf_ticks or s.tick == self._tf_tick:
            return
        self._tf_tick = s.tick
        self.pub_tf.publish(self._tf.fill(stamp, s.truth_q[:7], self.link_frames.body_to_links(s.truth_q[7:])))

    def _on_map_request(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.pub_map.republish()
        # DDS-level matched readers of the map writer: tells a reader the sim's writer never matched from a
        # matched one whose copy went missing on the way
        self.get_logger().info(f"height map sent again on request "
                               f"({self.pub_map.publisher.get_subscription_count()} matched readers)")
        response.success, response.message = True, "height map sent again"
        return response

    # -- commands ------------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        try:
            tick, command = TorqueCommandWire.decode(data)
        except MessageError as exc:
            self.rejected += 1
            self.last_rejection = str(exc)
            self.get_logger().error(f"rejected torque command ({self.rejected} so far): {exc}",
                                    throttle_duration_sec=LOG_THROTTLE)
            return
        self.commands_received += 1
        self._last_command_wall = time.monotonic()
        if self.config.mode == "realtime":
            self._end_safe_stop(tick)
            self._command, self._fade, self._fresh_command, self._running = command, None, True, True
            return
        if self.done:
            return
        if self.free_running and self.state.tick - RESUME_TICK_WINDOW <= tick < self.state.tick:
            # a late answer: the controller is back, but its torque belongs to an older state;
            # pause here (lockstep) until it answers the current one
            self._end_safe_stop(tick)
            self._published_at = time.monotonic()
            return
        if tick != self.state.tick:
            return  # an answer to an older tick (or a repeat of tick 0 while waiting)
        self._end_safe_stop(tick)
        self._command, self._fade = command, None
        self._running = True
        self._advance()

    def _republish_while_waiting(self) -> None:
        if not self._running and not self.done:
            self._publish(self.state)  # a controller may join late: it needs a state to answer

    # -- safe stop ---------------------------------------------------------------------
    @property
    def safe_stop(self) -> bool:
        """True while no controller is in charge and the sim damps the robot itself."""
        return self._safe_since_tick is not None

    @property
    def free_running(self) -> bool:
        """True while a lockstep sim steps on its own clock (the controller counts as gone)."""
        return self.safe_stop and self.config.mode == "lockstep" and not self._safe_timer.is_canceled()

    def _watchdog(self) -> None:
        if self.done or not self._running or self.free_running:
            return
        since = self._published_at if self.config.mode == "lockstep" else self._last_command_wall
        age = time.monotonic() - since
        if age <= self.config.command_timeout:
            return
        if not self.safe_stop:
            self._begin_safe_stop(age)
        if self.config.mode == "lockstep":
            self._safe_tick()  # this tick's command is missed: step it with the safe torque, wait again
            if self.state.tick - self._safe_since_tick >= FREE_RUN_AFTER_MISSES:
                self.get_logger().warning(f"{FREE_RUN_AFTER_MISSES} commands missed in a row: stepping in real "
                                          f"time with the safe torque until a controller answers",
                                          throttle_duration_sec=LOG_THROTTLE)
                self._safe_timer.reset()

    def _begin_safe_stop(self, age: float) -> None:
        p = self.safe_params
        self.command_timeouts += 1
        self._safe_since_tick = self.state.tick
        held = self._command
        if isinstance(held, ServoCommand) and not held.pure_torque:
            if self._fade is None:  # the servo fades the held command itself, from this sim time on
                self._fade = (self.state.t, p.safe_ramp_time, p.safe_damping_kd, p.safe_torque_limit)
        else:
            # what the motors really apply: the last torque as the physics clamps it (continuity of the actual torque)
            tau = held.tau_ff if isinstance(held, ServoCommand) else held
            self._tau_held = np.clip(tau, -self.sim.effort_limit, self.sim.effort_limit)
        self.get_logger().warning(
            f"controller lost: no command for tick {self.state.tick} for {age:.3f} s (command_timeout "
            f"{self.config.command_timeout} s); safe stop: fading the last command into damping "
            f"kd={p.safe_damping_kd} N m s/rad, |tau| <= {p.safe_torque_limit} N m over {p.safe_ramp_time} s "
            f"(event {self.command_timeouts})", throttle_duration_sec=LOG_THROTTLE)
        self._publish_diagnostics()

    def _end_safe_stop(self, tick: int) -> None:
        if not self.safe_stop:
            return
        ticks = self.state.tick - self._safe_since_tick
        self._safe_since_tick = None
        if self.config.mode == "lockstep":
            self._safe_timer.cancel()
        self.get_logger().info(f"controller back: command for tick {tick} after a safe stop of {ticks} ticks; "
                               f"{self.config.mode} control resumes", throttle_duration_sec=LOG_THROTTLE)
        self._publish_diagnostics()

    def _hold_safely(self) -> None:
        """Set up one safe-stop tick: the faded held torque, or the held servo command (faded by the servo)."""
        if self._fade is None:
            elapsed = (self.state.tick - self._safe_since_tick) * self.config.control_period
            self._command = safe_torques(self._tau_held, self.state.v[6:], elapsed, self.safe_params)

    def _safe_tick(self) -> None:
        """One tick of the safe stop without a command (lockstep mode)."""
        if self.done or not self.safe_stop:
            self._safe_timer.cancel()
            return
        self.missed += 1
        self.safe_ticks += 1
        self._hold_safely()
        self._advance()

    def _realtime_tick(self) -> None:
        if self.done or not self._running:
            return
        if not self._fresh_command:
            self.missed += 1
        self._fresh_command = False
        if self.safe_stop:
            self.safe_ticks += 1
            self._hold_safely()
        self._advance()
        self._keep_pace()

    def _keep_pace(self) -> None:
        """Real time: how far the sim's clock is behind the wall clock since the first stepped tick.

        A tick (its physics steps and servo periods) that ends more than one control period behind
        means the servo and physics did not keep wall-clock pace: ``missed_servo_periods`` counts the
        servo periods by which the sim fell behind at most."""
        now = time.monotonic()
        if self._pace_start is None:
            self._pace_start = (now, self.state.t)
            return
        behind = (now - self._pace_start[0]) - (self.state.t - self._pace_start[1])
        self.max_behind = max(self.max_behind, behind)
        late = self.max_behind - self.config.control_period
        self.missed_servo_periods = max(0, int(late / self.config.servo_period)) if late > 0 else 0

    def _advance(self) -> None:
        self.state = self.sim.step(self._command) if self._fade is None else \
            self.sim.step(self._command, fade=self._fade)
        self._published_at = time.monotonic()
        self._publish(self.state)
        if self.config.duration > 0 and self.state.t >= self.config.duration - 1e-9:
            self.done = True

    # -- publishing ----------------------------------------------------------------------
    def _publish(self, s: SimState) -> None:
        """This tick's topics, the controller's ``RobotState`` first (the loop waits on its answer)."""
        self.states_published += 1
        self.pub_state.publish(self._state_wire.encode(s.tick, s.t, s.q, s.v, s.tau_measured, s.foot_forces,
                                                       s.contact, s.imu_quat, s.imu_gyro, s.imu_accel,
                                                       s.mocap_position, s.mocap_quat))
        stream = self._stream_wire
        self.pub_clock.publish(stream.clock(s.t))
        self.pub_joints.publish(stream.joint_state(s.t, s.q[7:], s.v[6:], s.tau_measured))
        self.pub_forces.publish(stream.foot_forces(s.t, s.foot_forces, s.contact))
        self.pub_imu.publish(stream.imu(s.t, s.imu_quat, s.imu_gyro, s.imu_accel))
        self.pub_pose.publish(stream.pose(s.t, s.mocap_position, s.mocap_quat))
        stamp = convert.stamp(s.t)
        status = SimStatus()
        status.header.stamp = stamp
        status.tick, status.missed_commands, status.rejected_commands = s.tick, self.missed, self.rejected
        status.last_rejection, status.fallen = self.last_rejection, s.fallen
        status.base_pose_truth = convert.pose(s.truth_q[:3], s.truth_q[3:7])
        if s.servo_ff is not None:
            convert.set_servo_split(status, convert.ServoSplit(s.tau_measured, s.servo_ff, s.servo_pd, s.servo_force))
        self.pub_status.publish(status)
        if s.obstacle_contacts:
            contacts = ObstacleContacts(tick=s.tick, links=[link for link, _ in s.obstacle_contacts],
                                        normal_z=[float(z) for _, z in s.obstacle_contacts])
            contacts.header.stamp = stamp
            self.pub_contacts.publish(contacts)
        self._publish_tf(s, stamp)

    def _publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = convert.stamp(self.state.t)
        level = DiagnosticStatus.WARN if (self.missed or self.rejected or self.state.fallen) else DiagnosticStatus.OK
        message = ("fallen" if self.state.fallen else "safe stop: no controller" if self.safe_stop
                   else "running" if self._running else "waiting")
        st = DiagnosticStatus(level=level, name=NODE_NAME, hardware_id="pybullet", message=message)
        values = {"tick": self.state.tick, "sim_time": f"{self.state.t:.3f}", "missed_commands": self.missed,
                  "rejected_commands": self.rejected, "commands_received": self.commands_received,
                  "command_timeouts": self.command_timeouts, "safe_stop": str(self.safe_stop).lower(),
                  "safe_ticks": self.safe_ticks, "realtime_max_behind_s": f"{self.max_behind:.4f}",
                  "missed_servo_periods": self.missed_servo_periods,
                  "safe_since_tick": -1 if self._safe_since_tick is None else self._safe_since_tick}
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr.status = [st]
        self.pub_diag.publish(arr)

    def close(self) -> None:
        log_final(self, f"stopping at tick {self.state.tick} (t={self.state.t:.3f} s): "
                        f"{self.missed} missed, {self.rejected} rejected commands; "
                        f"{self.command_timeouts} controller losses, {self.safe_ticks} safe-stop ticks"
                        + (f"; real time: at most {self.max_behind * 1e3:.1f} ms behind the wall clock, "
                           f"{self.missed_servo_periods} missed servo periods" if self.config.mode == "realtime"
                           else ""))
        self.sim.close()


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, SimNode, args, DESCRIPTION, "sim")
