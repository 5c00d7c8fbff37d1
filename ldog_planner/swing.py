"""Swing-foot trajectories over the known terrain (paper Sec. IV.B "Swing leg trajectory").

The paper uses "a simple convex hull computed over the obstacles of the terrain and a
spline based swing leg trajectory". Per swing we sample the *perceived* height profile
along the straight ground path from lift-off to touch-down, take its upper convex hull in
that vertical plane (distance along the path vs. height) and fly the foot centre above
``hull + clearance + foot radius``.

The trajectory has three rest-to-rest quintic profiles (zero velocity and acceleration at
both ends, so touch-down velocity is zero): lift to the apex height, travel along the path,
lower to the target. [choice] The travel may start before the lift ends (``overlap``) —
the overlapped profile is kept only if it clears the hull at every sample farther than a
foot radius (along the path) from the lift-off and touch-down points, else the phases
are run one after the other (which clears it by construction: the foot travels at the apex
height, the hull maximum plus the margins). Unknown (NaN) cells are ignored; a profile with
no known cell uses the two endpoints.

Legs ([choice], ``leg_clearance``): given the leg's cylinder axis points relative to the foot in
the lift-off and touch-down postures, the profile is raised to the leg's "shadow": at each
sample the highest terrain under a shifted axis point less that point's height above the foot
(plus its cylinder's radius less the foot's), so a foot above the hull keeps the leg above the
terrain too, as long as the leg holds one of those postures. A front lower leg trails behind its
foot: the foot stays up until it is far enough past a barrier or a step's edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_common.splines import PiecewisePolynomial, hermite_quintic
from ldog_planner.leg_clearance import terrain_under
from msg_defs.errors import check_range
from msg_defs.height_map import HeightMap
from msg_defs.params import FromParams

CHECK_SAMPLES = 60
"""Samples of the swing used to verify clearance of an overlapped profile."""
KNOT_EPS = 1e-9
"""Swing knots closer than this (s) are merged (no overlap: travel starts as the lift ends)."""


@dataclass(frozen=True)
class SwingParams(FromParams):
    """Clearance (m) above the terrain hull (plus the foot radius); phase shares of the swing time."""

    clearance: float = 0.025
    lift_fraction: float = 0.3
    overlap: float = 0.3
    profile_spacing: float = 0.005

    def __post_init__(self) -> None:
        check_range("clearance", self.clearance, 0.0, 0.2)
        check_range("lift_fraction", self.lift_fraction, 0.0, 0.45, low_open=True)
        check_range("overlap", self.overlap, 0.0, 1.0)
        check_range("profile_spacing", self.profile_spacing, 0.0, 0.05, low_open=True)


def upper_hull(s: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper convex hull of points (s, h), s increasing (Andrew's monotone chain)."""
    hull: list[int] = []
    for i in range(len(s)):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = (s[b] - s[a]) * (h[i] - h[a]) - (h[b] - h[a]) * (s[i] - s[a])
            if cross >= 0:  # b lies on or below the chord a-i
                hull.pop()
            else:
                break
        hull.append(i)
    idx = np.array(hull)
    return s[idx], h[idx]


@dataclass(frozen=True)
class LegPostures:
    """Leg cylinder axis points relative to the foot, (S, 3) each, at lift-off and at touch-down; ``radii``
    (S,) their cylinders' (``leg_clearance.leg_points`` less the foot)."""

    liftoff: np.ndarray
    touchdown: np.ndarray
    radii: np.ndarray


def leg_shadow(hm: HeightMap, xy: np.ndarray, offsets: np.ndarray, radii: np.ndarray, foot_radius: float) -> np.ndarray:
    """Heights (n,) at foot positions ``xy`` (n, 2) below which a foot centre less ``foot_radius`` puts the
    leg (axis points ``offsets`` (S, 3) from the foot, cylinder ``radii`` (S,)) into the terrain."""
    pts = np.concatenate([xy[:, None, :] + offsets[None, :, :2], np.zeros((xy.shape[0], offsets.shape[0], 1))],
                         axis=-1)
    under = terrain_under(hm, pts, radii)
    return np.max(under - offsets[None, :, 2] + radii - foot_radius, axis=1)


