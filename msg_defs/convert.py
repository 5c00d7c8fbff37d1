"""Conversions between the core's arrays and the ldog/ROS messages, with validation.

Every node converts through here, so message layout is known in one place. Incoming
messages are checked (sizes, names, finiteness, quaternion norm) and a bad one raises
``MessageError`` naming the offending field and values; nodes refuse it and go on.
"""

from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Vector3
from ldog_msgs.msg import HeightMap as HeightMapMsg
from ldog_msgs.msg import RobotState, SimStatus, TorqueCommand

from msg_defs import contract
from msg_defs.errors import ConfigError, MessageError
from msg_defs.height_map import HeightMap
from msg_defs.servo_command import FOOT_DIM, NUM_FEET, ServoCommand

NS_PER_S = 1_000_000_000
JOINT_NAME_LIST = list(contract.JOINT_NAMES)
FOOT_NAME_LIST = list(contract.FOOT_FRAMES)
QUAT_NORM_TOLERANCE = 0.05
"""A received base quaternion may deviate this much from unit norm before it is refused."""


def f64(values) -> array.array:
    """A float64 sequence field's value without rosidl's per-element checks (fast)."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def stamp_parts(t: float) -> tuple[int, int]:
    """(sec, nanosec) of the time ``t`` (s), rounded to the nanosecond."""
    return divmod(round(t * NS_PER_S), NS_PER_S)


def stamp(t: float) -> Time:
    sec, nanosec = stamp_parts(t)
    return Time(sec=sec, nanosec=nanosec)


def seconds(stamp_msg: Time) -> float:
    return stamp_msg.sec + stamp_msg.nanosec / NS_PER_S


def vec3(a) -> Vector3:
    return Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def point(a) -> Point:
    return Point(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def pose(p, quat) -> Pose:
    out = Pose()
    out.position = point(p)
    out.orientation.x, out.orientation.y, out.orientation.z, out.orientation.w = (float(c) for c in quat)
    return out


def xyz(msg) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.z])


def _finite(name: str, arr: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        raise MessageError(f"{name} holds NaN/inf at indices {bad.tolist()}: {arr.ravel()[bad].tolist()}")
    return arr


def _shaped(name: str, values, size: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (size,):
        raise MessageError(f"{name} has {arr.size} values, expected {size}")
    return arr


def _sized(name: str, values, size: int) -> np.ndarray:
    return _finite(name, _shaped(name, values, size))


def joint_order(names, expected: tuple[str, ...] = contract.JOINT_NAMES, what: str = "joint") -> np.ndarray | None:
    """Permutation putting ``names`` in contract order (None if already in order).

    Raises MessageError for unknown, missing or repeated names (``what``: "joint" or "foot").
    """
    names = tuple(names)
    if names == expected:
        return None
    unknown = sorted(set(names) - set(expected))
    missing = sorted(set(expected) - set(names))
    if unknown or missing or len(names) != len(expected):
        raise MessageError(f"{what} names do not match the contract: unknown {unknown}, missing {missing}, "
                           f"got {len(names)} names; valid: {', '.join(expected)}")
    index = {n: i for i, n in enumerate(names)}
    return np.array([index[n] for n in expected])


def torque_command(tick: int, t: float, effort: np.ndarray) -> TorqueCommand:
    """A pure torque command: ``effort`` (12, N m, contract order) is the whole joint torque; the
    servo arrays stay empty (the .msg reads empty as zeros)."""
    msg = TorqueCommand()
    msg.header.stamp = stamp(t)
    msg.tick = int(tick)
    msg.joint_names = JOINT_NAME_LIST
    msg.effort = f64(effort)
    return msg


def torque_command_msg(tick: int, command: ServoCommand) -> TorqueCommand:
    """``command`` on the wire, answering ``tick``. A pure torque command sends ``tau_ff`` only
    (its references and F̂ do nothing in the servo); any other sends every servo array."""
    msg = torque_command(tick, command.t, command.tau_ff)
    if command.pure_torque:
        return msg
    msg.position = f64(command.q_ref)
    msg.velocity = f64(command.v_ref)
    msg.kp = f64(command.kp)
    msg.kd = f64(command.kd)
    msg.foot_names = FOOT_NAME_LIST
    msg.contact_forces_predicted = f64(command.f_hat)
    msg.kf = f64(command.kf)
    return msg


SERVO_JOINT_FIELDS = ("position", "velocity", "kp", "kd")
"""TorqueCommand arrays per joint besides ``effort``: q_ref, v_ref, kp, kd of ServoCommand."""
SERVO_FOOT_FIELDS = ("contact_forces_predicted", "kf")
GAIN_FIELDS = ("kp", "kd", "kf")
SERVO_SIZES = (("effort", contract.NUM_JOINTS), *((f, contract.NUM_JOINTS) for f in SERVO_JOINT_FIELDS),
                ("contact_forces_predicted", NUM_FEET * FOOT_DIM), ("kf", NUM_FEET))
"""Every array of a servo command and its size, in ServoCommand's field order."""


