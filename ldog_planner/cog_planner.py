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

[choice] points:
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
- Height: COG z at each knot = mean height of the feet on the ground then + body height
  above ground + the COM offset of the nominal posture; a multi-knot quintic joins them.
  This is the planner's own (level-body) estimate; ``make_plan`` replaces the z by the body
  height and attitude of ``body_pose`` (the xy path, which alone decides stability, stays).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ldog_planner.footholds import FootholdPlan
from ldog_planner.kinematics import LegGeometry, yaw_matrix
from ldog_planner.splines import PiecewisePolynomial, hermite_quintic, knot_derivatives
from msg_defs import contract
from msg_defs.errors import PlanningError, check_range

PARALLEL_EPS = 1e-9
"""Determinant below which two lines count as parallel."""
MIN_SEGMENT_TIME = 1e-4
"""Knots closer in time than this (s) are merged (e.g. SO = SI when the margin is 0)."""


@dataclass(frozen=True)
class CogParams:
    """COG planner parameters (paper Sec. IV.B): v_x (m/s), m_s (m), g (s), heights (m), times (s)."""

    v_x: float = 0.04
    m_s: float = 0.02
    g: float = 0.2
    body_height: float = 0.16
    min_swing_time: float = 0.35
    transfer_factor: float = 2.0
    min_transfer_time: float = 0.3

    def __post_init__(self) -> None:
        check_range("v_x", self.v_x, 0.0, 0.5, low_open=True)
        check_range("m_s", self.m_s, 0.0, 0.1, low_open=True)
        check_range("g", self.g, 0.0, 10.0)
        check_range("body_height", self.body_height, 0.05, 0.3)
        check_range("min_swing_time", self.min_swing_time, 0.0, 10.0, low_open=True)
        check_range("transfer_factor", self.transfer_factor, 0.5, 10.0)
        check_range("min_transfer_time", self.min_transfer_time, 0.0, 10.0, low_open=True)

    @classmethod
    def from_params(cls, params: dict) -> CogParams:
        """Build from a ROS-parameter mapping (keys not of this class are ignored)."""
        return cls(**{f.name: params[f.name] for f in fields(cls) if f.name in params})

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


def assemble(times: np.ndarray, P: np.ndarray, V: np.ndarray) -> PiecewisePolynomial:
    """3-D COG spline: xy with the given knot velocities and zero acceleration, z a multi-knot quintic."""
    Vz, Az = knot_derivatives(times, P[:, 2:3])
    V3 = np.column_stack([V[:, :2], Vz[:, 0]])
    A3 = np.column_stack([np.zeros((times.size, 2)), Az[:, 0]])
    return hermite_quintic(times, P, V3, A3)


def plan_cog_line(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry) -> CogPlan:
    """Steps 1-7 of the line-based planner (see module docstring)."""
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
    # step 2: pair times, spread over the chords DCO(j-1) -> SI(j) -> SO(j) -> DCO(j)
    T = np.linalg.norm(dco[1:] - dco[:-1], axis=1) / params.v_x
    a = np.linalg.norm(si - dco[:-1], axis=1)
    b = np.linalg.norm(so - si, axis=1)
    c = np.linalg.norm(dco[1:] - so, axis=1)
    total = np.maximum(a + b + c, PARALLEL_EPS)
    t_swing = np.maximum(T * b / total, 2.0 * params.min_swing_time)
    t_in, t_out = T * a / total, T * c / total
    t_four = t_out[:-1] + t_in[1:]  # SO(j) -> SI(j+1)
    start, _ = start_end_points(fplan, params, geometry)
    end = np.array([*dco[-1], cog_height(F[-2], params, geometry)])  # rest on the last DCO
    t_start = max(params.min_transfer_time, params.transfer_factor * np.linalg.norm(si[0] - start[:2]) / params.v_x)
    t_end = max(params.min_transfer_time, params.transfer_factor * np.linalg.norm(end[:2] - so[-1]) / params.v_x)
    # knots: start, SI0, SO0, SI1, SO1, ..., SO(J-1), end
    seg = np.empty(2 * J + 1)
    seg[0], seg[-1] = t_start, t_end
    seg[1:-1:2] = t_swing
    seg[2:-1:2] = t_four
    times = np.concatenate([[0.0], np.cumsum(seg)])
    z_si = cog_height(F[2 * np.arange(J) + 2], params, geometry)
    z_so = cog_height(F[2 * np.arange(J) + 4], params, geometry)
    P = np.empty((2 * J + 2, 3))
    V = np.zeros((2 * J + 2, 2))
    P[0], P[-1] = start, end
    P[1:-1:2, :2], P[1:-1:2, 2] = si, z_si
    P[2:-1:2, :2], P[2:-1:2, 2] = so, z_so
    V[1:-1:2] = d[:-1]
    V[2:-1:2] = d[1:]
    # [choice] knot speed: d scaled down to the slower adjacent segment's mean speed (chord / duration),
    # so that stretched swings do not overshoot and come back
    chord = np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1)
    mean_speed = chord / np.maximum(seg, MIN_SEGMENT_TIME)
    mean_speed[seg <= MIN_SEGMENT_TIME] = np.inf
    adjacent = np.minimum(mean_speed[:-1], mean_speed[1:])
    speed = np.linalg.norm(V[1:-1], axis=1)
    V[1:-1] *= np.minimum(1.0, adjacent / np.maximum(speed, PARALLEL_EPS))[:, None]
    keep = np.concatenate([[True], np.diff(times) > MIN_SEGMENT_TIME])  # merge SO = SI knots (m = 0)
    cog = assemble(times[keep], P[keep], np.column_stack([V, np.zeros(len(V))])[keep])
    t_si = times[1:-1:2]
    t_mid = t_si + 0.5 * t_swing  # step 7
    swing = np.empty((2 * J, 2))
    swing[0::2, 0], swing[0::2, 1] = t_si, t_mid
    swing[1::2, 0], swing[1::2, 1] = t_mid, t_si + t_swing
    z_dco = cog_height(F[2 * np.arange(-1, J) + 3], params, geometry)
    return CogPlan("line", cog, swing, np.column_stack([dco, z_dco]), P[1:-1:2].copy(), P[2:-1:2].copy(), m)

