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

import math
from dataclasses import dataclass

import numpy as np

from ldog_control.fastmath import cross3


def quat_to_matrix(quat_xyzw) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w), normalised first.

    Float arithmetic, not numpy: this runs several times per tick on 4 numbers, where
    numpy's per-call cost is ten times the work.
    """
    x, y, z, w = (float(c) for c in quat_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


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


def bullet_to_pin_with_rotation(base: BulletBaseState, joint_q: np.ndarray, joint_v: np.ndarray,
                                r_B_com: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``bullet_to_pin`` and the rotation R_WB it computed on the way (for per-tick callers)."""
    x, y, z, w = (float(c) for c in base.quat_WB)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    quat = [x / n, y / n, z / n, w / n]
    R_WB = quat_to_matrix(quat)
    r_W_com = R_WB @ np.asarray(r_B_com, dtype=float)
    omega_W = np.asarray(base.omega_W, dtype=float)
    q = np.empty(7 + len(joint_q))
    q[0:3] = np.asarray(base.p_W_com, dtype=float) - r_W_com
    q[3:7] = quat
    q[7:] = joint_q
    v = np.empty(6 + len(joint_v))
    v[0:3] = (np.asarray(base.v_W_com, dtype=float) - cross3(omega_W, r_W_com)) @ R_WB  # R_WBᵀ v_W_B
    v[3:6] = omega_W @ R_WB
    v[6:] = joint_v
    return q, v, R_WB


def pin_to_bullet(q: np.ndarray, v: np.ndarray, r_B_com: np.ndarray
                  ) -> tuple[BulletBaseState, np.ndarray, np.ndarray]:
    """Pinocchio (q, v) -> PyBullet base state and joint (angles, rates) in contract order."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    quat = q[3:7] / np.linalg.norm(q[3:7])
    R_WB = quat_to_matrix(quat)
    r_W_com = R_WB @ np.asarray(r_B_com, dtype=float)
    omega_W = R_WB @ v[3:6]
    v_W_com = R_WB @ v[0:3] + cross3(omega_W, r_W_com)
    base = BulletBaseState(p_W_com=q[0:3] + r_W_com, quat_WB=quat, v_W_com=v_W_com, omega_W=omega_W)
    return base, q[7:].copy(), v[6:].copy()
