"""Baseline "traditional" COG planner: explicit support and double support triangles.

Paper Sec. IV.B (Fig. 2a-c) describes the classic approach the line-based planner replaces:
build the support triangle of the three stance feet of every swing, shrink it by the safety
margin, intersect the triangles of a hind/front pair into the double support triangle
(DST) and move the COG, in four-leg support, to a point inside it before the pair swings.
Here the point is the Chebyshev centre (centre of the largest inscribed circle) of the
DST, found by bisection on the inward offset with Sutherland-Hodgman half-plane clipping.
If the shrunk triangles of a pair do not overlap (short steps, large margins) the COG
stops in each triangle separately (Chebyshev centre of each), with a four-leg transfer
between them. The COG rests (v = 0) during every swing: stop-and-go.

[choice] Same margin m as the line planner (``CogParams.margin``) for a fair comparison;
rest-to-rest transfers take ``transfer_factor * distance / v_x``; each swing lasts
``max(min_swing_time, |foot displacement| / (SWING_SPEED_RATIO * v_x))``.
"""

from __future__ import annotations

import numpy as np

from ldog_common.geometry import ccw, cross2, edge_planes
from ldog_planner.cog_planner import CogParams, CogPlan, assemble, cog_height, pair_structure, start_end_points
from ldog_planner.footholds import FootholdPlan
from ldog_planner.kinematics import LegGeometry
from msg_defs.errors import PlanningError

SWING_SPEED_RATIO = 4.0
"""Mean swing-foot speed over the mean body speed v_x."""
CHEBYSHEV_TOL = 1e-5
"""Bisection tolerance of the inscribed radius (m)."""
AREA_EPS = 1e-12


def half_planes(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals n (3, 2) and offsets c (3,) of a triangle: inside iff n.x >= c;
    PlanningError if it is degenerate."""
    t = ccw(tri)
    if abs(cross2(t[1] - t[0], t[2] - t[0])) < AREA_EPS:
        raise PlanningError(f"support triangle {np.asarray(tri)[:, :2].tolist()} is degenerate")
    return edge_planes(t)


def clip(poly: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex polygon ``poly`` (k, 2) with n.x >= c."""
    if len(poly) == 0:
        return poly
    s = poly @ n - c
    out = []
    k = len(poly)
    for i in range(k):
        p, q = poly[i], poly[(i + 1) % k]
        sp, sq = s[i], s[(i + 1) % k]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            out.append(p + (q - p) * (sp / (sp - sq)))
    return np.array(out) if out else np.zeros((0, 2))


def polygon_from(ns: np.ndarray, cs: np.ndarray, offset: float, seed: np.ndarray) -> np.ndarray:
    """Intersection of half-planes n.x >= c + offset, clipped out of the seed polygon."""
    poly = seed
    for n, c in zip(ns, cs, strict=True):
        poly = clip(poly, n, c + offset)
        if len(poly) < 3:
            return np.zeros((0, 2))
    return poly


def chebyshev_centre(ns: np.ndarray, cs: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest circle inside the half-plane intersection (bisection)."""
    lo, hi = 0.0, float(np.max(np.ptp(seed, axis=0)))
    base = polygon_from(ns, cs, 0.0, seed)
    if len(base) < 3:
        return np.mean(seed, axis=0), -1.0
    best = np.mean(base, axis=0)
    while hi - lo > CHEBYSHEV_TOL:
        mid = 0.5 * (lo + hi)
        poly = polygon_from(ns, cs, mid, base)
        if len(poly) >= 3:
            lo, best = mid, np.mean(poly, axis=0)
        else:
            hi = mid
    return best, lo


def plan_cog_polygon(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry) -> CogPlan:
    """Stop-and-go COG through the (double) support triangles; same output as the line planner."""
    pairs = pair_structure(fplan)
    states = fplan.states()
    m = params.margin
    start, _ = start_end_points(fplan, params, geometry)
    pts, vel_times, swing = [start], [0.0], []
    t = 0.0

    def go_to(p: np.ndarray) -> None:
        nonlocal t
        dist = float(np.linalg.norm(p[:2] - pts[-1][:2]))
        t += max(params.min_transfer_time, params.transfer_factor * dist / params.v_x)
        pts.append(p)
        vel_times.append(t)

    def stay(duration: float) -> None:
        nonlocal t
        t += duration
        pts.append(pts[-1].copy())
        vel_times.append(t)

    stops = []
    for j in range(pairs.hind.size):
        k_h, k_f = 2 * j, 2 * j + 1
        tri_h = np.delete(states[k_h], fplan.legs[k_h], axis=0)
        tri_f = np.delete(states[k_f], fplan.legs[k_f], axis=0)
        n_h, c_h = half_planes(tri_h)
        n_f, c_f = half_planes(tri_f)
        seed = ccw(tri_h)
        centre, radius = chebyshev_centre(np.vstack([n_h, n_f]), np.concatenate([c_h, c_f]), seed)
        durations = [max(params.min_swing_time,
                         float(np.linalg.norm(fplan.targets[k] - states[k, fplan.legs[k]]))
                         / (SWING_SPEED_RATIO * params.v_x)) for k in (k_h, k_f)]
        if radius >= m:  # one stop inside the DST for both swings
            p = np.array([*centre, cog_height(states[k_h], params, geometry)])
            go_to(p)
            stops.append(p)
            for k, dur in zip((k_h, k_f), durations, strict=True):
                swing.append((t, t + dur))
                stay(dur)
                pts[-1][2] = cog_height(states[k + 1], params, geometry)
        else:  # shrunk triangles disjoint: one stop per support triangle
            for k, tri_n, tri_c, seed_k, dur in ((k_h, n_h, c_h, seed, durations[0]),
                                                 (k_f, n_f, c_f, None, durations[1])):
                if seed_k is None:
                    seed_k = ccw(tri_f)
                c_k, r_k = chebyshev_centre(tri_n, tri_c, seed_k)
                if r_k < m:
                    raise PlanningError(f"step {k}: support triangle inscribed radius {r_k:.4f} m is below "
                                        f"the margin {m:.4f} m")
                p = np.array([*c_k, cog_height(states[k], params, geometry)])
                go_to(p)
                stops.append(p)
                swing.append((t, t + dur))
                stay(dur)
                pts[-1][2] = cog_height(states[k + 1], params, geometry)
    P = np.array(pts)  # [choice] the COG stays on its last stop (inside the last DST) at the end
    cog = assemble(np.array(vel_times), P, np.zeros_like(P))
    stops = np.array(stops)
    return CogPlan("polygon", cog, np.array(swing), np.zeros((0, 3)), stops, stops.copy(), m)
