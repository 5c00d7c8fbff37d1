"""PyBullet simulation of LittleDog: the simulator core (no ROS).

``LittleDogSim(config)`` owns one explicit PyBullet client. ``reset()`` places the
robot in its nominal posture on the course; ``step(command)`` runs one control (host) period,
``control_period / physics_period`` physics steps with the default motors disabled, and
returns the measured ``SimState``. The command is either 12 joint torques (contract order,
clamped to the URDF effort limits, held for the period) or a ``ServoCommand`` for the robot's
on-board servo (``ldog_sim.servo``), which evaluates eqs. (6) and (9) every ``servo_period`` at
the joint state and foot forces of that instant. States use pinocchio conventions, converted by
``conversions.py`` only. Foot forces are the force of the ground on each foot in W,
averaged over the physics steps of the tick. Noise and latency are seeded and off
by default, so a run is reproducible from its config.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, replace

import numpy as np
import pybullet as pb

from ldog_common.fastmath import tilt_angle
from ldog_common.robot_model import GRAVITY, RobotModel, load_robot
from ldog_common.rotations import yaw_quaternion
from ldog_common.terrain import Box, Course, Field, Log, load_course, obstacle
from ldog_sim.conversions import BulletBaseState, bullet_to_pin_with_rotation, pin_to_bullet
from ldog_sim.servo import OnboardServo, TickCommand
from ldog_sim.sim_config import SimConfig
from msg_defs import contract
from msg_defs.errors import SimulationError
from msg_defs.height_map import HeightMap
from msg_defs.resources import urdf_path
from msg_defs.servo_command import ServoCommand

TERRAIN_COLOR = (0.55, 0.5, 0.45, 1.0)
OBSTACLE_COLOR = (0.85, 0.2, 0.2, 1.0)
FLOOR_HALF_THICKNESS = 0.05
SURFACE_FRICTION = 1.0
"""Lateral friction of the terrain and the obstacles. Bullet's coefficient for a pair of bodies is the
product of theirs, so with 1 here a robot link's own coefficient (``foot_friction``, ``leg_friction``)
is the pair's."""
RESET_CLEARANCE = 0.0005
"""Gap between the feet and the terrain at reset (m), so nothing starts interpenetrating."""
ZERO_JOINTS = np.zeros(contract.NUM_JOINTS)
ZERO_JOINTS.setflags(write=False)
NOISE_CHANNELS: tuple[tuple[str, int], ...] = (
    ("joint_angle", contract.NUM_JOINTS), ("joint_velocity", contract.NUM_JOINTS),
    ("foot_force", len(contract.FOOT_FRAMES) * 3), ("gyro", 3), ("accel", 3), ("mocap_position", 3))
"""Sensor noise channels (SimConfig ``noise_<name>`` standard deviations) and their sizes, in draw order."""


def _obstacles(config: SimConfig) -> tuple:
    """The config's unperceived obstacle (none at height 0)."""
    if config.obstacle_height <= 0:
        return ()
    return (obstacle(config.obstacle_x, config.obstacle_y, config.obstacle_height),)


def course_of(config: SimConfig) -> Course:
    """The course ``config`` simulates, with its unperceived obstacle (the ground truth, as built)."""
    return load_course(config.course, _obstacles(config))


def _half_extents_and_centre(box: Box) -> tuple[list[float], list[float]]:
    """A PyBullet box shape's half extents and its centre in W for ``box``."""
    return ([box.sx / 2, box.sy / 2, (box.top - box.bottom) / 2],
            [box.x, box.y, (box.top + box.bottom) / 2])


def floor_box(course: Course) -> Box:
    """The ground under ``course``: a slab whose top is the course's floor, four times the course's extent."""
    x_min, x_max, y_min, y_max = course.extent
    return Box((x_min + x_max) / 2, (y_min + y_max) / 2, 4 * (x_max - x_min), 4 * (y_max - y_min),
               course.floor, course.floor - 2 * FLOOR_HALF_THICKNESS)