def _is_pure_torque_layout(msg: TorqueCommand) -> bool:
    """True when every servo array is empty (a pure torque command)."""
    return not (msg.foot_names or any(len(getattr(msg, f)) for f in (*SERVO_JOINT_FIELDS, *SERVO_FOOT_FIELDS)))


def _nonnegative(name: str, arr: np.ndarray) -> np.ndarray:
    if np.any(arr < 0.0):
        bad = np.flatnonzero(arr.ravel() < 0.0)
        raise MessageError(f"{name} must be >= 0; indices {bad.tolist()} hold {arr.ravel()[bad].tolist()}")
    return arr


def servo_command_from_msg(msg: TorqueCommand) -> ServoCommand:
    """Validate and convert a TorqueCommand (arrays put in contract order by name).

    MessageError names the field and values: unknown, missing or repeated joint or foot names,
    arrays of the wrong size (each servo array is empty in a pure torque command, else full),
    NaN/inf, negative gains.
    """
    order = joint_order(msg.joint_names)
    t = seconds(msg.header.stamp)
    if _is_pure_torque_layout(msg):
        return checked_torque_command(t, msg.effort, order)
    arrays = [_shaped(name, getattr(msg, name), size) for name, size in SERVO_SIZES]
    feet = joint_order(msg.foot_names, contract.FOOT_FRAMES, "foot")
    return checked_servo_command(t, arrays, order, feet)


def checked_torque_command(t: float, effort, order: np.ndarray | None = None) -> ServoCommand:
    """A pure torque command from its ``effort`` in the order ``order`` puts back (None: contract
    order); MessageError if it is not 12 finite values."""
    tau = _sized("effort", effort, contract.NUM_JOINTS)
    return ServoCommand(t, tau if order is None else tau[order])


def checked_servo_command(t: float, arrays: list[np.ndarray], order: np.ndarray | None = None,
                          feet: np.ndarray | None = None) -> ServoCommand:
    """A servo command from its arrays of the right sizes, in ``SERVO_SIZES``' order, with the
    joint and foot permutations ``order`` and ``feet`` put back (None: contract order);
    MessageError for NaN/inf or negative gains."""
    if not np.isfinite(np.concatenate(arrays)).all():  # one check for all; the slow path names the field
        for (name, _), arr in zip(SERVO_SIZES, arrays, strict=True):
            _finite(name, arr)
    tau, q_ref, v_ref, kp, kd, f_hat, kf = arrays
    if min(kp.min(), kd.min(), kf.min()) < 0.0:
        for name, gain in zip(GAIN_FIELDS, (kp, kd, kf), strict=True):
            _nonnegative(name, gain)
    if order is not None:
        tau, q_ref, v_ref, kp, kd = tau[order], q_ref[order], v_ref[order], kp[order], kd[order]
    f_hat = f_hat.reshape(NUM_FEET, FOOT_DIM)
    if feet is not None:
        f_hat, kf = f_hat[feet], kf[feet]
    return ServoCommand(t, tau, q_ref, v_ref, kp, kd, f_hat, kf)


def torques_from_msg(msg: TorqueCommand) -> np.ndarray:
    """The 12 torques of a pure torque command in contract order; MessageError if malformed or if
    the command has servo gains (its torque depends on the state the servo measures: use
    ``servo_command_from_msg``)."""
    command = servo_command_from_msg(msg)
    if not command.pure_torque:
        raise MessageError(f"torque command of tick {msg.tick} is not a pure torque command (kp, kd or kf "
                           f"nonzero: kp {command.kp.tolist()}, kd {command.kd.tolist()}, kf "
                           f"{command.kf.tolist()}); its joint torque is the servo's, read it with "
                           f"servo_command_from_msg")
    return command.tau_ff


@dataclass(frozen=True)
class ServoSplit:
    """What the sim's servo did in one tick (SimStatus), contract joint order, N m, tick means:
    the applied (clamped) torque and the feed-forward, PD and force terms before clamping."""

    applied: np.ndarray
    feedforward: np.ndarray
    pd: np.ndarray
    force: np.ndarray


SERVO_SPLIT_FIELDS = ("tau_applied", "tau_servo_feedforward", "tau_servo_pd", "tau_servo_force")
"""SimStatus arrays of the servo split, in the order of ServoSplit's fields."""


def set_servo_split(msg: SimStatus, split: ServoSplit) -> SimStatus:
    """Fill ``msg``'s servo split fields (and its joint names) from ``split``."""
    msg.joint_names = JOINT_NAME_LIST
    for name, values in zip(SERVO_SPLIT_FIELDS, (split.applied, split.feedforward, split.pd, split.force),
                            strict=True):
        setattr(msg, name, f64(values))
    return msg


