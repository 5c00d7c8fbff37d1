"""Leg clearance over the perceived terrain (foothold search and swing hull, Sec. IV).

Problem: the paper asks for swings that "avoid impact with the terrain" (Sec. IV, the convex
hull over the obstacles between lift-off and touch-down) and assumes feasible footholds. Both
tests of the plain method look at the foot only. LittleDog's legs are cylinders (the lower leg
1.2 cm, the thigh 1 cm in radius) that lean away from the foot: the front knees point backwards,
so a front lower leg trails behind its foot (onto a log or barrier the foot has just cleared, or
the edge of a step it has just stepped down from), and the hind knees point forwards, so a hind
lower leg leans over a step the foot stands in front of; a thigh leans over a barrier its foot
stands behind. This module gives the axis points of both cylinders of a leg for a body pose and a
foot position, and their clearance above a height map.

Leg model: the hip roll theta puts the foot in the plane of the pitch joints (its y in the roll
frame equals the pitch joint's offset w: p_y cos theta + p_z sin theta = w, the root nearest 0);
in that plane the knee is where the thigh (hip pitch to knee) and the knee-to-foot offset ``b``
meet, on the side of the nominal posture's knee ([choice]: the IK's solution near the nominal
posture); the link frames follow, and the URDF's collision cylinders' axis points are placed with
them. test_leg_clearance checks the points against pinocchio's forward kinematics.

Clearance of a point: its height minus its cylinder's radius minus the highest terrain within
that radius of it horizontally (five samples: the point and four around it); unknown cells are
no terrain.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ldog_common.leg_ik import LegChain, leg_chains
from msg_defs import contract
from msg_defs.errors import ConfigError, check_choice, check_range
from msg_defs.height_map import HeightMap
from msg_defs.params import FromParams

AXIS_SAMPLES = (6, 8)
"""Points along the thigh's and the lower leg's collision cylinder axes, ends included."""
LEG_REPAIRS = ("earliest", "all")
"""The re-planning strategies of ``LegClearanceParams.leg_repair``."""
DISTANCE_EPS = 1e-9
"""Hip-to-foot distances are kept this far (relative) inside the thigh/shank triangle's range."""


@dataclass(frozen=True)
class LegClearanceParams(FromParams):
    """``leg_check``: keep the legs off the perceived terrain in the stances and the swings;
    ``leg_clearance``: the least clearance (m) of a stance leg (``stance_violations``);
    ``leg_replans``: how many times a plan is re-planned without the footholds that violate it;
    ``leg_repair``: which touching footholds each re-plan bars (``plan.make_plan``): ``all`` every touching
    step's (the default), ``earliest`` the first touching step's only (measured, not adopted: docs/method.md);
    ``leg_check_footholds``: with ``leg_check``, the foothold search also prefers candidates whose leg keeps
    ``leg_clearance`` at the estimated ends of their stance (``footholds.StanceLegCheck``; measured, not
    adopted: docs/method.md)."""

    leg_check: bool = True
    leg_clearance: float = 0.005
    leg_replans: int = 8
    leg_repair: str = "all"
    leg_check_footholds: bool = False

    def __post_init__(self) -> None:
        for name in ("leg_check", "leg_check_footholds"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}={getattr(self, name)!r} must be true or false")
        check_range("leg_clearance", self.leg_clearance, 0.0, 0.05)
        check_range("leg_replans", self.leg_replans, 0, 200)
        check_choice("leg_repair", self.leg_repair, LEG_REPAIRS)


@dataclass(frozen=True)
class LegShapes:
    """Per leg (contract order): ``chains`` the closed-form IK's chains (``leg_ik.LegChain``: the hip-roll
    joint in B, the pitch joint's y offset ``w``, the thigh ``L1``, the knee-to-foot offset),
    ``thigh_axis`` (4, S_u, 3) the thigh cylinder's axis points in the hip-pitch frame, ``shank_axis``
    (4, S_l, 3) the lower leg's relative to the foot in the lower-leg frame, ``knee_side`` (4,) +1 or
    -1 (the knee's side of the hip-foot line, about the pitch axis), ``radii`` (S_u + S_l,) each
    point's cylinder radius."""

    chains: tuple[LegChain, ...]
    thigh_axis: np.ndarray
    shank_axis: np.ndarray
    knee_side: np.ndarray
    radii: np.ndarray


