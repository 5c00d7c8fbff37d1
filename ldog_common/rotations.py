"""Rotations and angles shared by the planner, the controller and the simulator.

ZYX Euler angles (R = Rz(yaw) Ry(pitch) Rx(roll)), quaternions as (x, y, z, w) like
pinocchio's and PyBullet's, angles in rad wrapped to [-π, π).
"""

from __future__ import annotations

import math

import numpy as np


def yaw_of(quat_xyzw) -> float:
    """ZYX yaw (rad) of the rotation ``quat_xyzw`` (x, y, z, w)."""
    x, y, z, w = (float(c) for c in quat_xyzw)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_quaternion(yaw: float) -> np.ndarray:
    """(x, y, z, w) of a rotation by ``yaw`` about world z."""
    return np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def rotation_zyx(yaw, pitch, roll) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), vectorised over broadcast angle arrays: (..., 3, 3).

    Three plain floats (the per-tick path of ``WalkPlan.sample``) take scalar math, which is
    several times cheaper than the broadcast and gives the same numbers.
    """
    if isinstance(yaw, float | int) and isinstance(pitch, float | int) and isinstance(roll, float | int):
        return np.array(rotation_zyx_rows(yaw, pitch, roll))
    y, p, r = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (yaw, pitch, roll)))
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty(y.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = -sp, cp * sr, cp * cr
    return R


def rotation_zyx_rows(yaw: float, pitch: float, roll: float) -> tuple[tuple[float, float, float], ...]:
    """The rows of ``rotation_zyx`` for scalar angles, as floats."""
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def quaternion_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of ``rotation_zyx(yaw, pitch, roll)`` (scalar angles)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy])


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
