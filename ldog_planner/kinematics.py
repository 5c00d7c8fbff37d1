"""Leg-reach geometry for foothold and plan checks (no joint-space IK here).

The paper (Sec. IV.A) assumes a kinematically feasible foothold sequence. We check it with a
simple model: a foot is reachable from its hip-pitch joint if their distance lies in
``[min_fraction, max_fraction] * leg_length`` (leg_length = thigh + shank-to-foot = 0.0751 +
0.1020 m), with the body at its planned pose (yaw, pitch, roll; ZYX Euler angles). Numbers
come from the URDF through ``load_robot()``.

[choice] The hip-pitch joint is taken at its zero-roll position in B, so the reach set of a leg
is a spherical shell about a body-fixed point. The hip roll moves that joint: the leg's real
extension (hip-pitch joint to foot) is E² = |d|² − w², d the foot from the hip-roll joint and w
the pitch joint's 2.36 cm offset from the roll axis, so a foot far out to the side stretches the
leg more than this model says (6.4 cm out and 14 cm below the hip: 0.950 of the leg by this
model, 0.9996 by E). The exact E was measured in the planner and not adopted (docs/method.md,
Planner). ``height_bounds`` turns the shell into the interval of body heights that keeps every
stance foot inside it (the body height solver in ``body_pose`` and the foothold search use it);
joint limits are checked against the whole-body IK in the course tests.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ldog_common.rotations import rotation_zyx
from msg_defs import contract
from msg_defs.errors import ConfigError


@dataclass(frozen=True)
class LegGeometry:
    """Body-frame geometry of the nominal posture (contract leg order, rows lf, lh, rf, rh).

    ``hip_B`` hip-pitch joint positions; ``foot_B`` nominal foot centres; ``com_B`` whole-body
    COM in B at the nominal posture; ``leg_length`` thigh + shank-to-foot (m).
    """

    hip_B: np.ndarray
    foot_B: np.ndarray
    com_B: np.ndarray
    leg_length: float
    foot_radius: float

    def __post_init__(self) -> None:
        for name, shape in (("hip_B", (4, 3)), ("foot_B", (4, 3)), ("com_B", (3,))):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ConfigError(f"LegGeometry.{name} must be finite with shape {shape}")
            object.__setattr__(self, name, arr)
        if not (self.leg_length > 0 and self.foot_radius >= 0):
            raise ConfigError("LegGeometry.leg_length must be > 0 and foot_radius >= 0")

    @property
    def foot_below_body(self) -> float:
        """Nominal height of the body origin above the foot centres (m)."""
        return float(-np.mean(self.foot_B[:, 2]))

    def hips_W(self, p_W_body: np.ndarray, yaw: float, pitch=0.0, roll=0.0) -> np.ndarray:
        """Hip positions in W for a body at ``p_W_body`` (..., 3) with attitude (yaw, pitch, roll): (..., 4, 3)."""
        R = rotation_zyx(yaw, pitch, roll)
        return np.asarray(p_W_body, dtype=float)[..., None, :] + np.einsum("...ij,kj->...ki", R, self.hip_B)

    def height_bounds(self, p_W_feet: np.ndarray, stance: np.ndarray, body_xy: np.ndarray, R: np.ndarray,
                      min_fraction: float, max_fraction: float) -> tuple[np.ndarray, np.ndarray]:
        """Body-origin heights (z_lo, z_hi) keeping every stance foot in its reach shell.

        ``p_W_feet`` (..., 4, 3), ``stance`` (..., 4) bool, ``body_xy`` (..., 2), ``R`` (..., 3, 3) the
        body attitude. A foot at horizontal distance r from its hip bounds the body height from above
        (the leg at ``max_fraction``) and, if r < ``min_fraction`` * leg, from below; the hip is also
        never below the foot. z_lo > z_hi means no body height works (z_hi = -inf: a foot is too far
        horizontally).
        """
        feet = np.asarray(p_W_feet, dtype=float)
        off = np.einsum("...ij,kj->...ki", R, self.hip_B)  # (..., 4, 3) hip offsets in W
        dxy = feet[..., :2] - (np.asarray(body_xy, dtype=float)[..., None, :] + off[..., :2])
        r2 = np.sum(dxy**2, axis=-1)
        base = feet[..., 2] - off[..., 2]  # body z that puts the hip level with the foot
        hi2 = (max_fraction * self.leg_length) ** 2 - r2
        z_hi = np.where(hi2 >= 0.0, base + np.sqrt(np.maximum(hi2, 0.0)), -np.inf)
        lo2 = (min_fraction * self.leg_length) ** 2 - r2
        z_lo = base + np.sqrt(np.maximum(lo2, 0.0))
        stance = np.asarray(stance, dtype=bool)
        return (np.max(np.where(stance, z_lo, -np.inf), axis=-1), np.min(np.where(stance, z_hi, np.inf), axis=-1))

    def reach_violation(self, p_W_foot: np.ndarray, p_W_hip: np.ndarray, min_fraction: float,
                        max_fraction: float) -> np.ndarray:
        """How far (m) each foot lies outside its reach shell; 0 where reachable."""
        d = np.linalg.norm(np.asarray(p_W_foot) - np.asarray(p_W_hip), axis=-1)
        return np.maximum(0.0, np.maximum(d - max_fraction * self.leg_length, min_fraction * self.leg_length - d))


@functools.cache
def leg_geometry() -> LegGeometry:
    """Geometry of the nominal posture from the URDF model (computed once)."""
    import pinocchio as pin

    from ldog_common.robot_model import load_robot

    robot = load_robot()
    model, data = robot.model, robot.data()
    q = robot.q_nominal.copy()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    base = data.oMi[1].translation.copy()
    hips = np.array([data.oMi[model.getJointId(f"{leg}_hip_pitch")].translation - base for leg in contract.LEGS])
    knees = np.array([data.oMi[model.getJointId(f"{leg}_knee")].translation - base for leg in contract.LEGS])
    feet = np.array([data.oMf[f].translation - base for f in robot.foot_frames])
    com = pin.centerOfMass(model, data, q) - base
    thigh = float(np.linalg.norm(knees[0] - hips[0]))
    shank = float(np.linalg.norm(feet[0] - knees[0]))
    return LegGeometry(hips, feet, com, thigh + shank, robot.foot_radius)
