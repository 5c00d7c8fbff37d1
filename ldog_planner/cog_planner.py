"""Line-based COG planner (paper Sec. IV.B, Figs. 2-3; method §4.2 steps 1-7).

Problem: given the foothold sequence of a statically stable crawl (swing order LH, LF,
RH, RF), find a C2 centre-of-gravity path whose ground projection lies inside the support
triangle of the three stance feet, with a margin, during every swing — without building
the triangles. For the swing pair (hind then front) of side I (C the other side) only two
lines matter (Fig. 2d): the rear limit IF-CH (COG must be ahead of it while the hind leg
swings) and the forward limit IH'-CF (with the new hind foothold; COG must stay behind it
while the front leg swings). The forward limit of pair j is the rear limit of pair j+1.

Steps (all vectorised over pairs):
1. DCO(j): on IH'-CF of pair j, the midpoint between its intersections with the pair's
   IF-CH and with the next IF-CH of the same foot pair (two steps later).
2. Pair time T(j) = |DCO(j) - DCO(j-1)| / v_x.
3. Margin m = max(0, m_s - g |v_x|): the diagonals are shifted inward by m.
4. Lateral boundary velocity |v_y| = |v_x| (1 - g |v_x| / m_s), 0 where negative; its sign
   points towards the next support side (left after a left pair, right after a right pair).
5. The line through DCO(j) with direction d = (v_x, v_y) meets the diagonal shifted back by
   m at SO(j) (the COG leaves pair j's stability region) and shifted forward by m at
   SI(j+1) (it enters pair j+1's region).
6. Quintic SI(j) -> SO(j) while pair j swings; SO(j) -> SI(j+1) is four-leg support (a
   straight segment through the DCO).
7. The time midpoint of SI(j) -> SO(j) separates the hind swing from the front swing.
   Checked here: the hind swing must keep the margin m to every edge of (IF, CF, CH), the
   front swing to every edge of (IH', CF, CH), so at the switch the COG must lie in the double
   support triangle (X, CF, CH), X = IF-CH x IH'-CF, at least m from its three edges (the
   diagonals and the side edge CF-CH). With m near the triangle's inradius (27 mm of 31-33 mm
   at m_s = 0.035) the paper's SI lies already within m of IH'-CF and the spline runs back to
   SO, so the midpoint left the front leg lifting 3-4 mm too close to IH'-CF. Pairs that fail
   the check are adapted (``pair_knots``): the COG runs straight DCO(j-1) -> H -> F -> DCO(j)
   and halts at H / F, with H = F in that eroded triangle (closest to the paper's midpoint) or,
   if its inradius r <= m, H and F at the side-edge corners of the two eroded support
   triangles with a four-leg shift H -> F between the swings (this shift may go backwards:
   the figure-eight of short steps). A margin still missed (a support triangle itself too
   small) is a PlanningError naming the step.

[choice] ``pair_mode: deep`` (opt-in; the default ``paper`` is the above): every pair is adapted,
with H and F a quarter of the way (``DEEP_FRACTION``) from the double support triangle's incentre
towards the incentres of the hind and front support triangles, and SI / SO where the straight
lines DCO(j-1) -> H and F -> DCO(j) are the pair's margin m' = max(m, r) from the rear / forward
limit, r the double support triangle's inradius. r is the most any planner can keep at the
hind-to-front switch (the COG must then lie in that triangle; the polygon baseline stands at its
centre), and every point of the straight swing segments keeps m' (convexity: DCO(j-1) lies on the
hind triangle's edge, H at least m' inside it). The COG still moves during the swings and halts
only at H and F, with a four-leg shift between them: the baseline's margin at a fraction of its
walking time, but slower than the paper's pairs (``bench/bench_planner.py``).

[choice] points:
- Margins: m on every edge of the support triangles, the side edge CF-CH included (the
  method's "sideways margins stay constant" read as: the side edge is not relaxed below the
  design margin; m_s on it as well would squeeze the switch point further into double support
  triangles of only 31-33 mm inradius with the default footholds). Where the paper's pair already holds m it is kept
  unchanged (the split knot reproduces its quintic exactly).
- Naming: the paper labels SI on IH-CF and SO on IF-CH relative to different swing legs;
  we name by what happens: SI = entry into the pair's region, SO = exit from it (step 5).
- Velocity at SI/SO has the direction of d = (v_x, v_y); its size is |d| unless a neighbouring
  segment's mean speed (chord / duration) is lower, then that (stretched swings would
  otherwise overshoot and come back). Acceleration 0 at the knots (C2 by construction).
- T(j) is spread over DCO(j-1) -> SI(j) -> SO(j) -> DCO(j) in proportion to the chord
  lengths; each swing lasts at least ``min_swing_time`` (the swing segment is stretched).
- Before the first pair and after the last the feature lines come from virtual footholds:
  the previous pair moved the C-side feet by the first hind step displacement, the next hind
  step repeats that leg's last displacement.
- Start: rest at the centroid of the four feet; end: rest on the last DCO (centre of the
  segment of the last diagonal inside the four-foot polygon). Start/stop segments take
  ``transfer_factor * distance / v_x`` (rest to speed averages half the speed).
- Dynamic bound: the method is static (the COG's ground projection keeps the margin m), but a
  COG that accelerates by a moves the zero-moment point by a h / g (h the body height). Where the
  pair times of step 2 are short for the path (a stall at a gap's edge: the DCOs hardly advance
  while the COG still crosses from one support side to the other), a segment's peak horizontal
  acceleration moved the ZMP up to 35 cm, far outside the support triangle. Every segment whose
  sampled peak moves it more than ``max_zmp_shift`` is stretched by sqrt(peak / bound) (rounds
  until none does), which on the other courses never happens (their peaks move it 6-7 mm).
- Height: COG z at each knot = mean height of the feet on the ground then + body height
  above ground + the COM offset of the nominal posture; a multi-knot quintic joins them.
  This is the planner's own (level-body) estimate; ``make_plan`` replaces the z by the body
  height and attitude of ``body_pose`` (the xy path, which alone decides stability, stays).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ldog_common.geometry import (
    PARALLEL_EPS,
    closest_in_triangle,
    edge_distance,
    edge_planes,
    incircle,
    line_normals,
    triangle_margin,
)
from ldog_common.robot_model import GRAVITY
from ldog_common.rotations import yaw_matrix
from ldog_common.splines import PiecewisePolynomial, hermite_quintic, knot_derivatives
from ldog_planner.footholds import FootholdPlan
from ldog_planner.kinematics import LegGeometry
from msg_defs import contract
from msg_defs.errors import PlanningError, check_choice, check_range
from msg_defs.params import FromParams

PAIR_MODES = ("paper", "deep")
"""``CogParams.pair_mode``: the paper's pairs (adapted only where step 7 fails) or every pair deep (see [choice])."""
DEEP_FRACTION = 0.25
"""``pair_mode: deep``: H (F) lies this far from the double support triangle's incentre towards the hind
(front) support triangle's incentre."""
MIN_SEGMENT_TIME = 1e-4
"""Knots closer in time than this (s) are merged (e.g. SO = SI when the margin is 0)."""
MARGIN_CHECK_TOL = 1e-5
"""A swing whose sampled COG comes closer than m - this (m) to its support triangle's edges fails step 7."""
CHECK_SAMPLES = 41
"""COG samples per swing for that check."""
ZMP_PASSES = 20
"""At most this many rounds of stretching the segments whose acceleration moves the ZMP too far."""
ZMP_SAMPLES = 41
"""COG acceleration samples per segment for that check."""
ZMP_TOL = 1e-3
"""Relative slack of the ZMP bound (a segment within it is not stretched again)."""
MID_P_GAIN, MID_V_GAIN, MID_VV_GAIN, MID_A_GAIN = 5.0 / 32.0, 15.0 / 8.0, 7.0 / 16.0, 1.5
"""Quintic Hermite basis (zero end accelerations) at the time midpoint (``paper_midpoints``)."""


