"""Body attitude and height from the footholds (paper Sec. IV: the body follows the terrain).

The paper's robot crosses 10 cm steps and 15 cm gaps with a 0.18 m leg; a level body at a
fixed height above the mean foot height leaves only 1.5-2.5 cm of vertical leg slack, so
the body pose has to follow the footholds:

- Attitude ([choice]): the least-squares plane through the four foot centres, in the
  heading frame (u forward, w left): z = z_c + b (u - u_c) + c (w - w_c). Pitch
  = -gain * atan(b) (nose up on the way up), roll = gain * atan(c), clamped to
  ``max_pitch`` / ``max_roll``. Knots at every COG knot and every lift-off / touch-down,
  each from the foothold set on the ground then (the swinging foot at its start); joined
  by rest-to-rest quintics (C2; monotone segments, so the limits hold between knots too).
- Height ([choice]): nominal = the plane's height under the body - foot radius +
  ``body_height``; lowered where needed so that every stance foot stays within
  ``height_reach_fraction`` of the leg length from its hip (``LegGeometry.height_bounds``,
  which also keeps hips above feet and feet beyond ``reach_min_fraction``), but never
  below ``min_body_height`` above the plane. Knot value = min(nominal, lowest upper bound
  on the two adjacent knot intervals), raised to the highest lower bound there unless that
  breaks the upper one (reach wins). The knots are joined by rest-to-rest quintics (zero
  vertical velocity and acceleration at every knot: C2, and each segment is monotone, so it
  stays between its knot values and therefore inside the bounds sampled every
  ``DENSE_PERIOD``; the price is a vertical motion that pauses at the knots).
- The COG spline keeps the xy of the COG planner; its z is replaced by body z +
  (R com_B)_z, the body target being COG - R com_B (``WalkPlan.sample``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_common.rotations import rotation_zyx, yaw_matrix
from ldog_common.splines import PiecewisePolynomial, hermite_quintic, stack
from ldog_planner.kinematics import LegGeometry
from msg_defs.errors import PlanningError, check_range
from msg_defs.params import FromParams

DENSE_PERIOD = 0.02
"""Sampling period (s) of the height bounds along the plan."""
KNOT_MERGE = 1e-3
"""Pose knots closer than this (s) are merged."""
SINGULAR_EPS = 1e-12


@dataclass(frozen=True)
class BodyParams(FromParams):
    """Body pose parameters: attitude gain (1), pitch/roll limits (rad), reach fraction (1), lowest body (m)."""

    attitude_gain: float = 1.0
    max_pitch: float = 0.4
    max_roll: float = 0.1
    height_reach_fraction: float = 0.97
    min_body_height: float = 0.09

    def __post_init__(self) -> None:
        check_range("attitude_gain", self.attitude_gain, 0.0, 1.5)
        check_range("max_pitch", self.max_pitch, 0.0, 0.8)
        check_range("max_roll", self.max_roll, 0.0, 0.8)
        check_range("height_reach_fraction", self.height_reach_fraction, 0.5, 1.0, low_open=True)
        check_range("min_body_height", self.min_body_height, 0.03, 0.3)


@dataclass(frozen=True)
class BodyPlan:
    """The COG spline (3-D, z from the body height) and the attitude spline (pitch, roll)."""

    cog: PiecewisePolynomial
    attitude: PiecewisePolynomial


def feet_plane(feet: np.ndarray, heading: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares plane through foot sets (..., 4, 3): centroid xy (..., 2), z_c, slopes b (u), c (w)."""
    feet = np.asarray(feet, dtype=float)
    R = yaw_matrix(heading)[:2, :2]
    cxy = np.mean(feet[..., :2], axis=-2)
    zc = np.mean(feet[..., 2], axis=-1)
    uw = (feet[..., :2] - cxy[..., None, :]) @ R  # heading-frame coordinates
    dz = feet[..., 2] - zc[..., None]
    suu = np.sum(uw[..., 0] ** 2, axis=-1)
    sww = np.sum(uw[..., 1] ** 2, axis=-1)
    suw = np.sum(uw[..., 0] * uw[..., 1], axis=-1)
    suz = np.sum(uw[..., 0] * dz, axis=-1)
    swz = np.sum(uw[..., 1] * dz, axis=-1)
    det = suu * sww - suw**2
    det = np.where(np.abs(det) < SINGULAR_EPS, SINGULAR_EPS, det)
    return cxy, zc, (sww * suz - suw * swz) / det, (suu * swz - suw * suz) / det


def plane_height(feet: np.ndarray, heading: float, xy: np.ndarray) -> np.ndarray:
    """Height of the feet plane (foot centres) at xy (..., 2)."""
    return plane_height_of(feet_plane(feet, heading), heading, xy)


def plane_height_of(plane: tuple, heading: float, xy: np.ndarray) -> np.ndarray:
    """Height at xy (..., 2) of a plane from ``feet_plane`` (centroid xy and z broadcast like xy)."""
    cxy, zc, b, c = plane
    uw = (np.asarray(xy, dtype=float) - cxy) @ yaw_matrix(heading)[:2, :2]
    return zc + b * uw[..., 0] + c * uw[..., 1]