@functools.cache
def leg_shapes() -> LegShapes:
    """The legs' geometry from the URDF (pinocchio model and collision cylinders)."""
    import pinocchio as pin

    from ldog_common.robot_model import load_robot, urdf_path

    robot = load_robot()
    model, data = robot.model, robot.data()
    geom = pin.buildGeomFromUrdf(model, str(urdf_path()), pin.COLLISION)
    q = robot.q_nominal.copy()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    upper, lower, side, radii = [], [], [], set()
    for i, leg in enumerate(contract.LEGS):
        roll = model.getJointId(f"{leg}_hip_roll")
        hip = model.getJointId(f"{leg}_hip_pitch")
        knee = model.getJointId(f"{leg}_knee")
        foot = model.frames[robot.foot_frames[i]]
        if foot.parentJoint != knee:
            raise ConfigError(f"{leg}: the foot frame must hang on the knee joint")
        b_L = foot.placement.translation
        axes = []
        for joint, n_pts in zip((hip, knee), AXIS_SAMPLES, strict=True):
            cyl = [o for o in geom.geometryObjects if o.parentJoint == joint and hasattr(o.geometry, "halfLength")]
            if len(cyl) != 1:
                raise ConfigError(f"{leg}: expected one collision cylinder on {model.names[joint]}, found {len(cyl)}")
            c = cyl[0]
            ends = [c.placement.act(np.array([0.0, 0.0, s * c.geometry.halfLength])) for s in (-1.0, 1.0)]
            axes.append(np.linspace(ends[0], ends[1], n_pts))
            radii.add((n_pts, float(c.geometry.radius)))
        if model.parents[hip] != roll or model.parents[roll] != 1:
            raise ConfigError(f"{leg}: the leg must be body -> hip roll -> hip pitch -> knee")
        upper.append(axes[0])
        lower.append(axes[1] - b_L)
        H, K = data.oMi[hip].translation, data.oMi[knee].translation
        F = data.oMf[robot.foot_frames[i]].translation
        n = data.oMi[hip].rotation[:, 1]
        side.append(float(np.sign(np.cross(n, F - H) @ (K - H))))
    if len(radii) != len(AXIS_SAMPLES):
        raise ConfigError(f"the legs' cylinders differ in radius: {sorted(radii)}")
    r = dict(radii)
    return LegShapes(leg_chains(robot), np.array(upper), np.array(lower), np.array(side),
                     np.concatenate([np.full(n, r[n]) for n in AXIS_SAMPLES]))


def leg_points(geometry: LegShapes, leg: int, p_W_body: np.ndarray, R_WB: np.ndarray,
               p_W_foot: np.ndarray) -> np.ndarray:
    """Collision-axis points (..., S_u + S_l, 3) of ``leg``'s thigh and lower leg: body positions (..., 3),
    attitudes (..., 3, 3) and feet (..., 3) in W."""
    R = np.asarray(R_WB, dtype=float)
    F = np.asarray(p_W_foot, dtype=float)
    chain = geometry.chains[leg]
    roll_W = np.asarray(p_W_body, dtype=float) + R @ np.asarray(chain.r_roll)
    p = np.einsum("...ji,...j->...i", R, F - roll_W)  # the foot from the roll joint, in B
    w = chain.w
    rho = np.maximum(np.hypot(p[..., 1], p[..., 2]), abs(w) * (1 + DISTANCE_EPS))
    phi = np.arctan2(p[..., 2], p[..., 1])
    roots = phi[..., None] + np.array([1.0, -1.0]) * np.arccos(w / rho)[..., None]
    roots = (roots + np.pi) % (2 * np.pi) - np.pi
    theta = np.take_along_axis(roots, np.argmin(np.abs(roots), axis=-1)[..., None], axis=-1)[..., 0]
    c, s_ = np.cos(theta)[..., None], np.sin(theta)[..., None]
    n = c * R[..., :, 1] + s_ * R[..., :, 2]  # the pitch axis R R_x(theta) e_y
    H = roll_W + w * n
    L1, bx, bz = chain.L1, chain.b_x, chain.b_z
    Lb = float(np.hypot(bx, bz))
    d = F - H
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    dhat = d / np.maximum(dist, DISTANCE_EPS)
    r = np.clip(dist, abs(L1 - Lb) * (1 + DISTANCE_EPS), (L1 + Lb) * (1 - DISTANCE_EPS))
    a = (L1 * L1 - Lb * Lb + r * r) / (2.0 * r)
    h = np.sqrt(np.maximum(L1 * L1 - a * a, 0.0))
    K = H + a * dhat + geometry.knee_side[leg] * h * np.cross(n, dhat)
    bw = (H + r * dhat) - K
    bhat = bw / np.linalg.norm(bw, axis=-1, keepdims=True)
    mhat = np.cross(n, bhat)
    ux, uz = bx / Lb, bz / Lb
    X = ux * bhat + uz * mhat  # the lower-leg frame's x and z axes in W (docstring of LegShapes)
    Z = uz * bhat - ux * mhat
    Zu = (H - K) / L1  # the thigh frame: the knee at -L1 on its z axis
    Xu = np.cross(n, Zu)
    return np.concatenate([_place(H, Xu, n, Zu, geometry.thigh_axis[leg]),
                           _place(F, X, n, Z, geometry.shank_axis[leg])], axis=-2)