@dataclass(frozen=True)
class CogParams(FromParams):
    """COG planner parameters (paper Sec. IV.B): v_x (m/s), m_s (m), g (s), heights (m), times (s)."""

    v_x: float = 0.04
    m_s: float = 0.02
    g: float = 0.2
    body_height: float = 0.16
    min_swing_time: float = 0.35
    transfer_factor: float = 2.0
    min_transfer_time: float = 0.3
    pair_mode: str = "paper"
    max_zmp_shift: float = 0.01

    def __post_init__(self) -> None:
        check_choice("pair_mode", self.pair_mode, PAIR_MODES)
        check_range("v_x", self.v_x, 0.0, 0.5, low_open=True)
        check_range("m_s", self.m_s, 0.0, 0.1, low_open=True)
        check_range("g", self.g, 0.0, 10.0)
        check_range("body_height", self.body_height, 0.05, 0.3)
        check_range("min_swing_time", self.min_swing_time, 0.0, 10.0, low_open=True)
        check_range("transfer_factor", self.transfer_factor, 0.5, 10.0)
        check_range("min_transfer_time", self.min_transfer_time, 0.0, 10.0, low_open=True)
        check_range("max_zmp_shift", self.max_zmp_shift, 0.0, 0.1, low_open=True)


    @property
    def margin(self) -> float:
        """Step 3: velocity-dependent margin m = max(0, m_s - g |v_x|)."""
        return max(0.0, self.m_s - self.g * abs(self.v_x))

    @property
    def v_y(self) -> float:
        """Step 4: |v_y| = |v_x| (1 - g |v_x| / m_s), clamped at 0."""
        return abs(self.v_x) * max(0.0, 1.0 - self.g * abs(self.v_x) / self.m_s)