def attitude(feet: np.ndarray, heading: float, params: BodyParams) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, roll) of the body over foot sets (..., 4, 3), see the module docstring."""
    return attitude_of(feet_plane(feet, heading), params)


def attitude_of(plane: tuple, params: BodyParams) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, roll) from a plane of ``feet_plane``."""
    _, _, b, c = plane
    pitch = np.clip(-params.attitude_gain * np.arctan(b), -params.max_pitch, params.max_pitch)
    roll = np.clip(params.attitude_gain * np.arctan(c), -params.max_roll, params.max_roll)
    return pitch, roll


def nominal_body_z(feet: np.ndarray, heading: float, body_xy: np.ndarray, body_height: float,
                   geometry: LegGeometry) -> np.ndarray:
    """Body height at the nominal clearance ``body_height`` above the feet plane's ground."""
    return plane_height(feet, heading, body_xy) - geometry.foot_radius + body_height


def lowest_body_z(feet: np.ndarray, heading: float, body_xy: np.ndarray, params: BodyParams,
                  geometry: LegGeometry) -> np.ndarray:
    """The lowest admissible body height (``min_body_height`` above the feet plane's ground)."""
    return plane_height(feet, heading, body_xy) - geometry.foot_radius + params.min_body_height


def _merge(times: np.ndarray) -> np.ndarray:
    t = np.unique(times)
    keep = np.concatenate([[True], np.diff(t) > KNOT_MERGE])
    t = t[keep]
    if t.size >= 2 and times.max() - t[-1] > 0:
        t[-1] = times.max()
    return t


def plan_body(cog: PiecewisePolynomial, states: np.ndarray, legs: np.ndarray, swing_times: np.ndarray,
              heading: float, params: BodyParams, body_height: float, geometry: LegGeometry,
              min_fraction: float) -> BodyPlan:
    """Attitude and height splines along a COG path (xy used) and its foothold sets.

    ``states`` (n + 1, 4, 3) foothold sets (``FootholdPlan.states``), ``legs`` (n,) the swing legs,
    ``swing_times`` (n, 2) lift-off / touch-down.
    """
    t_end = cog.end
    knots = _merge(np.concatenate([cog.knots, np.ravel(swing_times), [0.0, t_end]]))
    t_touch = swing_times[:, 1]

    def at(ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.searchsorted(t_touch, ts, side="right")  # steps done by ts
        stance = np.ones((ts.size, 4), dtype=bool)
        k = np.minimum(s, len(legs) - 1)
        swinging = (s < len(legs)) & (ts >= swing_times[k, 0])
        stance[np.flatnonzero(swinging), legs[k[swinging]]] = False
        return states[s], stance

    feet_k, _ = at(knots)
    pitch_k, roll_k = attitude(feet_k, heading, params)
    ang = np.column_stack([pitch_k, roll_k])
    att = hermite_quintic(knots, ang, np.zeros_like(ang), np.zeros_like(ang))

    ts = _merge(np.concatenate([np.arange(0.0, t_end, DENSE_PERIOD), knots]))
    feet_s, stance_s = at(ts)
    ang_s = att.evaluate(ts)
    R_s = rotation_zyx(heading, ang_s[:, 0], ang_s[:, 1])
    com_s = R_s @ geometry.com_B
    body_xy = cog.evaluate(ts)[:, :2] - com_s[:, :2]
    z_lo, z_hi = geometry.height_bounds(feet_s, stance_s, body_xy, R_s, min_fraction, params.height_reach_fraction)
    z_lo = np.maximum(z_lo, lowest_body_z(feet_s, heading, body_xy, params, geometry))
    z_nom = nominal_body_z(feet_s, heading, body_xy, body_height, geometry)
    # knot values: nominal, capped by the lowest upper bound on the adjacent intervals
    idx = np.searchsorted(ts, knots)
    lo_i = np.searchsorted(ts, np.concatenate([[0.0], knots[:-1]]))
    hi_i = np.searchsorted(ts, np.concatenate([knots[1:], [t_end]]), side="right")
    zb = np.empty(knots.size)
    for i in range(knots.size):
        w = slice(lo_i[i], max(hi_i[i], lo_i[i] + 1))
        cap = float(np.min(z_hi[w]))
        zb[i] = max(min(float(z_nom[idx[i]]), cap), min(float(np.max(z_lo[w])), cap))
    if not np.all(np.isfinite(zb)):
        t_bad = float(knots[np.flatnonzero(~np.isfinite(zb))[0]])
        raise PlanningError(f"near t={t_bad:.2f} s a stance foot is horizontally beyond the reach of its hip "
                            "for any body height (COG path too far from the footholds)")
    R_k = rotation_zyx(heading, pitch_k, roll_k)
    zc = (zb + (R_k @ geometry.com_B)[:, 2])[:, None]
    zpoly = hermite_quintic(knots, zc, np.zeros_like(zc), np.zeros_like(zc))
    xy = PiecewisePolynomial(cog.t_start, cog.durations, cog.coefficients[:, :2, :])
    return BodyPlan(stack([xy, zpoly]), att)