def terrain_profile(hm: HeightMap, start: np.ndarray, target: np.ndarray, spacing: float,
                    foot_radius: float, legs: LegPostures | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Ground heights along the straight path (distance s from ``start``); endpoints from the feet; raised
    to the leg's shadow (``leg_shadow``) in both postures if ``legs`` is given."""
    length = float(np.linalg.norm(target[:2] - start[:2]))
    n = max(2, int(np.ceil(length / spacing)) + 1)
    s = np.linspace(0.0, length, n)
    xy = start[:2] + (target[:2] - start[:2]) * (s / max(length, 1e-12))[:, None]
    h = np.asarray(hm.height(xy[:, 0], xy[:, 1]), dtype=float).reshape(-1)
    if legs is not None:
        shadow = np.fmax(leg_shadow(hm, xy, legs.liftoff, legs.radii, foot_radius),
                         leg_shadow(hm, xy, legs.touchdown, legs.radii, foot_radius))
        h = np.where(np.isfinite(h), np.fmax(h, shadow), h)
    h[0] = min(h[0], start[2] - foot_radius) if np.isfinite(h[0]) else start[2] - foot_radius
    h[-1] = min(h[-1], target[2] - foot_radius) if np.isfinite(h[-1]) else target[2] - foot_radius
    known = np.isfinite(h)
    return s[known], h[known]


def swing_trajectory(hm: HeightMap, start: np.ndarray, target: np.ndarray, t_liftoff: float, t_touchdown: float,
                     params: SwingParams, foot_radius: float,
                     legs: LegPostures | None = None) -> PiecewisePolynomial:
    """Foot-centre spline (3-D) from ``start`` to ``target`` over [t_liftoff, t_touchdown]; ``legs``: keep
    the leg in those postures above the terrain too."""
    start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
    T = t_touchdown - t_liftoff
    s, h = terrain_profile(hm, start, target, params.profile_spacing, foot_radius, legs)
    hs, hh = upper_hull(s, h)
    apex = max(float(np.max(hh)) + foot_radius + params.clearance, start[2], target[2])
    tl = params.lift_fraction * T
    for overlap in (params.overlap, 0.0):
        t0 = t_liftoff
        travel_start = t0 + tl * (1.0 - overlap)
        travel_end = t_touchdown - tl * (1.0 - overlap)
        traj = _swing_spline(start, target, apex, t0, travel_start, t0 + tl, t_touchdown - tl, travel_end,
                             t_touchdown)
        if overlap == 0.0 or clears(traj, start, target, hs, hh, foot_radius + params.clearance, foot_radius):
            return traj
    return traj  # pragma: no cover - the loop always returns on overlap 0


def rest_to_rest(p0, p1, t0: float, t1: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration (n, dim) of the rest-to-rest quintic p0 -> p1 on [t0, t1] at times t (n,),
    resting at p0 before and at p1 after: p = p0 + (p1 - p0) (10 s^3 - 15 s^4 + 6 s^5), s = (t - t0) / (t1 - t0)."""
    T = t1 - t0
    s = np.clip((np.asarray(t, dtype=float) - t0) / T, 0.0, 1.0)[:, None]
    d = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    return (p0 + d * s**3 * (10.0 - 15.0 * s + 6.0 * s**2), d * 30.0 * s**2 * (1.0 - s) ** 2 / T,
            d * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / T**2)


def _swing_spline(start, target, apex, t0, ta, tl_end, tb_start, tb, t1) -> PiecewisePolynomial:
    """Foot centre: travel start[:2] -> target[:2] on [ta, tb]; z lifts to ``apex`` on [t0, tl_end], holds, lowers
    to target z on [tb_start, t1] (rest-to-rest quintics). Each piece is a quintic between the merged knots, so
    the Hermite quintic through the exact p, v, a there reproduces it."""
    knots = np.unique([t0, ta, tl_end, tb_start, tb, t1])
    knots = knots[np.concatenate([[True], np.diff(knots) > KNOT_EPS])]
    knots[-1] = t1
    pxy, vxy, axy = rest_to_rest(start[:2], target[:2], ta, tb, knots)
    pz1, vz1, az1 = rest_to_rest(start[2:], [apex], t0, tl_end, knots)
    pz2, vz2, az2 = rest_to_rest([0.0], [target[2] - apex], tb_start, t1, knots)
    return hermite_quintic(knots, np.column_stack([pxy, pz1 + pz2]), np.column_stack([vxy, vz1 + vz2]),
                           np.column_stack([axy, az1 + az2]))


def clears(traj: PiecewisePolynomial, start: np.ndarray, target: np.ndarray, hs: np.ndarray, hh: np.ndarray,
           margin: float, column: float) -> bool:
    """True if the foot is >= hull + margin wherever it is more than ``column`` (along the path)
    away from the lift-off and touch-down points."""
    t = np.linspace(traj.start, traj.end, CHECK_SAMPLES)
    p = traj.evaluate(t)
    length = float(np.linalg.norm(target[:2] - start[:2]))
    if length <= 0:
        return True
    s = (p[:, :2] - start[:2]) @ ((target[:2] - start[:2]) / length)
    away = (s > column) & (s < length - column)
    need = np.interp(s, hs, hh) + margin
    return bool(np.all(p[away, 2] >= need[away] - 1e-9))
