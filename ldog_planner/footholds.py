"""Foothold sequence from the perceived height map (paper Sec. IV.A; method §4.1).

The paper assumes a feasible foothold sequence is given; we plan one. Legs swing in the
steady crawl order LH, LF, RH, RF (``contract.SWING_ORDER``) along the straight line from
the start to the goal (heading psi). For each step a grid of candidate cells around the
nominal target is scored and the cheapest *admissible* cell wins.

Nominal target (steady crawl): every foot steps by the step length L once per 4-step
cycle and is placed L/2 ahead of its hip, so it ends its stance L/2 behind it. Averaged
over the 4 stance feet the feet lie L/8 behind their hips, hence the body reference of
step k is ``b_k = mean(foot - nominal offset) + L/8 along psi`` ([choice]; projected
laterally onto the start-goal line). Whole 4-step cycles are planned until the body
reference is within ``final_fraction * L`` of the goal ([choice]: the robot stops in its
staggered crawl stance; no short squaring-up steps, which would act like very short steps).

Admissible ([choice] thresholds in :class:`FootholdParams`): finite height; local slope
below ``max_slope``; height range in a foot-sized patch below ``max_patch_range``
(rough cells, cracks); distance to the nearest edge (height jump > ``edge_height`` or an
unknown cell) at least ``min_edge_distance``; height within ``max_height_diff`` of the
other stance feet; reachable from its hip (``kinematics``) at touch-down, at the next
lift-off and at the end of its stance (see below; the body's advance over the stance shifts
with the foot's offset from nominal,
so short steps slow the body and long steps speed it up). Cost ([choice] weights): ``w_slope*slope + w_roughness*range +
w_edge*max(0, edge_preferred - edge_distance) + w_nominal*|p - p_nom|^2 +
w_step*(step - L)^2``. Step length adapts because the window reaches past gaps and
edges; nothing admissible → :class:`PlanningError` saying where and why.

Step length adaptation ([choice]): the window reaches ``search_half_length`` (16 cm in
config) past the nominal target, so feet step long over gaps and cracks or short before
edges; when the nominal target itself is on bad ground (fails a terrain check: a gap, an
edge, a crack) the admissible cells beyond it come first (step over, not up to, an
obstacle: a hind foot that waits at a gap's near edge lets the front feet run ahead and
strands it out of reach). The reach tests use the planned body pose (``body_pose``:
attitude from the four feet, any height in the reach bounds above ``min_body_height``)
where the COG can be: at touch-down some point of this swing's support triangle and at
the next lift-off some point of the next swing's, both shrunk by the COG planner's design
margin (``plan_footholds(margin=...)``), must reach all four feet; at the estimated end of
its stance the new foot must still be in reach. The body reference alone is not enough:
at a gap the COG is held in the support triangles far from it. If the body
reference advances less than ``STALL_FRACTION`` L per cycle for ``STALL_CYCLES`` cycles,
every further step must advance its foot by ``STALL_FRACTION`` L (no shuffling on the
spot): the search then reports what blocks the way instead of running to ``max_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from ldog_common.geometry import incircle
from ldog_common.rotations import rotation_zyx, yaw_matrix
from ldog_planner.body_pose import BodyParams, attitude_of, feet_plane, plane_height_of
from ldog_planner.kinematics import LegGeometry
from ldog_planner.leg_clearance import leg_shapes, leg_touches
from msg_defs import contract
from msg_defs.errors import ConfigError, PlanningError, check_range
from msg_defs.height_map import HeightMap
from msg_defs.params import FromParams

STEADY_FOOT_LAG = 1.0 / 8.0
"""Mean lag of the 4 stance feet behind their hips, in step lengths (steady crawl)."""
LEAD_OF_PLACEMENT = 0.5
"""A new foot lands this many step lengths ahead of its hip."""
STALL_FRACTION = 0.25
"""A 4-step cycle that advances the body reference by less than this many step lengths stalls."""
STALL_CYCLES = 2
"""After this many stalled cycles in a row every step must advance its foot by STALL_FRACTION * L."""
TRIANGLE_DIVISIONS = 4
"""Support-triangle reach test: barycentric grid with this many divisions per edge (15 points)."""
BARYCENTRIC = np.array([(i, j, TRIANGLE_DIVISIONS - i - j) for i in range(TRIANGLE_DIVISIONS + 1)
                        for j in range(TRIANGLE_DIVISIONS + 1 - i)], dtype=float) / TRIANGLE_DIVISIONS
MIN_PERIMETER = 1e-9
"""Degenerate-triangle guard (m)."""
REACH_CHECKS = ("out of reach at the end of its stance", "touch-down out of reach from its support triangle",
                "next lift-off out of reach from its support triangle")
"""The reach tests of a candidate, in the order they are counted in a PlanningError."""
FORBIDDEN_BAND = 0.02
"""A foothold the finished plan's leg-clearance check rejected bars the candidates this close (m) to it
along the heading (a band across the path: the terrain a leg meets lies ahead or behind its foot)
from that step in the next pass (``plan.make_plan``)."""
REACH_FIRST_CHUNK, REACH_CHUNK = 8, 64
"""Candidates are tested for reach in cost order, the first this many, then that many at a time
(the cheapest admissible wins; usually one of the first few)."""


@dataclass(frozen=True)
class FootholdParams(FromParams):
    """Foothold search parameters (SI units; weights are per unit of their term)."""

    step_length: float = 0.08
    search_half_length: float = 0.12
    search_half_width: float = 0.025
    candidate_spacing: float = 0.005
    patch_radius: float = 0.012
    max_slope: float = 0.45
    max_patch_range: float = 0.012
    edge_height: float = 0.012
    min_edge_distance: float = 0.02
    edge_preferred: float = 0.04
    max_height_diff: float = 0.09
    reach_min_fraction: float = 0.4
    reach_max_fraction: float = 1.0
    final_fraction: float = 0.5
    max_steps: int = 400
    w_slope: float = 0.02
    w_roughness: float = 2.0
    w_edge: float = 1.0
    w_nominal: float = 40.0
    w_step: float = 10.0

    def __post_init__(self) -> None:
        check_range("step_length", self.step_length, 0.0, 0.2, low_open=True)
        check_range("search_half_length", self.search_half_length, 0.0, 0.2)
        check_range("search_half_width", self.search_half_width, 0.0, 0.1)
        check_range("candidate_spacing", self.candidate_spacing, 0.0, 0.05, low_open=True)
        check_range("patch_radius", self.patch_radius, 0.0, 0.05)
        check_range("max_slope", self.max_slope, 0.0, 1.5, low_open=True)
        check_range("max_patch_range", self.max_patch_range, 0.0, 0.1, low_open=True)
        check_range("edge_height", self.edge_height, 0.0, 0.2, low_open=True)
        check_range("min_edge_distance", self.min_edge_distance, 0.0, 0.1)
        check_range("edge_preferred", self.edge_preferred, self.min_edge_distance, 0.2)
        check_range("max_height_diff", self.max_height_diff, 0.0, 0.2, low_open=True)
        check_range("reach_min_fraction", self.reach_min_fraction, 0.0, 1.0)
        check_range("reach_max_fraction", self.reach_max_fraction, self.reach_min_fraction, 1.0, low_open=True)
        check_range("final_fraction", self.final_fraction, 0.0, 2.0)
        check_range("max_steps", self.max_steps, 4, 100000)
        for name in ("w_slope", "w_roughness", "w_edge", "w_nominal", "w_step"):
            check_range(name, getattr(self, name), 0.0)


@dataclass(frozen=True)
class FootholdPlan:
    """``initial`` (4, 3) footholds (contract order); step i moves leg ``legs[i]`` to ``targets[i]``."""

    initial: np.ndarray
    legs: np.ndarray
    targets: np.ndarray
    heading: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", np.asarray(self.initial, dtype=float).reshape(4, 3))
        object.__setattr__(self, "legs", np.asarray(self.legs, dtype=int).reshape(-1))
        object.__setattr__(self, "targets", np.asarray(self.targets, dtype=float).reshape(-1, 3))
        if self.legs.size != self.targets.shape[0]:
            raise ConfigError("FootholdPlan: one target per step")

    def states(self) -> np.ndarray:
        """Foothold sets after each step: (n_steps + 1, 4, 3), entry 0 the initial one."""
        out = np.empty((self.legs.size + 1, 4, 3))
        out[0] = self.initial
        for i, (leg, p) in enumerate(zip(self.legs, self.targets, strict=True)):
            out[i + 1] = out[i]
            out[i + 1, leg] = p
        return out


@dataclass(frozen=True)
class TerrainFeatures:
    """Per-cell slope (rad), patch height range (m) and distance to the nearest edge (m)."""

    slope: np.ndarray
    patch_range: np.ndarray
    edge_distance: np.ndarray


def _window_reduce(h: np.ndarray, radius: int, fn) -> np.ndarray:
    """``fn`` (np.maximum or np.minimum, NaN-propagating) over the (2 radius + 1)^2 window of every cell
    (outside the map: NaN), separably: rows first, then columns."""
    pad = np.pad(h, radius, mode="constant", constant_values=np.nan)
    nx, ny = h.shape
    rows = pad[:nx]
    for d in range(1, 2 * radius + 1):
        rows = fn(rows, pad[d:d + nx])
    out = rows[:, :ny]
    for d in range(1, 2 * radius + 1):
        out = fn(out, rows[:, d:d + ny])
    return out


def terrain_features(hm: HeightMap, params: FootholdParams) -> TerrainFeatures:
    """Feature grids of the whole map (NaN-propagating: unknown cells make neighbours bad)."""
    h = hm.heights
    res = hm.resolution
    gx, gy = np.gradient(h, res)
    slope = np.arctan(np.hypot(gx, gy))
    k = max(1, round(params.patch_radius / res))
    patch_range = _window_reduce(h, k, np.maximum) - _window_reduce(h, k, np.minimum)
    local = _window_reduce(h, 1, np.maximum) - _window_reduce(h, 1, np.minimum)
    edge = ~(local <= params.edge_height)  # NaN counts as an edge
    r = int(np.ceil(params.edge_preferred / res))
    dist = np.full(h.shape, np.inf)
    offsets = sorted(((di, dj) for di in range(-r, r + 1) for dj in range(-r, r + 1)), key=lambda o: o[0]**2 + o[1]**2)
    pad = np.pad(edge, r, mode="constant", constant_values=True)
    nx, ny = h.shape
    for di, dj in offsets:
        d = res * float(np.hypot(di, dj))
        hit = pad[r + di:r + di + nx, r + dj:r + dj + ny] & ~np.isfinite(dist)
        dist[hit] = d
    dist[~np.isfinite(dist)] = (r + 1) * res
    return TerrainFeatures(slope, patch_range, dist)


def nominal_footholds(hm: HeightMap, geometry: LegGeometry, x: float, y: float, yaw: float) -> np.ndarray:
    """Feet under the hips of a body standing at (x, y, yaw), on the map surface."""
    feet = np.array([x, y, 0.0]) + geometry.foot_B @ yaw_matrix(yaw).T
    z = np.asarray(hm.height(feet[:, 0], feet[:, 1]), dtype=float)
    if not np.all(np.isfinite(z)):
        bad = [f"{contract.LEGS[i]} ({feet[i, 0]:.3f}, {feet[i, 1]:.3f})" for i in np.flatnonzero(~np.isfinite(z))]
        raise PlanningError(f"start pose ({x:.3f}, {y:.3f}) puts feet off the map or on unknown cells: {bad}")
    feet[:, 2] = z + geometry.foot_radius
    return feet


@dataclass(frozen=True)
class StanceLegCheck:
    """[choice] The foothold search's own leg test (``leg_clearance.LegClearanceParams.leg_check_footholds``):
    of the candidates that pass the reach tests, the cheapest whose leg keeps ``clearance`` (m) over the
    terrain at both ends of its stance is taken, the cheapest of them all if none does. The body is
    estimated as in the reach tests: at touch-down at the step's body reference, at the end of the stance
    at the estimated end-of-stance body xy; its attitude from the four feet, its height ``body_height``
    (m) above the feet plane's ground, lowered to the own foot's reach bound."""

    clearance: float
    body_height: float


def plan_footholds(hm: HeightMap, start_feet: np.ndarray, goal: tuple[float, float], geometry: LegGeometry,
                   params: FootholdParams, features: TerrainFeatures | None = None,
                   body: BodyParams | None = None, margin: float = 0.0,
                   forbidden: dict[int, np.ndarray] | None = None,
                   leg_check: StanceLegCheck | None = None) -> FootholdPlan:
    """Footholds from ``start_feet`` (4, 3) to the goal, whole 4-step cycles in swing order.

    ``body`` gives the body-pose parameters the reach test assumes (default ``BodyParams()``);
    ``margin`` the COG planner's design stability margin (``CogParams.margin``) the support-reach
    tests shrink the support triangles by; ``forbidden`` maps a step's index to footholds (m, 2) whose
    ``FORBIDDEN_BAND`` that step may not use (the legs' clearance check of ``make_plan``); ``leg_check``
    the search's own leg test (``StanceLegCheck``; None: none).
    """
    pose = body if body is not None else BodyParams()
    feet = np.asarray(start_feet, dtype=float).reshape(4, 3).copy()
    gx, gy = float(goal[0]), float(goal[1])
    if not (hm.contains(gx, gy) and np.isfinite(hm.height(gx, gy))):
        raise PlanningError(f"goal ({gx:.3f}, {gy:.3f}) is off the map [{hm.x0:.3f}, {hm.x_max:.3f}] x "
                            f"[{hm.y0:.3f}, {hm.y_max:.3f}] or on an unknown cell")
    for i, p in enumerate(feet):
        if not hm.contains(p[0], p[1]):
            raise PlanningError(f"start foot {contract.LEGS[i]} ({p[0]:.3f}, {p[1]:.3f}) is off the map")
    feat = features if features is not None else terrain_features(hm, params)
    L = params.step_length
    start_xy = np.mean(feet[:, :2] - geometry.foot_B[:, :2], axis=0)  # heading-free: offsets are symmetric
    delta = np.array([gx, gy]) - start_xy
    heading = float(np.arctan2(delta[1], delta[0])) if np.linalg.norm(delta) > 0 else 0.0
    R = yaw_matrix(heading)
    e = R[:2, 0]
    lateral = R[:2, 1]
    foot_B_W = geometry.foot_B @ R.T
    du = np.arange(-params.search_half_length, params.search_half_length + 1e-12, params.candidate_spacing)
    dw = np.arange(-params.search_half_width, params.search_half_width + 1e-12, params.candidate_spacing)
    UU, WW = np.meshgrid(du, dw, indexing="ij")
    offsets = UU.reshape(-1, 1) * e + WW.reshape(-1, 1) * lateral
    legs, targets = [], []
    stalled, last = 0, -np.inf
    while True:
        body = np.mean(feet[:, :2] - foot_B_W[:, :2], axis=0) + STEADY_FOOT_LAG * L * e
        stalled = stalled + 1 if float(body @ e) - last < STALL_FRACTION * L else 0
        last = float(body @ e)
        if float((np.array([gx, gy]) - body) @ e) <= params.final_fraction * L:
            break
        if len(legs) >= params.max_steps:
            raise PlanningError(f"goal ({gx:.3f}, {gy:.3f}) not reached within max_steps={params.max_steps} "
                                f"steps (body at {body[0]:.3f}, {body[1]:.3f})")
        for name in contract.SWING_ORDER:
            leg = contract.LEGS.index(name)
            body = np.mean(feet[:, :2] - foot_B_W[:, :2], axis=0) + STEADY_FOOT_LAG * L * e
            body = start_xy + ((body - start_xy) @ e) * e  # project onto the start-goal line
            nominal = body + foot_B_W[leg, :2] + LEAD_OF_PLACEMENT * L * e
            p = _choose(hm, feat, feet, leg, nominal, nominal + offsets, body + L * e, geometry,
                        params, pose, e, len(legs), margin, STALL_FRACTION * L if stalled >= STALL_CYCLES else -np.inf,
                        None if forbidden is None else forbidden.get(len(legs)), leg_check)
            feet[leg] = p
            legs.append(leg)
            targets.append(p)
    if not legs:
        raise PlanningError(f"goal ({gx:.3f}, {gy:.3f}) is already within {params.final_fraction:g} step lengths "
                            "of the start: nothing to plan")
    return FootholdPlan(np.asarray(start_feet, dtype=float), np.array(legs), np.array(targets), heading)


def shrunk_triangle_points(tri: np.ndarray, margin: float) -> np.ndarray:
    """Points (..., P, 2) spread over triangles tri (..., 3, 2) shrunk by ``margin`` (empty: NaN).

    The points at least ``margin`` from every edge form the triangle scaled about its incentre
    by (r - margin) / r (r the inradius); ``TRIANGLE_SAMPLES`` barycentric points cover it,
    its corners included.
    """
    centre, r = incircle(tri, MIN_PERIMETER)
    scale = np.where(r > margin, (r - margin) / np.maximum(r, MIN_PERIMETER), np.nan)
    shrunk = centre[..., None, :] + scale[..., None, None] * (tri - centre[..., None, :])
    return np.einsum("pk,...kj->...pj", BARYCENTRIC, shrunk)


def _reach_tests(state: np.ndarray, plane: tuple, R: np.ndarray, leg: int, b_own: np.ndarray, next_leg: int,
                 heading: float, geometry: LegGeometry, params: FootholdParams, body: BodyParams,
                 margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The three reach tests of candidate foot sets ``state`` (n, 4, 3) (``leg`` the new foot), each (n,) bool,
    and the highest body (n,) from which the new foot alone is in reach at ``b_own``; ``plane`` is the feet
    plane of ``state`` (``feet_plane``), ``R`` (n, 3, 3) the body attitude on it.

    A body in the pose of ``body_pose`` (attitude from the four feet, any height between the
    reach bounds of ``LegGeometry.height_bounds`` and above ``min_body_height``) reaches:
    1. the new foot alone from the body at ``b_own`` (n, 2), its estimated end of stance;
    2. all four feet from some COG point of this swing's support triangle (the other three
       feet), shrunk by the design ``margin`` (touch-down);
    3. all four feet from some COG point of the next swing's (``next_leg`` lifts off) likewise.
    The COG planner keeps the COG in those regions during the swings; COG xy = body xy + (R com_B)xy.
    """
    R = R[:, None]  # (n, 1, 3, 3)
    n = state.shape[0]
    touch = shrunk_triangle_points(state[0, np.delete(np.arange(4), leg), :2], margin)  # the candidate is not in it
    lift = shrunk_triangle_points(state[:, np.delete(np.arange(4), next_leg), :2], margin)
    pts = np.concatenate([np.broadcast_to(touch, (n, *touch.shape)), lift], axis=1)  # (n, 2P, 2)
    xy = np.concatenate([pts - (R @ geometry.com_B)[..., :2], b_own[:, None, :]], axis=1)  # (n, 2P + 1, 2)
    stance = np.ones((1, xy.shape[1], 4), dtype=bool)
    stance[0, -1] = np.arange(4) == leg
    z_lo, z_hi = geometry.height_bounds(state[:, None], stance, xy, R, params.reach_min_fraction,
                                        params.reach_max_fraction)
    lowest = plane_height_of(tuple(x[:, None] for x in plane), heading, xy) - geometry.foot_radius \
        + body.min_body_height
    ok = np.maximum(z_lo, lowest) <= z_hi  # NaN points (empty shrunk triangle) compare False
    P = BARYCENTRIC.shape[0]
    return ok[:, -1], np.any(ok[:, :P], axis=1), np.any(ok[:, P:2 * P], axis=1), z_hi[:, -1]


def _leg_touches_in_stance(hm: HeightMap, foot: np.ndarray, plane: tuple, R: np.ndarray, leg: int,
                           b_down: np.ndarray, b_end: np.ndarray, z_end: np.ndarray, heading: float,
                           geometry: LegGeometry, check: StanceLegCheck) -> np.ndarray:
    """Whether ``leg`` (n,) bool, its new foot at ``foot`` (n, 3) of candidate foot sets with feet planes
    ``plane`` and body attitudes ``R`` (n, 3, 3), touches the terrain at touch-down (body xy ``b_down`` (2,))
    or at the end of its stance (body xy ``b_end`` (n, 2), at most ``z_end`` (n,) high): ``StanceLegCheck``."""
    n = foot.shape[0]
    shapes = leg_shapes()
    touching = np.zeros(n, dtype=bool)
    for xy, z_max in ((np.broadcast_to(b_down, (n, 2)), np.inf), (b_end, z_end)):
        z = plane_height_of(tuple(x[:, None] for x in plane), heading, xy[:, None, :])[:, 0] \
            - geometry.foot_radius + check.body_height
        p_body = np.column_stack([xy, np.minimum(z, z_max)])
        touching |= leg_touches(hm, shapes, leg, p_body, R, foot, check.clearance)
    return touching


def _choose(hm, feat, feet, leg, nominal, cand, b1, geometry, params, body, e, k, margin: float,
            min_advance: float = -np.inf, forbidden: np.ndarray | None = None,
            leg_check: StanceLegCheck | None = None) -> np.ndarray:
    """Cheapest admissible candidate for one step; PlanningError with the rejection counts.

    The reach tests (end of stance, touch-down in this swing's support triangle, next lift-off
    in the next swing's) are the costly ones: they run on the cells that pass the ground and
    progress checks, in cost order, ``REACH_CHUNK`` at a time, until one passes (with ``leg_check``,
    until one also keeps its leg off the terrain, or all were tried).
    """
    z = np.asarray(hm.height(cand[:, 0], cand[:, 1]), dtype=float)
    res = hm.resolution
    i = np.clip(np.round((cand[:, 0] - hm.x0) / res).astype(int), 0, hm.shape[0] - 1)
    j = np.clip(np.round((cand[:, 1] - hm.y0) / res).astype(int), 0, hm.shape[1] - 1)
    known = np.isfinite(z)
    slope = np.where(known, feat.slope[i, j], np.inf)
    rng = np.where(known, feat.patch_range[i, j], np.inf)
    edge_d = feat.edge_distance[i, j]
    pz = z + geometry.foot_radius
    others = np.delete(feet, leg, axis=0)
    p3 = np.column_stack([cand, pz])
    step = (cand - feet[leg, :2]) @ e
    checks = {
        "unknown/off-map": known,
        "slope": np.nan_to_num(slope, nan=np.inf) <= params.max_slope,
        "rough/crack": np.nan_to_num(rng, nan=np.inf) <= params.max_patch_range,
        "near edge": edge_d >= params.min_edge_distance,
        "height difference": np.abs(np.where(known, pz, np.inf) - np.mean(others[:, 2])) <= params.max_height_diff,
    }
    terrain = np.logical_and.reduce(list(checks.values()))
    checks["no progress (stalled)"] = step >= min_advance
    ok = terrain & checks["no progress (stalled)"]
    if forbidden is not None:
        near = np.min(np.abs((cand[:, None, :] - np.asarray(forbidden)[None, :, :]) @ e), axis=1)
        checks["leg on the terrain (plan check)"] = near > FORBIDDEN_BAND
        ok &= checks["leg on the terrain (plan check)"]
    cost = (params.w_slope * slope + params.w_roughness * rng
            + params.w_edge * np.maximum(0.0, params.edge_preferred - edge_d)
            + params.w_nominal * np.sum((cand - nominal) ** 2, axis=1)
            + params.w_step * (step - params.step_length) ** 2)
    # [choice] step over, not up to, an obstacle: if the nominal target itself is on bad ground
    # (a gap, an edge, a crack), admissible cells beyond it along psi come first
    at_nominal = int(np.argmin(np.sum((cand - nominal) ** 2, axis=1)))
    beyond = ~terrain[at_nominal] & ((cand - nominal) @ e > 0.0)
    order = np.flatnonzero(ok)
    order = order[np.lexsort((cost[order], ~beyond[order]))]
    heading = float(np.arctan2(e[1], e[0]))
    nxt = contract.LEGS.index(contract.SWING_ORDER[(contract.SWING_ORDER.index(contract.LEGS[leg]) + 1) % 4])
    fails = dict.fromkeys(REACH_CHECKS, 0)
    first = None
    # [choice] a foot placed du off nominal (along psi) shifts the body's advance over its stance by du
    du = np.maximum((cand - nominal) @ e, -params.step_length)
    bounds = np.minimum(order.size, np.r_[0, REACH_FIRST_CHUNK:order.size + REACH_CHUNK:REACH_CHUNK])
    for c0, c1 in pairwise(np.unique(bounds)):
        idx = order[c0:c1]
        state = np.repeat(feet[None], idx.size, axis=0)
        state[:, leg] = p3[idx]
        b_end = b1[None, :] + du[idx, None] * e
        plane = feet_plane(state, heading)
        R = rotation_zyx(heading, *attitude_of(plane, body))  # the body's attitude on the four feet (n, 3, 3)
        own, touch, lift, z_end = _reach_tests(state, plane, R, leg, b_end, nxt, heading, geometry, params, body,
                                               margin)
        for name, passed, before in zip(REACH_CHECKS, (own, touch, lift), (True, own, own & touch), strict=True):
            fails[name] += int(np.sum(before & ~passed))
        good = np.flatnonzero(own & touch & lift)
        if good.size and leg_check is None:
            return p3[idx[good[0]]]
        if good.size:
            first = p3[idx[good[0]]] if first is None else first
            touching = _leg_touches_in_stance(hm, p3[idx[good]], tuple(x[good] for x in plane), R[good], leg,
                                              b1 - params.step_length * e, b_end[good], z_end[good], heading,
                                              geometry, leg_check)
            if not np.all(touching):
                return p3[idx[good[int(np.argmin(touching))]]]
    if first is not None:
        return first  # every reachable candidate's leg touches: the cheapest, for the plan's own check
    counts = ", ".join([f"{name}: {int(np.sum(~mask))}" for name, mask in checks.items()]
                       + [f"{name}: {n} of the {order.size} left" if n else f"{name}: 0" for name, n in fails.items()])
    raise PlanningError(f"step {k} ({contract.LEGS[leg]}): no admissible foothold among {len(cand)} cells "
                        f"around ({nominal[0]:.3f}, {nominal[1]:.3f}); rejected by {counts}")