def servo_split_from_msg(msg: SimStatus) -> ServoSplit | None:
    """The servo split of a SimStatus in contract order; None if it has none (a SimStatus layout
    without it, or empty arrays); MessageError if malformed."""
    if not any(len(getattr(msg, name, ())) for name in SERVO_SPLIT_FIELDS):
        return None
    order = joint_order(msg.joint_names)
    arrays = [_sized(name, getattr(msg, name), contract.NUM_JOINTS) for name in SERVO_SPLIT_FIELDS]
    return ServoSplit(*(a if order is None else a[order] for a in arrays))


@dataclass(frozen=True)
class MeasuredState:
    """A RobotState message as arrays (contract order, pinocchio conventions)."""

    tick: int
    t: float
    q: np.ndarray
    v: np.ndarray
    tau_measured: np.ndarray
    foot_forces: np.ndarray
    contact: np.ndarray


def robot_state_msg(tick: int, t: float, q, v, tau, forces, contact, imu_quat, imu_gyro, imu_accel,
                    mocap_position, mocap_quat) -> RobotState:
    msg = RobotState()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.tick = int(tick)
    msg.joint_names = JOINT_NAME_LIST
    msg.q = f64(q)
    msg.v = f64(v)
    msg.tau_measured = f64(tau)
    msg.foot_names = FOOT_NAME_LIST
    msg.foot_forces = f64(forces)
    msg.contact = [bool(c) for c in contact]
    msg.imu_orientation = f64(imu_quat)
    msg.imu_angular_velocity = f64(imu_gyro)
    msg.imu_linear_acceleration = f64(imu_accel)
    msg.mocap_pose = f64(np.concatenate([mocap_position, mocap_quat]))
    return msg


def state_from_msg(msg: RobotState) -> MeasuredState:
    """Validate and convert a RobotState; MessageError names what is wrong."""
    order = joint_order(msg.joint_names)
    contact = msg.contact if len(msg.contact) == len(contract.LEGS) else None
    return checked_state(int(msg.tick), seconds(msg.header.stamp), msg.q, msg.v, msg.tau_measured,
                         msg.foot_forces, contact, order, tuple(msg.foot_names))


def checked_state(tick: int, t: float, q, v, tau, foot_forces, contact, order: np.ndarray | None = None,
                  foot_names: tuple[str, ...] = contract.FOOT_FRAMES) -> MeasuredState:
    """A MeasuredState from a RobotState's arrays, with its joint permutation ``order`` put back
    (None: contract order); ``contact`` None reads it from the normal forces. MessageError for a
    wrong size, NaN/inf, a base quaternion off unit norm or other foot names."""
    q = _shaped("q", q, contract.NQ)
    v = _shaped("v", v, contract.NV)
    tau = _shaped("tau_measured", tau, contract.NUM_JOINTS)
    forces = _shaped("foot_forces", foot_forces, 3 * len(contract.LEGS))
    arrays = (("q", q), ("v", v), ("tau_measured", tau), ("foot_forces", forces))
    if not np.isfinite(np.concatenate([a for _, a in arrays])).all():  # one check; the slow path names the field
        for name, arr in arrays:
            _finite(name, arr)
    norm = float(np.linalg.norm(q[3:7]))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise MessageError(f"base quaternion {q[3:7].tolist()} has norm {norm:.4f}, expected 1")
    q = q.copy()
    q[3:7] /= norm
    if order is not None:
        q[7:], v[6:], tau = q[7:][order], v[6:][order], tau[order]
    if foot_names != contract.FOOT_FRAMES:
        raise MessageError(f"foot_names must be {contract.FOOT_FRAMES}, got {foot_names}")
    forces = forces.reshape(len(contract.LEGS), 3)
    contact = np.array(contact, dtype=bool) if contact is not None else forces[:, 2] > 0
    return MeasuredState(tick, t, q, v, tau, forces, contact)


def height_map_msg(hmap: HeightMap, t: float = 0.0) -> HeightMapMsg:
    msg = HeightMapMsg()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.x0, msg.y0, msg.resolution = float(hmap.x0), float(hmap.y0), float(hmap.resolution)
    msg.nx, msg.ny = (int(n) for n in hmap.shape)
    msg.heights = hmap.heights.astype(np.float32).ravel().tolist()
    return msg


def height_map_from_msg(msg: HeightMapMsg) -> HeightMap:
    """Validate and convert a HeightMap; MessageError for a wrong size, holes (NaN/inf) or bad geometry."""
    grid = np.asarray(msg.heights, dtype=float)
    if grid.size != msg.nx * msg.ny:
        raise MessageError(f"height map has {grid.size} heights, expected nx*ny = {msg.nx * msg.ny}")
    _finite("height map origin (x0, y0)", np.array([msg.x0, msg.y0]))
    if not np.all(np.isfinite(grid)):
        holes = int(np.count_nonzero(~np.isfinite(grid)))
        raise MessageError(f"height map has {holes} of {grid.size} cells NaN/inf (holes); every cell needs a "
                           f"finite height")
    try:
        return HeightMap(msg.x0, msg.y0, msg.resolution, grid.reshape(msg.nx, msg.ny))
    except ConfigError as exc:
        raise MessageError(f"height map message: {exc}") from exc