def add_primitive(client: int, prim, color) -> int:
    """A static body for a course primitive (box, log or height field) in PyBullet client ``client``."""

    def call(fn, *args, **kwargs):
        return fn(*args, physicsClientId=client, **kwargs)

    if isinstance(prim, Box):
        half, pos = _half_extents_and_centre(prim)
        col = call(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=half)
        vis = call(pb.createVisualShape, pb.GEOM_BOX, halfExtents=half, rgbaColor=color)
        orn = [0, 0, 0, 1]
    elif isinstance(prim, Log):
        length = 2 * prim.y_half_span
        col = call(pb.createCollisionShape, pb.GEOM_CYLINDER, radius=prim.radius, height=length)
        vis = call(pb.createVisualShape, pb.GEOM_CYLINDER, radius=prim.radius, length=length,
                   rgbaColor=color)
        pos = [prim.x, 0.0, prim.z_axis]
        orn = pb.getQuaternionFromEuler([np.pi / 2, 0.0, 0.0])
    elif isinstance(prim, Field):
        g: HeightMap = prim.grid
        nx, ny = g.shape
        data = g.heights.T.reshape(-1)  # index i + j * nx: x fastest
        col = call(pb.createCollisionShape, pb.GEOM_HEIGHTFIELD,
                   meshScale=[g.resolution, g.resolution, 1.0], heightfieldData=data.tolist(),
                   numHeightfieldRows=nx, numHeightfieldColumns=ny)
        vis = -1
        # PyBullet centres a height field on its x-y extent and on the middle of its height range.
        pos = [(g.x0 + g.x_max) / 2, (g.y0 + g.y_max) / 2, (float(data.min()) + float(data.max())) / 2]
        orn = [0, 0, 0, 1]
    else:  # pragma: no cover - the course loader only makes these three
        raise TypeError(f"unknown primitive {prim!r}")
    body = call(pb.createMultiBody, baseMass=0.0, baseCollisionShapeIndex=col,
                baseVisualShapeIndex=vis, basePosition=pos, baseOrientation=orn)
    if isinstance(prim, Field):
        call(pb.changeVisualShape, body, -1, rgbaColor=color)
    return body


@dataclass(frozen=True)
class SimState:
    """What the robot's sensors report after a tick (``truth_*``: noise-free, no latency)."""

    tick: int
    t: float
    q: np.ndarray
    v: np.ndarray
    tau_measured: np.ndarray
    foot_forces: np.ndarray
    contact: np.ndarray
    imu_quat: np.ndarray
    imu_gyro: np.ndarray
    imu_accel: np.ndarray
    mocap_position: np.ndarray
    mocap_quat: np.ndarray
    truth_q: np.ndarray
    truth_v: np.ndarray
    fallen: bool
    obstacle_contacts: tuple[tuple[str, float], ...] = ()
    """Ground truth for analysis, no sensor: (robot link, z of the obstacle's surface normal there) for
    every contact with an unperceived obstacle in the tick's last physics step (1: its top face)."""
    leg_contacts: tuple[tuple[str, float], ...] = ()
    """Ground truth likewise for every contact of a link other than a foot (a shank, a thigh, the trunk)
    with the terrain, which the plan keeps off it: (robot link, z of the terrain's surface normal)."""
    servo_ff: np.ndarray | None = None
    """(12,) N m: the tick's mean feed-forward torque the servo applied (before clamping); with
    ``servo_pd`` and ``servo_force`` the split of what it applied (a pure torque command: all
    feed-forward). ``tau_measured`` is the tick's mean applied torque, after clamping."""
    servo_pd: np.ndarray | None = None
    servo_force: np.ndarray | None = None


