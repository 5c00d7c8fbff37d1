"""Leg-reach geometry for foothold and plan checks (no joint-space IK here).

The paper (Sec. IV.A) assumes a kinematically feasible foothold sequence. We check it with the
leg's extension E, the distance from its hip-pitch joint to its foot centre: a foot is reachable
if E lies in ``[min_fraction, max_fraction] * leg_length`` (leg_length = thigh + shank-to-foot =
0.0751 + 0.1020 m), with the body at its planned pose (yaw, pitch, roll; ZYX Euler angles).
Numbers come from the URDF through ``load_robot()``.

Extension. The hip-pitch joint sits ``pitch_offset`` w (along the rolled y axis) from the
hip-roll joint, and the foot lies in the pitch joints' plane, w from the roll axis. With d the
foot centre relative to the hip-roll joint, whatever the hip roll that places the foot,

    E² = |d|² − w²,

so the reach set of a leg is a spherical shell about the body-fixed roll joint, of radii
sqrt((f·leg_length)² + w²). (The hip-pitch joint's own position moves with the roll: a foot 6 cm
out to the side and 14 cm below its hip stretches the leg 9 mm more than the distance from the
zero-roll pitch joint says.) ``height_bounds`` turns the shell into the interval of body heights
that keeps every stance foot inside it (the body height solver in ``body_pose`` and the foothold
search use it); joint limits are checked against the whole-body IK in the course tests.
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

    ``roll_B`` hip-roll joint positions; ``pitch_offset`` (4,) each leg's w (module docstring);
    ``foot_B`` nominal foot centres; ``com_B`` whole-body COM in B at the nominal posture;
    ``leg_length`` thigh + shank-to-foot (m).
    """

    roll_B: np.ndarray
    pitch_offset: np.ndarray
    foot_B: np.ndarray
    com_B: np.ndarray
    leg_length: float
    foot_radius: float

    def __post_init__(self) -> None:
        for name, shape in (("roll_B", (4, 3)), ("pitch_offset", (4,)), ("foot_B", (4, 3)),
                            ("com_B", (3,))):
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

    def leg_extension(self, p_W_feet: np.ndarray, p_W_body: np.ndarray, R: np.ndarray) -> np.ndarray:
        """E (..., 4): each foot's distance from its hip-pitch joint, feet ``p_W_feet`` (..., 4, 3), the
        body at ``p_W_body`` (..., 3) with attitude ``R`` (..., 3, 3); NaN where no hip roll places it."""
        e2 = self._extension_squared(p_W_feet, p_W_body, R)
        return np.sqrt(np.where(e2 >= 0.0, e2, np.nan))

    def _extension_squared(self, p_W_feet: np.ndarray, p_W_body: np.ndarray, R: np.ndarray) -> np.ndarray:
        """E² = |d|² - w² (..., 4), d each foot from its hip-roll joint; negative where no hip roll places it."""
        rolls = np.asarray(p_W_body, dtype=float)[..., None, :] + np.einsum("...ij,kj->...ki", R, self.roll_B)
        return np.sum((np.asarray(p_W_feet, dtype=float) - rolls) ** 2, axis=-1) - self.pitch_offset**2

    def height_bounds(self, p_W_feet: np.ndarray, stance: np.ndarray, body_xy: np.ndarray, R: np.ndarray,
                      min_fraction: float, max_fraction: float) -> tuple[np.ndarray, np.ndarray]:
        """Body-origin heights (z_lo, z_hi) keeping every stance foot in its reach shell.

        ``p_W_feet`` (..., 4, 3), ``stance`` (..., 4) bool, ``body_xy`` (..., 2), ``R`` (..., 3, 3) the
        body attitude. A foot at horizontal distance r from its hip-roll joint bounds the body height
        from above (the leg extended to ``max_fraction``) and, if r is short, from below (extended to
        ``min_fraction``); the roll joint is also never below the foot. z_lo > z_hi means no body
        height works (z_hi = -inf: a foot is too far horizontally).
        """
        feet = np.asarray(p_W_feet, dtype=float)
        off = np.einsum("...ij,kj->...ki", R, self.roll_B)  # (..., 4, 3) roll joint offsets in W
        dxy = feet[..., :2] - (np.asarray(body_xy, dtype=float)[..., None, :] + off[..., :2])
        r2 = np.sum(dxy**2, axis=-1)
        base = feet[..., 2] - off[..., 2]  # body z that puts the roll joint level with the foot
        w2 = self.pitch_offset**2  # the shell's radii: E² = |d|² − w² (module docstring)
        hi2 = (max_fraction * self.leg_length) ** 2 + w2 - r2
        z_hi = np.where(hi2 >= 0.0, base + np.sqrt(np.maximum(hi2, 0.0)), -np.inf)
        lo2 = (min_fraction * self.leg_length) ** 2 + w2 - r2
        z_lo = base + np.sqrt(np.maximum(lo2, 0.0))
        stance = np.asarray(stance, dtype=bool)
        return (np.max(np.where(stance, z_lo, -np.inf), axis=-1), np.min(np.where(stance, z_hi, np.inf), axis=-1))

    def reach_violation(self, p_W_feet: np.ndarray, p_W_body: np.ndarray, R: np.ndarray, min_fraction: float,
                        max_fraction: float) -> np.ndarray:
        """How far (m) each foot's extension (``leg_extension``) lies outside its reach; 0 where reachable.

        A foot that no hip roll places (nearer its hip-roll joint than the pitch offset w, |d| < w) has
        the signed extension -sqrt(w² - |d|²): it counts as short, by more the nearer it is (w at the joint).
        """
        e2 = self._extension_squared(p_W_feet, p_W_body, R)
        e = np.sign(e2) * np.sqrt(np.abs(e2))
        return np.maximum(0.0, np.maximum(e - max_fraction * self.leg_length, min_fraction * self.leg_length - e))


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
    rolls = np.array([data.oMi[model.getJointId(f"{leg}_hip_roll")].translation - base for leg in contract.LEGS])
    offsets = np.array([model.jointPlacements[model.getJointId(f"{leg}_hip_pitch")].translation[1]
                        for leg in contract.LEGS])
    knees = np.array([data.oMi[model.getJointId(f"{leg}_knee")].translation - base for leg in contract.LEGS])
    feet = np.array([data.oMf[f].translation - base for f in robot.foot_frames])
    com = pin.centerOfMass(model, data, q) - base
    thigh = float(np.linalg.norm(knees[0] - hips[0]))
    shank = float(np.linalg.norm(feet[0] - knees[0]))
    return LegGeometry(rolls, offsets, feet, com, thigh + shank, robot.foot_radius)
