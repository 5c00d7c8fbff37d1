"""Leg-reach geometry for foothold and plan checks (no joint-space IK here).

The paper (Sec. IV.A) assumes a kinematically feasible foothold sequence. We check it with a
simple model: a foot is reachable from its hip-pitch joint if their distance lies in
``[min_fraction, max_fraction] * leg_length`` (leg_length = thigh + shank-to-foot), with the
body level at the planned height. Numbers come from the URDF through ``load_robot()``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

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

    def hips_W(self, p_W_body: np.ndarray, yaw: float) -> np.ndarray:
        """Hip positions in W for a level body at ``p_W_body`` with heading ``yaw``: (..., 4, 3)."""
        R = yaw_matrix(yaw)
        return np.asarray(p_W_body, dtype=float)[..., None, :] + self.hip_B @ R.T

    def reach_violation(self, p_W_foot: np.ndarray, p_W_hip: np.ndarray, min_fraction: float,
                        max_fraction: float) -> np.ndarray:
        """How far (m) each foot lies outside its reach shell; 0 where reachable."""
        d = np.linalg.norm(np.asarray(p_W_foot) - np.asarray(p_W_hip), axis=-1)
        return np.maximum(0.0, np.maximum(d - max_fraction * self.leg_length, min_fraction * self.leg_length - d))


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@functools.cache
def leg_geometry() -> LegGeometry:
    """Geometry of the nominal posture from the URDF model (computed once)."""
    import pinocchio as pin

    from ldog_control.robot_model import load_robot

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