@dataclass(frozen=True)
class CogPlan:
    """A COG trajectory (3-D quintic pieces) and the swing interval of every step.

    ``swing_times`` (n_steps, 2): lift-off and touch-down; ``dco``/``si``/``so`` (k, 3)
    critical points (empty for planners without them); ``margin`` the design margin (m).
    """

    planner: str
    cog: PiecewisePolynomial
    swing_times: np.ndarray
    dco: np.ndarray
    si: np.ndarray
    so: np.ndarray
    margin: float


@dataclass(frozen=True)
class PairStructure:
    """Swing pairs of a foothold plan: ``hind[j]``/``front[j]`` leg indices, ``left[j]`` side."""

    hind: np.ndarray
    front: np.ndarray
    left: np.ndarray


def pair_structure(fplan: FootholdPlan) -> PairStructure:
    """Check the steps form (hind, front) pairs of one side each; PlanningError otherwise."""
    legs = [contract.LEGS[i] for i in fplan.legs]
    if len(legs) == 0 or len(legs) % 2:
        raise PlanningError(f"the COG planner needs whole (hind, front) swing pairs; got {len(legs)} steps")
    hind, front = legs[0::2], legs[1::2]
    for j, (h, f) in enumerate(zip(hind, front, strict=True)):
        if not (h[1] == "h" and f[1] == "f" and h[0] == f[0]):
            raise PlanningError(f"steps {2 * j}, {2 * j + 1} are ({h}, {f}); the crawl needs a hind then the "
                                "front leg of the same side (order LH, LF, RH, RF)")
    return PairStructure(np.array([contract.LEGS.index(h) for h in hind]),
                         np.array([contract.LEGS.index(f) for f in front]),
                         np.array([h[0] == "l" for h in hind]))


def leg_index(side_left: bool, front: bool) -> int:
    return contract.LEGS.index(("l" if side_left else "r") + ("f" if front else "h"))


def extended_states(fplan: FootholdPlan, pairs: PairStructure) -> np.ndarray:
    """Foothold sets F(-2) .. F(N+1) (virtual ends, see module [choice]); index k + 2 is F(k)."""
    states = fplan.states()
    first_disp = fplan.targets[0] - fplan.initial[fplan.legs[0]]
    first_disp[2] = 0.0
    c_left = not pairs.left[0]
    ch, cf = leg_index(c_left, False), leg_index(c_left, True)
    f_m1 = states[0].copy()
    f_m1[cf] -= first_disp
    f_m2 = f_m1.copy()
    f_m2[ch] -= first_disp
    nxt = leg_index(not pairs.left[-1], False)
    moves = np.flatnonzero(fplan.legs == nxt)
    f_p1 = states[-1].copy()
    if moves.size:
        k = int(moves[-1])
        disp = states[k + 1, nxt] - states[k, nxt]
    else:
        disp = first_disp
    disp = np.array([disp[0], disp[1], 0.0])
    f_p1[nxt] += disp
    return np.concatenate([f_m2[None], f_m1[None], states, f_p1[None]])


