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
from ldog_msgs.msg import FootForces, RobotState, TorqueCommand
from ldog_msgs.msg import HeightMap as HeightMapMsg

from msg_defs import contract
from msg_defs.errors import ConfigError, MessageError
from msg_defs.height_map import HeightMap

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


def stamp(t: float) -> Time:
    ns = round(t * NS_PER_S)
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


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


def _sized(name: str, values, size: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (size,):
        raise MessageError(f"{name} has {arr.size} values, expected {size}")
    return _finite(name, arr)


def joint_order(names, expected: tuple[str, ...] = contract.JOINT_NAMES) -> np.ndarray | None:
    """Permutation putting ``names`` in contract order (None if already in order).

    Raises MessageError for unknown, missing or repeated names.
    """
    names = tuple(names)
    if names == expected:
        return None
    unknown = sorted(set(names) - set(expected))
    missing = sorted(set(expected) - set(names))
    if unknown or missing or len(names) != len(expected):
        raise MessageError(f"joint names do not match the contract: unknown {unknown}, missing {missing}, "
                           f"got {len(names)} names; valid: {', '.join(expected)}")
    index = {n: i for i, n in enumerate(names)}
    return np.array([index[n] for n in expected])


def torque_command(tick: int, t: float, effort: np.ndarray) -> TorqueCommand:
    msg = TorqueCommand()
    msg.header.stamp = stamp(t)
    msg.tick = int(tick)
    msg.joint_names = list(contract.JOINT_NAMES)
    msg.effort = f64(effort)
    return msg


def torques_from_msg(msg: TorqueCommand) -> np.ndarray:
    """The 12 torques of a command in contract order; MessageError if malformed."""
    order = joint_order(msg.joint_names)
    tau = _sized("effort", msg.effort, contract.NUM_JOINTS)
    return tau if order is None else tau[order]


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


def foot_forces_msg(t: float, forces: np.ndarray, contact: np.ndarray) -> FootForces:
    msg = FootForces()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = contract.WORLD_FRAME
    msg.foot_names = list(contract.FOOT_FRAMES)
    msg.forces = [vec3(f) for f in forces]
    msg.contact = [bool(c) for c in contact]
    return msg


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
    q = _sized("q", msg.q, contract.NQ)
    v = _sized("v", msg.v, contract.NV)
    tau = _sized("tau_measured", msg.tau_measured, contract.NUM_JOINTS)
    norm = float(np.linalg.norm(q[3:7]))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise MessageError(f"base quaternion {q[3:7].tolist()} has norm {norm:.4f}, expected 1")
    q = q.copy()
    q[3:7] /= norm
    if order is not None:
        q[7:], v[6:], tau = q[7:][order], v[6:][order], tau[order]
    if tuple(msg.foot_names) != contract.FOOT_FRAMES:
        raise MessageError(f"foot_names must be {contract.FOOT_FRAMES}, got {tuple(msg.foot_names)}")
    forces = _sized("foot_forces", msg.foot_forces, 3 * len(contract.LEGS)).reshape(len(contract.LEGS), 3)
    contact = np.array(msg.contact, dtype=bool) if len(msg.contact) == len(contract.LEGS) else forces[:, 2] > 0
    return MeasuredState(int(msg.tick), seconds(msg.header.stamp), q, v, tau, forces, contact)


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