def _place(origin: np.ndarray, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Points ``local`` (S, 3) of a frame with axes X, Y, Z (..., 3) at ``origin`` (..., 3), in W: (..., S, 3)."""
    return (origin[..., None, :] + local[:, 0, None] * X[..., None, :] + local[:, 1, None] * Y[..., None, :]
            + local[:, 2, None] * Z[..., None, :])


RING = np.array([(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)])
"""Horizontal sample offsets of ``terrain_under``, in radii."""


def terrain_under(hm: HeightMap, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Highest known terrain within ``radii`` (S,) (five samples) of each point's xy (..., S, 3); -inf if none."""
    pts = np.asarray(points, dtype=float)
    best = np.full(pts.shape[:-1], -np.inf)
    for dx, dy in RING:
        z = hm.height(pts[..., 0] + dx * radii, pts[..., 1] + dy * radii)
        best = np.fmax(best, np.asarray(z, dtype=float).reshape(best.shape))
    return best


def clearances(hm: HeightMap, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Clearance (m) of each axis point's cylinder (..., S, 3) above the terrain: (..., S)."""
    pts = np.asarray(points, dtype=float)
    return pts[..., 2] - radii - terrain_under(hm, pts, radii)


CHECK_PERIOD = 0.05
"""Period (s) at which ``stance_violations`` samples the plan."""
CLEARANCE_TOL = 1e-9
"""Slack (m) of the clearance test (the terrain's interpolation on flat ground)."""


def tangent_plane(hm: HeightMap, p_foot: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Height (n, S) at ``points`` (n, S, 3) of the terrain's tangent plane under feet (n, 3) (central
    differences one map cell wide; the foot's own height and level where the map is unknown)."""
    x, y = p_foot[:, 0], p_foot[:, 1]
    d = hm.resolution

    def h(dx: float, dy: float) -> np.ndarray:
        return np.asarray(hm.height(x + dx, y + dy), dtype=float).reshape(-1)

    z0 = h(0.0, 0.0)
    gx = np.nan_to_num((h(d, 0.0) - h(-d, 0.0)) / (2 * d))
    gy = np.nan_to_num((h(0.0, d) - h(0.0, -d)) / (2 * d))
    z0 = np.where(np.isfinite(z0), z0, p_foot[:, 2])
    return z0[:, None] + gx[:, None] * (points[..., 0] - x[:, None]) + gy[:, None] * (points[..., 1] - y[:, None])


def leg_touches(hm: HeightMap, shapes: LegShapes, leg: int, p_W_body: np.ndarray, R_WB: np.ndarray,
                p_W_foot: np.ndarray, leg_clearance: float) -> np.ndarray:
    """Whether ``leg`` (n,) bool, at body poses (n, 3), (n, 3, 3) on feet (n, 3), has an axis point nearer the
    terrain than ``leg_clearance``, or than to the ground's tangent plane at the foot if that is less."""
    pts = leg_points(shapes, leg, p_W_body, R_WB, p_W_foot)
    need = np.minimum(leg_clearance, pts[..., 2] - shapes.radii - tangent_plane(hm, p_W_foot, pts))
    return np.any(clearances(hm, pts, shapes.radii) < need - CLEARANCE_TOL, axis=-1)


def stance_violations(plan, hm: HeightMap, params: LegClearanceParams) -> dict[int, np.ndarray]:
    """Footholds (step index -> foothold xy) whose leg comes too near the terrain in its stance.

    [choice] Sampled every ``CHECK_PERIOD`` at the plan's body pose: every axis point of the leg's
    cylinders keeps ``leg_clearance`` over the terrain, or its clearance over the ground's tangent
    plane at the foot if that is less. A lower leg passes 3-16 mm above flat ground, so the ground
    the foot stands on, level or inclined, never counts: only terrain rising above that plane (an
    edge, a log, a barrier, a boulder) does. Footholds of the start stance are not counted.
    """
    ts = np.arange(0.0, plan.duration, CHECK_PERIOD)
    body, R = plan.body_at(ts)
    feet, stance = plan.contacts_at(ts)
    shapes = leg_shapes()
    out: dict[int, np.ndarray] = {}
    for i, name in enumerate(contract.LEGS):
        mine = [k for k, step in enumerate(plan.steps) if step.leg == name]
        if not mine:
            continue
        downs = np.array([plan.steps[k].t_touchdown for k in mine])
        bad = stance[:, i] & leg_touches(hm, shapes, i, body, R, feet[:, i], params.leg_clearance)
        for n in np.flatnonzero(bad):
            j = int(np.searchsorted(downs, ts[n], side="right")) - 1
            if j >= 0:
                out.setdefault(mine[j], feet[n, i, :2].copy())
    return out