def intersect(a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Intersections of lines a1-b1 and a2-b2 (rows, 2-D); PlanningError if parallel."""
    d1, d2 = b1 - a1, b2 - a2
    det = d1[:, 0] * (-d2[:, 1]) + d2[:, 0] * d1[:, 1]
    if np.any(np.abs(det) < PARALLEL_EPS):
        raise PlanningError(f"diagonals are parallel at pair(s) {np.flatnonzero(np.abs(det) < PARALLEL_EPS)}: "
                            "footholds are degenerate")
    r = a2 - a1
    s = (r[:, 0] * (-d2[:, 1]) + d2[:, 0] * r[:, 1]) / det
    return a1 + s[:, None] * d1


def cog_height(feet: np.ndarray, params: CogParams, geometry: LegGeometry) -> np.ndarray:
    """COG height over foothold sets (..., 4, 3): terrain-following ([choice] mean foot height)."""
    return np.mean(feet[..., 2], axis=-1) - geometry.foot_radius + params.body_height + geometry.com_B[2]


def start_end_points(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Rest COG points over the first and last stance (centroid of the feet, COM height)."""
    states = fplan.states()
    R = yaw_matrix(fplan.heading)
    out = []
    for feet in (states[0], states[-1]):
        xy = np.mean(feet[:, :2], axis=0) + (R @ geometry.com_B)[:2]
        out.append(np.array([xy[0], xy[1], cog_height(feet, params, geometry)]))
    return out[0], out[1]


def assemble(times: np.ndarray, P: np.ndarray, V: np.ndarray, A: np.ndarray | None = None) -> PiecewisePolynomial:
    """3-D COG spline: xy with the given knot velocities and accelerations (default 0), z a multi-knot quintic."""
    Vz, Az = knot_derivatives(times, P[:, 2:3])
    V3 = np.column_stack([V[:, :2], Vz[:, 0]])
    A3 = np.column_stack([np.zeros((times.size, 2)) if A is None else A[:, :2], Az[:, 0]])
    return hermite_quintic(times, P, V3, A3)


def unit_rows(u: np.ndarray) -> np.ndarray:
    """Rows of u scaled to unit length (zero rows stay zero)."""
    return u / np.maximum(np.linalg.norm(u, axis=1), PARALLEL_EPS)[:, None]


def shifted_intersection(a1, b1, w1, a2, b2, w2, m: float) -> np.ndarray:
    """Intersection of the lines a1-b1 and a2-b2 after shifting each by m towards w1 / w2 (rows)."""
    def shift(a, b, w):
        n = line_normals(a, b, w)
        return a + m * n, b + m * n
    p1, q1 = shift(a1, b1, w1)
    p2, q2 = shift(a2, b2, w2)
    return intersect(p1, q1, p2, q2)


@dataclass(frozen=True)
class PairGeometry:
    """Support triangles of every pair j (rows): ``hind`` (IF, CF, CH) while the hind leg swings,
    ``front`` (IH', CF, CH) while the front leg swings, ``double`` (X, CF, CH) their intersection
    (X = IF-CH x IH'-CF); ``incentre``/``inradius`` of the double support triangle."""

    hind: np.ndarray
    front: np.ndarray
    double: np.ndarray
    incentre: np.ndarray
    inradius: np.ndarray


def pair_geometry(s_before: np.ndarray, s_mid: np.ndarray, ih, if_, ch, cf) -> PairGeometry:
    """The triangles of ``PairGeometry`` from the foothold sets before / after each hind step."""
    k = np.arange(s_before.shape[0])
    hind = np.stack([s_before[k, if_, :2], s_before[k, cf, :2], s_before[k, ch, :2]], axis=1)
    front = np.stack([s_mid[k, ih, :2], s_mid[k, cf, :2], s_mid[k, ch, :2]], axis=1)
    x = intersect(hind[:, 0], hind[:, 2], front[:, 0], front[:, 1])
    double = np.stack([x, front[:, 1], front[:, 2]], axis=1)
    return PairGeometry(hind, front, double, *incircle(double))


@dataclass(frozen=True)
class PairKnots:
    """Knots of every pair j (rows): SI -> H (hind swing) -> F (four-leg, if H != F) -> SO (front swing).

    ``t_in``/``t_out``: time from DCO(j-1) to SI and from SO to DCO(j) (four-leg support);
    ``t_hind``, ``t_four``, ``t_front`` the segment durations; ``v_*``/``a_h`` knot derivatives
    (``a_h`` also at F: H = F whenever ``t_four`` is 0).
    """

    si: np.ndarray
    h: np.ndarray
    f: np.ndarray
    so: np.ndarray
    v_si: np.ndarray
    v_h: np.ndarray
    a_h: np.ndarray
    v_so: np.ndarray
    t_in: np.ndarray
    t_hind: np.ndarray
    t_four: np.ndarray
    t_front: np.ndarray
    t_out: np.ndarray


def adapted_switch(a: np.ndarray, geo: PairGeometry, mid: np.ndarray, m: float,
                   deep: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Step 7 where the paper's midpoint fails, for the pairs ``a``: hind touch-down points H and front
    lift-off points F (rows).

    If the double support triangle holds a circle of radius m (inradius r > m), its points at
    least m from every edge form the triangle shrunk about the incentre by (r - m) / r; H = F =
    the point of it closest to ``mid``. Otherwise no instant can have both swings' margins: the
    hind swing ends at H = rear limit x side edge (both shifted by m) and, after a four-leg
    shift, the front swing starts at F = forward limit x side edge (shifted by m).
    ``deep`` (``pair_mode: deep``): H and F are the incentres of the hind and front support triangles.
    """
    if deep:
        c = geo.incentre[a]
        return (c + DEEP_FRACTION * (incircle(geo.hind[a])[0] - c), c + DEEP_FRACTION * (incircle(geo.front[a])[0] - c))
    r, c = geo.inradius[a], geo.incentre[a]
    big = r > m + PARALLEL_EPS
    scale = np.where(big, (r - m) / np.maximum(r, PARALLEL_EPS), 1.0)
    w = closest_in_triangle(mid, c[:, None] + scale[:, None, None] * (geo.double[a] - c[:, None]))
    hind, front = geo.hind[a], geo.front[a]
    h = shifted_intersection(hind[:, 0], hind[:, 2], hind[:, 1], hind[:, 1], hind[:, 2], hind[:, 0], m)
    f = shifted_intersection(front[:, 0], front[:, 1], front[:, 2], front[:, 1], front[:, 2], front[:, 0], m)
    return np.where(big[:, None], w, h), np.where(big[:, None], w, f)


def pair_knots(adapted: np.ndarray, dco: np.ndarray, si: np.ndarray, so: np.ndarray, d: np.ndarray,
               geo: PairGeometry, params: CogParams) -> PairKnots:
    """Steps 2, 5 and 7 for every pair: the paper's knots, or the adapted ones where ``adapted``.

    Paper pair: SI, SO of step 5, velocity d at both, the pair time T = |DCO(j) - DCO(j-1)| / v_x
    spread over the chords; H = F = the swing segment's time midpoint (filled in by
    ``paper_midpoints`` once the knot speeds are known). Adapted pair: the COG runs straight
    DCO(j-1) -> H, H -> F, F -> DCO(j); SI / SO are where these lines cross the margin-shifted
    rear / forward limit; the COG halts at H and F (v = 0), so every swing segment is straight and
    its margin exact (convexity); T is spread over the chords DCO(j-1) -> SI -> H and F -> SO ->
    DCO(j), swings at least ``min_swing_time``; an H -> F shift takes
    ``transfer_factor * |F - H| / v_x`` (at least ``min_transfer_time``).
    """
    m, vx = params.margin, params.v_x
    J = si.shape[0]
    T = np.linalg.norm(dco[1:] - dco[:-1], axis=1) / vx
    a = np.linalg.norm(si - dco[:-1], axis=1)
    b = np.linalg.norm(so - si, axis=1)
    c = np.linalg.norm(dco[1:] - so, axis=1)
    total = np.maximum(a + b + c, PARALLEL_EPS)
    t_swing = np.maximum(T * b / total, 2.0 * params.min_swing_time)
    si, so = si.copy(), so.copy()
    h, f = 0.5 * (si + so), 0.5 * (si + so)
    v_si, v_so = d[:-1].copy(), d[1:].copy()
    t_in, t_out = T * a / total, T * c / total
    t_hind, t_front, t_four = 0.5 * t_swing, 0.5 * t_swing, np.zeros(J)
    a = np.flatnonzero(adapted)
    if a.size:
        deep = params.pair_mode == "deep"
        h[a], f[a] = adapted_switch(a, geo, 0.5 * (si[a] + so[a]), m, deep)
        m = np.maximum(m, geo.inradius[a]) if deep else np.full(a.size, m)  # the swings' margin
        hind, front = geo.hind[a], geo.front[a]
        rear0 = edge_distance(dco[a], hind[:, 0], hind[:, 2], hind[:, 1])
        rear1 = edge_distance(h[a], hind[:, 0], hind[:, 2], hind[:, 1])
        fwd0 = edge_distance(f[a], front[:, 0], front[:, 1], front[:, 2])
        fwd1 = edge_distance(dco[a + 1], front[:, 0], front[:, 1], front[:, 2])
        bad = (rear1 < m - PARALLEL_EPS) | (fwd0 < m - PARALLEL_EPS) | (rear0 >= m) | (fwd1 >= m)
        if np.any(bad):
            j = int(a[np.flatnonzero(bad)[0]])
            raise PlanningError(f"steps {2 * j}, {2 * j + 1}: the DCOs do not lie on the pair's diagonals "
                                "(degenerate footholds)")
        si[a] = dco[a] + np.minimum(1.0, (m - rear0) / (rear1 - rear0))[:, None] * (h[a] - dco[a])
        so[a] = f[a] + np.maximum(0.0, (fwd0 - m) / (fwd0 - fwd1))[:, None] * (dco[a + 1] - f[a])
        v_si[a] = unit_rows(h[a] - dco[a]) * np.linalg.norm(d[a], axis=1)[:, None]
        v_so[a] = unit_rows(dco[a + 1] - f[a]) * np.linalg.norm(d[a + 1], axis=1)[:, None]
        chords = np.linalg.norm(np.stack([si[a] - dco[a], h[a] - si[a], so[a] - f[a], dco[a + 1] - so[a]], axis=1),
                                axis=2)
        share = T[a, None] * chords / np.maximum(np.sum(chords, axis=1), PARALLEL_EPS)[:, None]
        t_in[a], t_out[a] = share[:, 0], share[:, 3]
        t_hind[a], t_front[a] = np.maximum(params.min_swing_time, share[:, 1]), np.maximum(params.min_swing_time,
                                                                                           share[:, 2])
        shift = np.linalg.norm(f[a] - h[a], axis=1)
        t_four[a] = np.where(shift < PARALLEL_EPS, 0.0,
                             np.maximum(params.min_transfer_time, params.transfer_factor * shift / vx))
    return PairKnots(si, h, f, so, v_si, np.zeros((J, 2)), np.zeros((J, 2)), v_so, t_in, t_hind, t_four, t_front,
                     t_out)


def clamp_knot_speeds(k: PairKnots, adapted: np.ndarray, start: np.ndarray, end: np.ndarray, t_start: float,
                      t_end: float) -> PairKnots:
    """[choice] knot speed at SI / SO scaled down to the slower adjacent segment's mean speed
    (chord / duration), so that stretched swings do not overshoot and come back; the adjacent
    segment on the pair side is SI -> SO (paper pair) or SI -> H / F -> SO (adapted pair)."""
    prev_end = np.vstack([start[None, :2], k.so[:-1]])
    next_start = np.vstack([k.si[1:], end[None, :2]])
    t_before = np.concatenate([[t_start], k.t_out[:-1] + k.t_in[1:]])
    t_after = np.concatenate([k.t_out[:-1] + k.t_in[1:], [t_end]])
    four_in = np.linalg.norm(k.si - prev_end, axis=1) / t_before
    four_out = np.linalg.norm(next_start - k.so, axis=1) / t_after
    swing_chord = np.where(adapted, np.linalg.norm(k.h - k.si, axis=1), np.linalg.norm(k.so - k.si, axis=1))
    swing_in = swing_chord / np.where(adapted, k.t_hind, k.t_hind + k.t_front)
    swing_chord = np.where(adapted, np.linalg.norm(k.so - k.f, axis=1), swing_chord)
    swing_out = swing_chord / np.where(adapted, k.t_front, k.t_hind + k.t_front)

    def scale(v: np.ndarray, limit: np.ndarray) -> np.ndarray:
        speed = np.linalg.norm(v, axis=1)
        return v * np.minimum(1.0, limit / np.maximum(speed, PARALLEL_EPS))[:, None]

    return replace(k, v_si=scale(k.v_si, np.minimum(four_in, swing_in)),
                   v_so=scale(k.v_so, np.minimum(four_out, swing_out)))


def paper_midpoints(k: PairKnots, adapted: np.ndarray) -> PairKnots:
    """Step 7 for paper pairs: H = F = the state (p, v, a) of the quintic SI -> SO (zero knot
    accelerations, duration D) at its time midpoint, so that splitting it there leaves the curve
    unchanged: quintic Hermite basis at 1/2 gives p = (p0 + p1) / 2 + 5 D (v0 - v1) / 32,
    v = 15 (p1 - p0) / (8 D) - 7 (v0 + v1) / 16, a = 3 (v1 - v0) / (2 D)."""
    paper = ~adapted
    dur = (k.t_hind + k.t_front)[paper, None]
    p0, p1, v0, v1 = k.si[paper], k.so[paper], k.v_si[paper], k.v_so[paper]
    h, v_h, a_h = k.h.copy(), k.v_h.copy(), k.a_h.copy()
    h[paper] = 0.5 * (p0 + p1) + MID_P_GAIN * dur * (v0 - v1)
    v_h[paper] = MID_V_GAIN * (p1 - p0) / dur - MID_VV_GAIN * (v0 + v1)
    a_h[paper] = MID_A_GAIN * (v1 - v0) / dur
    return replace(k, h=h, f=np.where(paper[:, None], h, k.f), v_h=v_h, a_h=a_h)


def stretch_knots(k: PairKnots, stretch: np.ndarray, adapted: np.ndarray) -> PairKnots:
    """The pair durations times ``stretch`` (4 J + 1,), one factor per segment in assembled order (start,
    then per pair: hind swing, four-leg shift, front swing, four-leg to the next pair; end). A paper pair's
    two swing halves share one factor (its H splits one quintic at the time midpoint)."""
    hind, four, front, between = stretch[1:-1:4], stretch[2:-1:4], stretch[3:-1:4], stretch[4:-1:4]
    both = np.maximum(hind, front)
    hind, front = np.where(adapted, hind, both), np.where(adapted, front, both)
    t_in, t_out = k.t_in.copy(), k.t_out.copy()
    t_out[:-1] *= between
    t_in[1:] *= between
    return replace(k, t_in=t_in, t_out=t_out, t_hind=k.t_hind * hind, t_four=k.t_four * four,
                   t_front=k.t_front * front)


def zmp_shift(cog: PiecewisePolynomial, height: float) -> np.ndarray:
    """Per segment of ``cog``: the largest sampled horizontal acceleration times ``height`` / g (m)."""
    u = np.linspace(0.0, 1.0, ZMP_SAMPLES)
    ts = cog.knots[:-1, None] + cog.durations[:, None] * u[None, :]
    acc = cog.evaluate(ts.reshape(-1), 2)[:, :2].reshape(ts.shape[0], ZMP_SAMPLES, 2)
    return np.max(np.linalg.norm(acc, axis=2), axis=1) * height / GRAVITY


def swing_margins(cog: PiecewisePolynomial, swing: np.ndarray, geo: PairGeometry) -> np.ndarray:
    """Smallest sampled margin (J, 2) of the hind / front swing of every pair to its support triangle."""
    s = np.linspace(0.0, 1.0, CHECK_SAMPLES)
    t0, t1 = swing[:, 0].reshape(-1, 2), swing[:, 1].reshape(-1, 2)  # (J, 2): hind, front
    ts = t0[..., None] + s * (t1 - t0)[..., None]  # (J, 2, S)
    p = cog.evaluate(ts.ravel())[:, :2].reshape(*ts.shape, 2)
    n, c = edge_planes(np.stack([geo.hind, geo.front], axis=1))  # (J, 2, 3, 2), (J, 2, 3)
    return np.min(p @ np.swapaxes(n, -1, -2) - c[:, :, None, :], axis=(-2, -1))


def plan_cog_line(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry) -> CogPlan:
    """Steps 1-7 of the line-based planner (see module docstring), step 7 checked and adapted."""
    pairs = pair_structure(fplan)
    J = pairs.hind.size
    F = extended_states(fplan, pairs)  # F[k + 2] = F(k)
    R = yaw_matrix(fplan.heading)
    e, lat = R[:2, 0], R[:2, 1]
    # side of pairs -1 .. J (virtual pairs at both ends alternate sides)
    left = np.concatenate([[not pairs.left[0]], pairs.left, [not pairs.left[-1]]])
    jj = np.arange(-1, J + 1)
    ih = np.where(left, contract.LEGS.index("lh"), contract.LEGS.index("rh"))
    if_ = np.where(left, contract.LEGS.index("lf"), contract.LEGS.index("rf"))
    ch = np.where(left, contract.LEGS.index("rh"), contract.LEGS.index("lh"))
    cf = np.where(left, contract.LEGS.index("rf"), contract.LEGS.index("lf"))
    s_before = F[2 * jj + 2]  # F(2j): before the pair's hind step
    s_mid = F[2 * jj + 3]  # F(2j+1): after it
    k = np.arange(jj.size)
    rear_a, rear_b = s_before[k, if_, :2], s_before[k, ch, :2]  # IF-CH of pair j
    fwd_a, fwd_b = s_mid[k, ih, :2], s_mid[k, cf, :2]  # IH'-CF of pair j
    # step 1: DCO(j), j = -1 .. J-1, on the forward limit of pair j
    fa, fb = fwd_a[:-1], fwd_b[:-1]
    x_prev = intersect(fa, fb, rear_a[:-1], rear_b[:-1])
    x_next = intersect(fa, fb, fwd_a[1:], fwd_b[1:])
    dco = 0.5 * (x_prev + x_next)
    u = fb - fa
    normal = np.column_stack([-u[:, 1], u[:, 0]]) / np.linalg.norm(u, axis=1)[:, None]
    normal *= np.sign(normal @ e)[:, None]  # towards the next pair's region
    # steps 3-4: margin and lateral boundary velocity (sign towards the next support side)
    m = params.margin
    sign = np.where(left[:-1], 1.0, -1.0)
    d = params.v_x * e[None, :] + (sign * params.v_y)[:, None] * lat[None, :]
    nd = np.sum(normal * d, axis=1)
    if np.any(nd <= PARALLEL_EPS):
        bad = int(np.flatnonzero(nd <= PARALLEL_EPS)[0]) - 1
        raise PlanningError(f"pair {bad}: the COG direction (v_x, v_y) does not cross the diagonal forward")
    lam = m / nd
    # step 5: SO(j) behind DCO(j) on the shifted forward limit, SI(j+1) ahead of it
    so = dco[1:] - lam[1:, None] * d[1:]
    si = dco[:-1] + lam[:-1, None] * d[:-1]
    real = slice(1, J + 1)
    geo = pair_geometry(s_before[real], s_mid[real], ih[real], if_[real], ch[real], cf[real])
    start, _ = start_end_points(fplan, params, geometry)
    end = np.array([*dco[-1], cog_height(F[-2], params, geometry)])  # rest on the last DCO
    z_si = cog_height(F[2 * np.arange(J) + 2], params, geometry)
    z_hf = cog_height(F[2 * np.arange(J) + 3], params, geometry)
    z_so = cog_height(F[2 * np.arange(J) + 4], params, geometry)
    # step 7, checked: pairs whose midpoint split leaves a swing short of the margin are adapted
    adapted = np.full(J, params.pair_mode == "deep")
    for _ in range(2 * J + 2):  # each pass adapts at least one more pair or ends
        stretch = np.ones(4 * J + 1)
        for _ in range(ZMP_PASSES):
            kn = stretch_knots(pair_knots(adapted, dco, si, so, d, geo, params), stretch, adapted)
            t_start = stretch[0] * max(params.min_transfer_time,
                                       params.transfer_factor * np.linalg.norm(kn.si[0] - start[:2]) / params.v_x)
            t_end = stretch[-1] * max(params.min_transfer_time,
                                      params.transfer_factor * np.linalg.norm(end[:2] - kn.so[-1]) / params.v_x)
            kn = paper_midpoints(clamp_knot_speeds(kn, adapted, start, end, t_start, t_end), adapted)
            # knots: start, (SI, H, F, SO) per pair, end
            seg = np.empty(4 * J + 1)
            seg[0], seg[-1] = t_start, t_end
            seg[1:-1:4], seg[2:-1:4], seg[3:-1:4] = kn.t_hind, kn.t_four, kn.t_front
            seg[4:-1:4] = kn.t_out[:-1] + kn.t_in[1:]
            times = np.concatenate([[0.0], np.cumsum(seg)])
            P = np.empty((4 * J + 2, 3))
            V = np.zeros((4 * J + 2, 3))
            A = np.zeros((4 * J + 2, 2))
            P[0], P[-1] = start, end
            for col, (xy, z) in enumerate(((kn.si, z_si), (kn.h, z_hf), (kn.f, z_hf), (kn.so, z_so))):
                P[1 + col:-1:4, :2], P[1 + col:-1:4, 2] = xy, z
            V[1:-1:4, :2], V[2:-1:4, :2], V[3:-1:4, :2], V[4:-1:4, :2] = kn.v_si, kn.v_h, kn.v_h, kn.v_so
            A[2:-1:4], A[3:-1:4] = kn.a_h, kn.a_h
            keep = np.concatenate([[True], np.diff(times) > MIN_SEGMENT_TIME])  # H = F, and SO = SI when m = 0
            cog = assemble(times[keep], P[keep], V[keep], A[keep])
            ratio = zmp_shift(cog, params.body_height) / params.max_zmp_shift  # per kept segment
            over = ratio > 1.0 + ZMP_TOL
            if not np.any(over):
                break
            stretch[np.flatnonzero(keep[1:])[over]] *= np.sqrt(ratio[over])
        # a switch point H short of the margin fails the sampled check below: adapt before checking it
        at_switch = np.minimum(triangle_margin(kn.h, geo.hind), triangle_margin(kn.h, geo.front))
        early = ~adapted & (at_switch < m - MARGIN_CHECK_TOL)
        if np.any(early):
            adapted |= early
            continue
        swing = np.empty((2 * J, 2))
        swing[0::2, 0], swing[0::2, 1] = times[1:-1:4], times[2:-1:4]
        swing[1::2, 0], swing[1::2, 1] = times[3:-1:4], times[4:-1:4]
        margins = swing_margins(cog, swing, geo)
        short = margins.min(axis=1) < m - MARGIN_CHECK_TOL
        if not np.any(short & ~adapted):
            break
        adapted |= short
    if np.any(margins < m - MARGIN_CHECK_TOL):
        j, col = np.unravel_index(int(np.argmin(margins)), margins.shape)
        step = 2 * int(j) + int(col)
        tri = (geo.hind if col == 0 else geo.front)[j]
        raise PlanningError(
            f"step {step} ({contract.LEGS[fplan.legs[step]]} swing): its support triangle (inscribed circle "
            f"{inradius(tri) * 1e3:.1f} mm) cannot hold the design margin m = {m * 1e3:.1f} mm (the adapted COG "
            f"keeps {margins[j, col] * 1e3:.1f} mm); lower m_s or raise v_x (m = m_s - g v_x), or change the footholds")
    return CogPlan("line", cog, swing, np.column_stack([dco, cog_height(F[2 * np.arange(-1, J) + 3], params,
                                                                        geometry)]),
                   P[1:-1:4].copy(), P[4:-1:4].copy(), m)


def inradius(tri: np.ndarray) -> float:
    """Radius of the circle inscribed in the triangle tri (3, 2)."""
    return float(incircle(np.asarray(tri, dtype=float))[1])
