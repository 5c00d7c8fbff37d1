"""Closed-form inverse kinematics of one LittleDog leg (hip roll → hip pitch → knee).

Geometry, read from the pinocchio model (frame names per ``msg_defs.contract``): the hip
roll joint (axis x) at r in B; the hip pitch joint (axis y) at (0, w, 0) in the roll
frame; the knee (axis y) at (0, 0, −L1) in the thigh frame; the foot at b = (b_x, 0, b_z)
in the shank frame. With p the foot relative to the roll joint, in B:

    R_x(θ1)ᵀ p = (u_x, w, u_z),   (u_x, u_z) = R_y(θ2) [(0, −L1) + R_y(θ3) (b_x, b_z)]

so θ1 makes the roll-frame y equal w (two roots), θ3 follows from the planar distance
|u| by the law of cosines (two roots), and θ2 rotates the resulting vector onto u. Of
the up to four solutions the one within the joint limits nearest the guess is returned;
``None`` when none exists (the caller falls back to Newton or reports the target).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ldog_common.robot_model import RobotModel
from ldog_common.rotations import wrap_angle
from msg_defs import contract
from msg_defs.errors import ModelError

AXIS_X, AXIS_Y = "JointModelRX", "JointModelRY"
REACH_EPS = 1e-12
"""Relative slack on the arcsin/arccos arguments (targets exactly at the workspace edge)."""


@dataclass(frozen=True)
class LegChain:
    """One leg's kinematic chain for the closed-form IK: roll joint at ``r_roll`` in B, pitch offset
    ``w``, thigh ``L1``, knee-to-foot (``b_x``, ``b_z``) and the joint limits (module docstring)."""

    r_roll: tuple[float, float, float]
    w: float
    L1: float
    b_x: float
    b_z: float
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    @functools.cached_property
    def shank_terms(self) -> tuple[float, float, float]:
        """|b|², |b| and the angle atan2(−b_z, b_x) of the knee-to-foot offset b."""
        b2 = self.b_x * self.b_x + self.b_z * self.b_z
        return b2, math.sqrt(b2), math.atan2(-self.b_z, self.b_x)


def leg_chains(robot: RobotModel) -> tuple[LegChain, ...]:
    """Each leg's geometry from the model; ModelError if the chain is not roll-pitch-pitch."""
    model = robot.model
    out = []
    for i, leg in enumerate(contract.LEGS):
        ids = [model.getJointId(f"{leg}_{j}") for j in contract.JOINTS_PER_LEG]
        kinds = [model.joints[j].shortname() for j in ids]
        if kinds != [AXIS_X, AXIS_Y, AXIS_Y]:
            raise ModelError(f"leg {leg} joints are {kinds}; the closed-form IK needs {AXIS_X}, {AXIS_Y}, {AXIS_Y}")
        pitch = model.jointPlacements[ids[1]].translation
        knee = model.jointPlacements[ids[2]].translation
        foot = model.frames[robot.foot_frames[i]].placement.translation
        if abs(pitch[0]) + abs(pitch[2]) + abs(knee[0]) + abs(knee[1]) + abs(foot[1]) > 1e-12:
            raise ModelError(f"leg {leg} has offsets the closed-form IK does not model")
        s = robot.leg_q_slices[i]
        out.append(LegChain(tuple(model.jointPlacements[ids[0]].translation.tolist()), float(pitch[1]),
                               float(-knee[2]), float(foot[0]), float(foot[2]),
                               tuple(robot.lower_limit[s.start - 7:s.stop - 7].tolist()),
                               tuple(robot.upper_limit[s.start - 7:s.stop - 7].tolist())))
    return tuple(out)


def solve_leg(g: LegChain, p_B, guess) -> tuple[float, float, float] | None:
    """Joint angles of one leg placing its foot at ``p_B`` (in B), nearest ``guess``.

    Plain floats throughout: on 3-vectors numpy's per-call cost would be most of the time.
    """
    (rx, ry, rz), w, L1, b_x, b_z = g.r_roll, g.w, g.L1, g.b_x, g.b_z
    px, py, pz = p_B[0] - rx, p_B[1] - ry, p_B[2] - rz
    rho = math.hypot(py, pz)
    if rho < abs(w):
        return None
    phi = math.atan2(pz, py)
    d1 = math.acos(max(-1.0, min(1.0, w / rho)))
    b2, bn, gamma = g.shank_terms
    (lo1, lo2, lo3), (hi1, hi2, hi3) = g.lower, g.upper
    g1, g2, g3 = guess[0], guess[1], guess[2]
    best, best_cost = None, math.inf
    for t1 in (wrap_angle(phi + d1), wrap_angle(phi - d1)):
        if not lo1 <= t1 <= hi1:
            continue
        c1, s1 = math.cos(t1), math.sin(t1)
        uz = -s1 * py + c1 * pz
        ux = px
        k = (ux * ux + uz * uz - L1 * L1 - b2) / (2.0 * L1)  # = b_x sin θ3 − b_z cos θ3
        r = k / bn
        if abs(r) > 1.0 + REACH_EPS:
            continue
        asn = math.asin(max(-1.0, min(1.0, r)))
        for t3 in (wrap_angle(asn - gamma), wrap_angle(math.pi - asn - gamma)):
            if not lo3 <= t3 <= hi3:
                continue
            c3, s3 = math.cos(t3), math.sin(t3)
            vx = c3 * b_x + s3 * b_z
            vz = -L1 - s3 * b_x + c3 * b_z
            t2 = math.atan2(vz * ux - vx * uz, vx * ux + vz * uz)
            if not lo2 <= t2 <= hi2:
                continue
            cost = (t1 - g1) ** 2 + (t2 - g2) ** 2 + (t3 - g3) ** 2
            if cost < best_cost:
                best, best_cost = (t1, t2, t3), cost
    return best


class LegIK:
    """Closed-form IK of all four legs (see the module docstring)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.legs = leg_chains(robot)

    def solve(self, p_B_feet: np.ndarray | list, q_guess: np.ndarray | None = None) -> tuple[np.ndarray | None, int]:
        """(joint angles (12,), -1) or (None, index of the first leg without a solution)."""
        guess = (self.robot.q_nominal[7:] if q_guess is None else q_guess).tolist()
        feet = p_B_feet if isinstance(p_B_feet, list) else np.asarray(p_B_feet, dtype=float).tolist()
        out = []
        for i, g in enumerate(self.legs):
            q = solve_leg(g, feet[i], guess[3 * i:3 * i + 3])
            if q is None:
                return None, i
            out.extend(q)
        return np.array(out), -1


def foot_positions_B(robot: RobotModel, data: pin.Data, q_joints: np.ndarray) -> np.ndarray:
    """Foot positions (4, 3) in B for joint angles ``q_joints`` (the base at the origin)."""
    q = pin.neutral(robot.model)
    q[7:] = q_joints
    pin.framesForwardKinematics(robot.model, data, q)
    return np.array([data.oMf[f].translation for f in robot.foot_frames])
