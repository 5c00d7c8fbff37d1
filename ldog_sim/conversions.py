"""The one place where PyBullet and pinocchio states are converted.

PyBullet reports a multibody base by its *centre of mass* (position, world-frame
linear velocity of the COM, world-frame angular velocity). Pinocchio's free-flyer
uses the *link frame* origin and expresses the base twist in the *base frame* B:

    p_W_B    = p_W_com - R_WB r_B_com
    v_B      = R_WBᵀ (v_W_com - ω_W × (R_WB r_B_com))
    ω_B      = R_WBᵀ ω_W

where ``r_B_com`` is the base's inertial offset in B (zero for LittleDog's body, kept
for generality). Both libraries order quaternions (x, y, z, w). Joint order: PyBullet
numbers joints as they appear in the URDF; ``joint_indices`` maps the contract order
onto those numbers. This module imports neither library, so it is cheap to test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_common.fastmath import rotation_rows, times, transpose_times, unit_quaternion


def quat_to_matrix(quat_xyzw) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w), normalised first.

    Float arithmetic, not numpy: this runs several times per tick on 4 numbers, where
    numpy's per-call cost is ten times the work.
    """
    return np.array(rotation_rows(*unit_quaternion(quat_xyzw)))


@dataclass(frozen=True)
class BulletBaseState:
    """A PyBullet multibody base as PyBullet reports it (all in W, at the COM)."""

    p_W_com: np.ndarray
    quat_WB: np.ndarray
    v_W_com: np.ndarray
    omega_W: np.ndarray


def bullet_to_pin(base: BulletBaseState, joint_q: np.ndarray, joint_v: np.ndarray,
                  r_B_com: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PyBullet base and joint readings (contract order) -> pinocchio (q, v)."""
    q, v, _ = bullet_to_pin_with_rotation(base, joint_q, joint_v, r_B_com)
    return q, v


def bullet_to_pin_with_rotation(base: BulletBaseState, joint_q, joint_v,
                                r_B_com) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``bullet_to_pin`` and the rotation R_WB it computed on the way (for per-tick callers).

    In floats (the formulas of the module docstring written out), with one array built per
    output: it runs every tick on a few dozen numbers.
    """
    quat = unit_quaternion(base.quat_WB)
    R = rotation_rows(*quat)
    rx, ry, rz = times(R, list(map(float, r_B_com)))  # R_WB r_B_com
    px, py, pz = map(float, base.p_W_com)
    wx, wy, wz = map(float, base.omega_W)
    lx, ly, lz = map(float, base.v_W_com)
    ux, uy, uz = lx - (wy * rz - wz * ry), ly - (wz * rx - wx * rz), lz - (wx * ry - wy * rx)  # v_W_B
    q = np.array([px - rx, py - ry, pz - rz, *quat, *joint_q])
    v = np.array([*transpose_times(R, (ux, uy, uz)), *transpose_times(R, (wx, wy, wz)), *joint_v])  # R_WBᵀ v, ω
    return q, v, np.array(R)


def pin_to_bullet(q: np.ndarray, v: np.ndarray, r_B_com: np.ndarray
                  ) -> tuple[BulletBaseState, np.ndarray, np.ndarray]:
    """Pinocchio (q, v) -> PyBullet base state and joint (angles, rates) in contract order."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    quat = q[3:7] / np.linalg.norm(q[3:7])
    R_WB = quat_to_matrix(quat)
    r_W_com = R_WB @ np.asarray(r_B_com, dtype=float)
    omega_W = R_WB @ v[3:6]
    v_W_com = R_WB @ v[0:3] + np.cross(omega_W, r_W_com)
    base = BulletBaseState(p_W_com=q[0:3] + r_W_com, quat_WB=quat, v_W_com=v_W_com, omega_W=omega_W)
    return base, q[7:].copy(), v[6:].copy()