class LittleDogSim:
    """The simulated robot and its course; see the module docstring."""

    def __init__(self, config: SimConfig | None = None, robot: RobotModel | None = None) -> None:
        self.config = config or SimConfig()
        self.robot = robot or load_robot(self.config.urdf or None)
        self.course: Course = course_of(self.config)
        self.client = pb.connect(pb.GUI if self.config.gui else pb.DIRECT)
        self._rng = np.random.default_rng(self.config.seed)
        self._build_world()
        self._tick = 0
        self._tau = np.zeros(contract.NUM_JOINTS)
        self._leg_touching: list[tuple[str, float]] = []
        self._servo_split = (self._tau, ZERO_JOINTS, ZERO_JOINTS)
        self.servo = OnboardServo(self.robot, self.robot.effort_limit, self.config.servo_hold_time)
        self._last_step_forces = [[0.0, 0.0, 0.0] for _ in contract.FOOT_FRAMES]
        """Ground-on-foot forces (W) of the last physics step: what the servo's force sensors read."""
        self._history: collections.deque[SimState] = collections.deque(maxlen=self.config.latency_ticks + 1)
        self._last_v_W = np.zeros(3)
        self._noise_layout: list[tuple[str, float, int, int]] = []
        for name, size in NOISE_CHANNELS:
            sigma = getattr(self.config, f"noise_{name}")
            if sigma:
                start = self._noise_layout[-1][3] if self._noise_layout else 0
                self._noise_layout.append((name, sigma, start, start + size))
        self._noise_size = self._noise_layout[-1][3] if self._noise_layout else 0

    # -- world -------------------------------------------------------------------------
    def _pb(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self.client, **kwargs)

    def _build_world(self) -> None:
        c = self.config
        self._pb(pb.resetSimulation)
        self._pb(pb.setGravity, 0.0, 0.0, -GRAVITY)
        self._pb(pb.setTimeStep, c.physics_period)
        self._pb(pb.setPhysicsEngineParameter, deterministicOverlappingPairs=1)
        self.terrain_bodies: list[int] = []
        self.obstacle_bodies: list[int] = []
        prims = (floor_box(self.course), *self.course.primitives)
        for prim in prims:
            self.terrain_bodies.append(add_primitive(self.client, prim, TERRAIN_COLOR))
        for body in self.terrain_bodies:
            self._set_surface(body)
        self._concave_ids = frozenset(body for body, prim in zip(self.terrain_bodies, prims, strict=True)
                                      if isinstance(prim, Field))
        """Height-field bodies: ``_add_foot_forces`` reads their friction as reported, whenever they were made."""
        self._obstacle_ids: frozenset[int] = frozenset()
        self._bodies_after_robot: set[int] = set()
        """Bodies created after the robot (an obstacle revealed on approach): ``_add_foot_forces`` reads
        their friction with the other sign."""
        self._fall_course = self.course
        self._reveal_probes: list[tuple[int, list[float]]] = []
        self.obstacle_revealed_tick: int | None = None
        """The tick after which the obstacles entered the world (0: there from the start; None: not yet)."""
        self.obstacle_reveal_pending = False
        """The obstacles enter at the start of the next ``step`` (``set_obstacle_height`` may still change them)."""
        if c.obstacle_reveal_distance > 0 and self.course.obstacles:
            self._fall_course = self.course.with_obstacles(())
            for vol in self.course.obstacle_reveal_volumes:
                half, centre = _half_extents_and_centre(vol)
                shape = self._pb(pb.createCollisionShape, pb.GEOM_BOX, halfExtents=half)
                self._reveal_probes.append((shape, centre))
        else:
            self._add_obstacles()
            self.obstacle_revealed_tick = 0
        self._load_robot()

    def _set_surface(self, body: int) -> None:
        self._pb(pb.changeDynamics, body, -1, lateralFriction=SURFACE_FRICTION, restitution=0.0)

    def _add_obstacles(self) -> None:
        for box in self.course.obstacle_boxes:
            body = add_primitive(self.client, box, OBSTACLE_COLOR)
            self._set_surface(body)
            self.obstacle_bodies.append(body)
        self._obstacle_ids = frozenset(self.obstacle_bodies)
        self._fall_course = self.course

    def _reveal_due(self) -> bool:
        """Whether a robot link is within ``obstacle_reveal_distance`` of an obstacle's reveal volume."""
        d = self.config.obstacle_reveal_distance
        return any(pb.getClosestPoints(bodyA=self.body, bodyB=-1, distance=d, collisionShapeB=shape,
                                       collisionShapePositionB=pos, physicsClientId=self.client)
                   for shape, pos in self._reveal_probes)

    def set_obstacle_height(self, height: float) -> None:
        """Give the not yet revealed obstacle another height (m; 0 = none): a run that shares this one's
        prefix so far then goes on exactly as one configured with ``height`` from the start."""
        if self.obstacle_revealed_tick is not None or not self._reveal_probes:
            raise SimulationError("set_obstacle_height needs obstacle_reveal_distance > 0 and an obstacle that "
                                  f"has not entered the world yet (revealed at tick {self.obstacle_revealed_tick})")
        if height <= 0:
            raise SimulationError(f"obstacle height={height!r}: a sharing run must keep its obstacle (> 0 m)")
        self.config = replace(self.config, obstacle_height=float(height))
        self.course = self.course.with_obstacles(_obstacles(self.config))

    def _load_robot(self) -> None:
        c = self.config
        path = c.urdf or str(urdf_path())
        self.body = self._pb(pb.loadURDF, path, basePosition=[0, 0, 1], flags=pb.URDF_USE_INERTIA_FROM_FILE)
        by_name = {}
        self._link_names = {-1: self._pb(pb.getBodyInfo, self.body)[0].decode()}
        for j in range(self._pb(pb.getNumJoints, self.body)):
            info = self._pb(pb.getJointInfo, self.body, j)
            by_name[info[1].decode()] = j
            by_name[info[12].decode()] = j  # child link name -> link index
            self._link_names[j] = info[12].decode()
        self.joint_ids = [by_name[n] for n in contract.JOINT_NAMES]
        self.foot_links = [by_name[f] for f in contract.FOOT_FRAMES]
        self._foot_index = {link: i for i, link in enumerate(self.foot_links)}
        self.r_B_com = np.asarray(self._pb(pb.getDynamicsInfo, self.body, -1)[3])
        self.effort_limit = self.robot.effort_limit.copy()
        self._effort_limits = self.effort_limit.tolist()
        for link in [-1, *range(self._pb(pb.getNumJoints, self.body))]:  # the feet get foot_friction below
            self._pb(pb.changeDynamics, self.body, link, linearDamping=0.0, angularDamping=0.0,
                     jointDamping=c.joint_damping, lateralFriction=c.leg_friction)
        for link in self.foot_links:
            self._pb(pb.changeDynamics, self.body, link, lateralFriction=c.foot_friction, restitution=0.0)
            if c.contact_model == "compliant":
                self._pb(pb.changeDynamics, self.body, link, contactStiffness=c.contact_stiffness,
                         contactDamping=c.contact_damping)
        # Torque control: the default velocity motors must be switched off (force 0);
        # joint friction is modelled as such a motor holding zero velocity.
        self._pb(pb.setJointMotorControlArray, self.body, self.joint_ids, pb.VELOCITY_CONTROL,
                 targetVelocities=[0.0] * contract.NUM_JOINTS, forces=[c.joint_friction] * contract.NUM_JOINTS)

    # -- state ---------------------------------------------------------------------------
    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Put the robot in configuration q with velocity v (pinocchio conventions)."""
        base, jq, jv = pin_to_bullet(q, v, self.r_B_com)
        self._pb(pb.resetBasePositionAndOrientation, self.body, base.p_W_com.tolist(), base.quat_WB.tolist())
        self._pb(pb.resetBaseVelocity, self.body, base.v_W_com.tolist(), base.omega_W.tolist())
        for jid, a, w in zip(self.joint_ids, jq, jv, strict=True):
            self._pb(pb.resetJointState, self.body, jid, float(a), float(w))
        self._last_v_W = base.v_W_com.copy()

    def true_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free (q, v) in pinocchio conventions."""
        q, v, _, _ = self._true_state()
        return q, v

    def _true_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free (q, v), R_WB and PyBullet's base COM velocity in W."""
        client, body = self.client, self.body
        pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        lin, ang = pb.getBaseVelocity(body, physicsClientId=client)
        js = pb.getJointStates(body, self.joint_ids, physicsClientId=client)
        base = BulletBaseState(pos, quat, lin, ang)
        q, v, R_WB = bullet_to_pin_with_rotation(base, [s[0] for s in js], [s[1] for s in js], self.r_B_com)
        return q, v, R_WB, np.array(lin)

    def standing_configuration(self, x: float | None = None, y: float | None = None) -> np.ndarray:
        """The nominal posture with the lowest foot just above the terrain at (x, y)."""
        import pinocchio as pin

        q = self.robot.q_nominal.copy()
        q[0] = self.config.start_x if x is None else x
        q[1] = self.config.start_y if y is None else y
        q[2] = 0.0
        q[3:7] = yaw_quaternion(self.config.start_yaw)
        data = self.robot.data()
        pin.framesForwardKinematics(self.robot.model, data, q)
        lift = max(float(self.course.height(*data.oMf[f].translation[:2])) - (data.oMf[f].translation[2]
                   - self.robot.foot_radius) for f in self.robot.foot_frames)
        q[2] = lift + RESET_CLEARANCE
        return q

    def reset(self, q: np.ndarray | None = None) -> SimState:
        """Start a run: robot at ``q`` (default: nominal standing) at rest, tick 0."""
        q0 = self.standing_configuration() if q is None else np.asarray(q, dtype=float)
        if self._reveal_probes:  # a revealing obstacle leaves the world again until the robot comes near
            for body in self.obstacle_bodies:
                self._pb(pb.removeBody, body)
            self.obstacle_bodies, self._obstacle_ids = [], frozenset()
            self._bodies_after_robot = set()  # PyBullet reuses a removed body's id
            self._fall_course = self.course.with_obstacles(())
            self.obstacle_revealed_tick, self.obstacle_reveal_pending = None, False
        self.set_state(q0, np.zeros(contract.NV))
        self._tick = 0
        self._tau = np.zeros(contract.NUM_JOINTS)
        self._servo_split = (self._tau, ZERO_JOINTS, ZERO_JOINTS)
        self._last_step_forces = [[0.0, 0.0, 0.0] for _ in self.foot_links]
        self._history.clear()
        self._rng = np.random.default_rng(self.config.seed)
        state = self._measure([[0.0, 0.0, 0.0] for _ in self.foot_links], self._last_v_W)
        self._history.append(state)
        return state

    def step(self, command: np.ndarray | ServoCommand,
             fade: tuple[float, float, float, float] | None = None) -> SimState:
        """Run one control period; the new measured state.

        ``command``: (12,) joint torques (contract order, held for the period) or a ``ServoCommand``
        for the on-board servo (``ldog_sim.servo``: evaluated every ``servo_period`` at the measured
        joint state; a pure torque command is applied as torques). ``fade`` = (t_lost, ramp_time,
        damping_kd, torque_limit): the servo fades the command into damping (the safe stop).
        """
        if isinstance(command, ServoCommand):
            if command.pure_torque and fade is None:
                return self.step(command.tau_ff)
            return self._step_servo(command, fade)
        tau = np.asarray(command, dtype=float)
        # Per-tick work on a dozen numbers is done in floats: after a physics step numpy's
        # per-call cost (~10-30 µs each, cold caches) is many times the arithmetic.
        values = tau.tolist() if tau.shape == (contract.NUM_JOINTS,) else None
        if values is None or not all(map(math.isfinite, values)):
            raise ValueError(f"tau must be {contract.NUM_JOINTS} finite torques, got {tau!r}")
        torques = [min(max(t, -lim), lim) for t, lim in zip(values, self._effort_limits, strict=True)]
        self._tau = np.array(torques)
        self._reveal_if_pending()
        client, body = self.client, self.body
        forces = [[0.0, 0.0, 0.0] for _ in self.foot_links]
        touching: list[tuple[str, float]] = []
        for _ in range(self.config.substeps):
            pb.setJointMotorControlArray(body, self.joint_ids, pb.TORQUE_CONTROL, forces=torques,
                                         physicsClientId=client)
            pb.stepSimulation(physicsClientId=client)
            touching.clear()
            self._add_foot_forces(forces, touching)
        self._servo_split = (self._tau, ZERO_JOINTS, ZERO_JOINTS)
        return self._finish_tick(forces, touching)

    def _step_servo(self, command: ServoCommand, fade: tuple[float, float, float, float] | None) -> SimState:
        """One control period with the on-board servo evaluating ``command`` every servo period.

        Outside the safe stop the servo runs on float lists (``OnboardServo.evaluate_floats``),
        with the fade on numpy arrays (``evaluate``); both give the same numbers."""
        command.validate()
        self._reveal_if_pending()
        client, body, c, servo = self.client, self.body, self.config, self.servo
        t0 = self._tick * c.control_period
        joint_ids = self.joint_ids
        n = contract.NUM_JOINTS
        # the tick's sums of the applied torque and of its u_ff, u_PD, u_F parts, in evaluation order
        sums = [[0.0] * n for _ in range(4)]
        tc = TickCommand(command)

        def torques_at(k: int) -> list[float]:
            js = pb.getJointStates(body, joint_ids, physicsClientId=client)
            q_j, v_j = [s[0] for s in js], [s[1] for s in js]
            quat = pb.getBasePositionAndOrientation(body, physicsClientId=client)[1] if tc.uses_force else None
            t = t0 + k * c.physics_period
            if fade is None:
                tau, u_pd, u_f = servo.evaluate_floats(tc, t, q_j, v_j, quat, self._last_step_forces)
                parts = (tau, tc.tau_ff, u_pd, u_f)
            else:
                parts = tuple(a.tolist() for a in servo.evaluate(command, t, np.array(q_j), np.array(v_j), quat,
                                                                  np.array(self._last_step_forces), fade))
            for i, part in enumerate(parts):
                sums[i] = [a + b for a, b in zip(sums[i], part, strict=True)]
            return parts[0]

        forces, touching = self._substeps(torques_at, c.servo_substeps)
        evaluations = c.substeps // c.servo_substeps
        self._tau, *split = (np.array(part) / evaluations for part in sums)
        self._servo_split = tuple(split)
        return self._finish_tick(forces, touching)

    def _substeps(self, torques_at, every: int) -> tuple[list[list[float]], list[tuple[str, float]]]:
        """The tick's physics steps, the joint torques set from ``torques_at(k)`` at every ``every``-th
        step k; the sums of the foot forces over the steps and the obstacle contacts of the last."""
        client, body, joint_ids = self.client, self.body, self.joint_ids
        forces = [[0.0, 0.0, 0.0] for _ in self.foot_links]
        touching: list[tuple[str, float]] = []
        torques: list[float] = []
        for k in range(self.config.substeps):
            if k % every == 0:
                torques = torques_at(k)
            pb.setJointMotorControlArray(body, joint_ids, pb.TORQUE_CONTROL, forces=torques,
                                         physicsClientId=client)
            pb.stepSimulation(physicsClientId=client)
            touching.clear()
            step_forces = [[0.0, 0.0, 0.0] for _ in self.foot_links]
            self._add_foot_forces(forces, touching, step_forces)
            self._last_step_forces = step_forces
        return forces, touching

    def _reveal_if_pending(self) -> None:
        if self.obstacle_reveal_pending:
            self._add_obstacles()
            self._bodies_after_robot = set(self.obstacle_bodies)
            self.obstacle_reveal_pending = False
            self.obstacle_revealed_tick = self._tick

    def _finish_tick(self, forces: list[list[float]], touching: list[tuple[str, float]]) -> SimState:
        """Average the tick's foot forces, measure, apply the sensor latency, check the reveal."""
        n = self.config.substeps
        forces = [[f / n for f in foot] for foot in forces]
        v_before = self._last_v_W
        self._tick += 1
        state = self._measure(forces, v_before, tuple(touching), tuple(self._leg_touching))
        self._history.append(state)
        if self.obstacle_revealed_tick is None and self._reveal_due():
            self.obstacle_reveal_pending = True
        return self._history[0]

    def apply_push(self, force_W: np.ndarray) -> None:
        """Apply an external force (N, world frame) at the body origin for the next physics step."""
        pos = self._pb(pb.getBasePositionAndOrientation, self.body)[0]
        self._pb(pb.applyExternalForce, self.body, -1, list(map(float, force_W)), list(pos), pb.WORLD_FRAME)

    def _add_foot_forces(self, sums: list[list[float]], touching: list[tuple[str, float]],
                         step: list[list[float]] | None = None) -> None:
        """Add this physics step's force of the ground (and obstacles) on each foot (W) to ``sums``
        (and to ``step``, if given); append (link, normal z) of each contact with an obstacle to ``touching``
        and of each other link than a foot with the terrain to ``_leg_touching`` (this step's only)."""
        legs = self._leg_touching = []
        # One query for the whole robot (not one per foot), summed in plain floats.
        after_robot, concave = self._bodies_after_robot, self._concave_ids
        for cp in pb.getContactPoints(bodyA=self.body, physicsClientId=self.client):
            if cp[2] in self._obstacle_ids:
                touching.append((self._link_names[cp[3]], cp[7][2]))
            i = self._foot_index.get(cp[3])
            if i is None:  # a shank or the trunk touching something: not a foot sensor
                if cp[2] not in self._obstacle_ids:
                    legs.append((self._link_names[cp[3]], cp[7][2]))
                continue
            # contactNormalOnB points from B (ground) towards A (the foot), so the normal force on
            # the foot is +n. PyBullet turns the pair so that A is the robot and flips the normal,
            # but it reports the lateral friction in Bullet's own pair order. For convex shapes that
            # order follows the bodies' creation: against a box or log created before the robot
            # (the floor, the course) the friction on the foot is -f d, against one created after
            # it (a revealed obstacle) +f d. Against a height field (concave) it is +f d whichever
            # was made first (measured both ways; Bullet's convex-concave pair keeps the foot first).
            # test_sim_core checks all three with a steady push: the feet's forces sum to minus
            # the push (and plus the weight).
            s = 1.0 if cp[2] in after_robot or cp[2] in concave else -1.0
            fn, n, f1, d1, f2, d2 = cp[9], cp[7], s * cp[10], cp[11], s * cp[12], cp[13]
            acc = sums[i]
            if step is None:
                for a in range(3):
                    acc[a] += fn * n[a] + f1 * d1[a] + f2 * d2[a]
            else:
                mine = step[i]
                for a in range(3):
                    f = fn * n[a] + f1 * d1[a] + f2 * d2[a]
                    acc[a] += f
                    mine[a] += f

    def _measure(self, forces: list[list[float]], v_before_W: np.ndarray,
                 obstacle_contacts: tuple[tuple[str, float], ...] = (),
                 leg_contacts: tuple[tuple[str, float], ...] = ()) -> SimState:
        """The sensors' view of the state after a tick; ``v_before_W`` the body COM velocity a tick ago,
        ``obstacle_contacts`` and ``leg_contacts`` the ground truth passed through (``SimState``)."""
        c = self.config
        q, v, R_WB, v_W_com = self._true_state()
        noise = self._noise()
        qm, vm = q.copy(), v.copy()
        if c.noise_joint_angle:
            qm[7:] += noise["joint_angle"]
        if c.noise_joint_velocity:
            vm[6:] += noise["joint_velocity"]
        f = np.array(forces)
        fm = f + noise["foot_force"].reshape(f.shape) if c.noise_foot_force else f
        gyro = v[3:6] + noise["gyro"] if c.noise_gyro else v[3:6].copy()
        accel_W = (v_W_com - v_before_W) / c.control_period
        accel_W[2] += GRAVITY
        accel = accel_W @ R_WB  # R_WBᵀ (a_W + g)
        if c.noise_accel:
            accel = accel + noise["accel"]
        mocap = q[0:3] + noise["mocap_position"] if c.noise_mocap_position else q[0:3].copy()
        qm[0:3] = mocap
        self._last_v_W = v_W_com
        threshold2 = c.contact_threshold * c.contact_threshold
        contact = np.array([fx * fx + fy * fy + fz * fz > threshold2 for fx, fy, fz in forces])
        quat = q[3:7]
        return SimState(
            tick=self._tick, t=self._tick * c.control_period, q=qm, v=vm, tau_measured=self._tau.copy(),
            foot_forces=fm, contact=contact, imu_quat=quat.copy(), imu_gyro=gyro, imu_accel=accel,
            mocap_position=mocap, mocap_quat=quat.copy(), truth_q=q, truth_v=v,
            fallen=self._fallen(q, float(R_WB[2, 2]), v_W_com), obstacle_contacts=obstacle_contacts,
            leg_contacts=leg_contacts,
            servo_ff=self._servo_split[0], servo_pd=self._servo_split[1], servo_force=self._servo_split[2],
        )

    def _noise(self) -> dict[str, np.ndarray]:
        """This tick's sensor noise, one draw per tick: the enabled channels of ``NOISE_CHANNELS``.

        One ``standard_normal`` call for all channels, cut in channel order and scaled: the
        same numbers as one ``normal(0, sigma, size)`` call per channel in that order.
        """
        if not self._noise_layout:
            return {}
        z = self._rng.standard_normal(self._noise_size)
        return {name: sigma * z[start:stop] for name, sigma, start, stop in self._noise_layout}

    def _fallen(self, q: np.ndarray, cos_tilt: float, v_W_com: np.ndarray) -> bool:
        """Body too low over the terrain, too tilted, or thrown (COM faster than ``fall_speed``)."""
        c = self.config
        x, y, z = q[0:3].tolist()
        clearance = z - self._fall_course.height_at(x, y, perceived=False)
        if clearance < c.fall_height or tilt_angle(cos_tilt) > c.fall_tilt:
            return True
        vx, vy, vz = v_W_com.tolist()
        return c.fall_speed > 0.0 and vx * vx + vy * vy + vz * vz > c.fall_speed * c.fall_speed

    # -- exports -------------------------------------------------------------------------
    def perceived_height_map(self, resolution: float | None = None) -> HeightMap:
        """The map handed to the planner: the course without unperceived obstacles."""
        return self.course.height_map(resolution or self.config.map_resolution)

    def close(self) -> None:
        if self.client >= 0 and pb.isConnected(physicsClientId=self.client):
            pb.disconnect(physicsClientId=self.client)
        self.client = -1

    def __enter__(self) -> LittleDogSim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
