"""The walk planner: footholds, the COG path and the swing splines chained into a ``WalkPlan``.

``make_plan`` chains the pieces of paper Sec. IV: footholds (Sec. IV.A, our own search),
the COG path (Sec. IV.B, line-based or the polygon baseline) and the swing trajectories,
and returns the plan as data (``ldog_common.walk_plan.WalkPlan``), which the controller samples.

[choice] The body keeps the walking heading (yaw = direction to the goal, 0 for a goal
straight ahead); pitch and roll follow the footholds and the body height keeps every stance
foot in reach (``body_pose``), both quintic splines (C2). The body target is the COG target
less the rotated constant COM offset of the nominal posture (the legs' motion shifts the true
COM by a few mm; the whole-body IK may correct for it).

Legs off the terrain (``leg_check``, ``leg_clearance``): the swings fly above the legs' shadow
(``swing``), and the finished plan's stances are checked at its own body poses
(``leg_clearance.stance_violations``). [choice] A touching step is re-planned without footholds within
``footholds.FORBIDDEN_BAND`` of its foothold along the heading, up to ``leg_replans`` times, the bars
accumulating: ``leg_repair: all`` (the default) bars every touching step's and keeps the plan with the
fewest touching stances (``_repair_all``); ``earliest`` bars the earliest touching step's foothold each
time and keeps the plan that touches latest (``_repair_earliest``; measured, not adopted). Either keeps
only plans that do not leave the joint limits more often than the first (``unreachable_samples``,
``IK_SLACK_SAMPLES``).

Final check (``check_reach``): every stance foot within ``REACH_CHECK_FRACTION`` of the leg
length (+ ``REACH_TOL``) from its hip-pitch joint (``LegGeometry.leg_extension``), at the planned body pose, every
``REACH_CHECK_PERIOD``; PlanningError otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ldog_common.rotations import rotation_zyx
from ldog_common.walk_plan import Footstep, WalkPlan
from ldog_planner.body_pose import BodyParams, BodyPlan, plan_body
from ldog_planner.cog_planner import CogParams, CogPlan, plan_cog_line
from ldog_planner.footholds import FootholdParams, FootholdPlan, StanceLegCheck, nominal_footholds, plan_footholds
from ldog_planner.kinematics import LegGeometry, leg_geometry
from ldog_planner.leg_clearance import LegClearanceParams, leg_points, leg_shapes, stance_violations
from ldog_planner.polygon_planner import plan_cog_polygon
from ldog_planner.swing import LegPostures, SwingParams, swing_trajectory
from msg_defs import contract
from msg_defs.errors import ConfigError, PlanningError, check_choice
from msg_defs.height_map import HeightMap

PLANNERS: tuple[str, ...] = ("line", "polygon")
REACH_CHECK_PERIOD = 0.05
"""Period (s) at which the finished plan's stance feet are checked for reach."""
REACH_CHECK_FRACTION = 1.0
"""Fraction of the leg length a stance foot may be from its hip in the finished plan."""
IK_SLACK_SAMPLES = 2
"""A re-plan may have this many more samples (``unreachable_samples``) than the first plan: a swing
foot out of the joint limits for a tenth of a second, which the controller rides out holding its
last trackable posture (``max_bad_target_ticks``)."""
REACH_TOL = 0.006
"""Tolerance (m) of that check: the foothold search only estimates the body path."""


@dataclass(frozen=True)
class PlannerParams:  # the fields in the order of PARTS
    """All planner parameters; ``from_params`` reads the flat ``ldog_planner`` ROS mapping."""

    footholds: FootholdParams = field(default_factory=FootholdParams)
    cog: CogParams = field(default_factory=CogParams)
    swing: SwingParams = field(default_factory=SwingParams)
    body: BodyParams = field(default_factory=BodyParams)
    legs: LegClearanceParams = field(default_factory=LegClearanceParams)

    def __post_init__(self) -> None:
        if self.body.min_body_height > self.cog.body_height:
            raise ConfigError(f"min_body_height={self.body.min_body_height} must not exceed "
                              f"body_height={self.cog.body_height}")

    @classmethod
    def from_params(cls, params: dict) -> PlannerParams:
        known = {f.name for c in PARTS for f in fields(c)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ConfigError(f"unknown planner parameter(s) {unknown}; valid: {sorted(known)}")
        return cls(*(part.from_params(params) for part in PARTS))

    def to_dict(self) -> dict:
        out: dict = {}
        for group in fields(self):
            part = getattr(self, group.name)
            out.update({f.name: getattr(part, f.name) for f in fields(part)})
        return out


PARTS = (FootholdParams, CogParams, SwingParams, BodyParams, LegClearanceParams)
"""The parameter groups of ``PlannerParams``, in its field order."""


def plan_cog(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry, planner: str = "line") -> CogPlan:
    """Dispatch to the line-based planner or the polygon baseline."""
    check_choice("planner", planner, PLANNERS)
    return (plan_cog_line if planner == "line" else plan_cog_polygon)(fplan, params, geometry)


def start_feet(height_map: HeightMap, start, geometry: LegGeometry) -> np.ndarray:
    """Start footholds: a (4, 3) array as given, or a pose (x, y, yaw) standing nominally."""
    arr = np.asarray(start, dtype=float)
    if arr.shape == (4, 3):
        return arr
    if arr.shape == (3,):
        return nominal_footholds(height_map, geometry, arr[0], arr[1], arr[2])
    raise ConfigError(f"start must be footholds (4, 3) or a pose (x, y, yaw); got shape {arr.shape}")


def make_plan(height_map: HeightMap, start, goal: tuple[float, float], params: PlannerParams | dict | None = None,
              planner: str = "line", geometry: LegGeometry | None = None) -> WalkPlan:
    """Plan a crawl from ``start`` (footholds (4, 3) or pose (x, y, yaw)) to ``goal`` (x, y)."""
    check_choice("planner", planner, PLANNERS)
    goal_xy = np.asarray(goal, dtype=float)
    if goal_xy.shape != (2,) or not np.all(np.isfinite(goal_xy)):
        raise PlanningError(f"goal must be two finite coordinates (x, y) in m, got {goal!r}")
    if not np.all(np.isfinite(np.asarray(start, dtype=float))):
        raise PlanningError(f"start must be finite (footholds (4, 3) or a pose (x, y, yaw)), got {start!r}")
    if params is None:
        params = PlannerParams()
    elif isinstance(params, dict):
        params = PlannerParams.from_params(params)
    geometry = geometry or leg_geometry()
    feet0 = start_feet(height_map, start, geometry)
    plan = _plan_once(height_map, feet0, goal, params, planner, geometry, {})
    bad = stance_violations(plan, height_map, params.legs) if params.legs.leg_check else {}
    if bad and params.legs.leg_replans:
        repair = _repair_earliest if params.legs.leg_repair == "earliest" else _repair_all
        plan = repair(lambda forbidden, swings=True: _plan_once(height_map, feet0, goal, params, planner, geometry,
                                                                forbidden, swings),
                      lambda p: stance_violations(p, height_map, params.legs), plan, bad, params.legs.leg_replans)
    check_reach(plan, geometry)
    return plan


def _bar(forbidden: dict[int, np.ndarray], k: int, xy: np.ndarray) -> dict[int, np.ndarray]:
    """``forbidden`` with one more barred foothold ``xy`` for step ``k`` (a new mapping)."""
    return {**forbidden, k: np.vstack([forbidden[k], xy]) if k in forbidden else xy[None]}


def _repair_all(replan, violations, plan: WalkPlan, bad: dict[int, np.ndarray], rounds: int) -> WalkPlan:
    """``leg_repair: all``: each re-plan bars the footholds of every touching step of the last plan;
    [choice] a re-plan is kept only if fewer of its stances touch and its feet leave the legs' joint
    limits at most IK_SLACK_SAMPLES more often than the first plan's (a foothold pushed far from the
    body otherwise squats the body until a swing over a barrier leaves them)."""
    best, best_bad, forbidden = plan, bad, {}
    allowed = unreachable_samples(plan) + IK_SLACK_SAMPLES
    for _ in range(rounds):
        for k, xy in bad.items():
            forbidden = _bar(forbidden, k, xy)
        try:
            plan = replan(forbidden)
        except PlanningError:
            break  # no plan without those footholds: keep the best one so far
        bad = violations(plan)
        if len(bad) < len(best_bad) and unreachable_samples(plan) <= allowed:
            best, best_bad = plan, bad
        if not bad:
            break
    return best


def touch_times(plan: WalkPlan, bad: dict[int, np.ndarray]) -> tuple[float, ...]:
    """Touch-down times of the touching steps ``bad``, in order, then +inf: of two plans the one whose
    tuple is larger (lexicographically) touches later (none touching: ``(inf,)``, the largest)."""
    return (*sorted(plan.steps[k].t_touchdown for k in bad), np.inf)


def _repair_earliest(replan, violations, plan: WalkPlan, bad: dict[int, np.ndarray], rounds: int) -> WalkPlan:
    """``leg_repair: earliest``: each re-plan bars one more foothold, the earliest touching step's of the
    last plan, keeping the bars before. The foothold search is sequential, so the steps before it stay as
    they were and the walk is repaired in the order the robot meets it. A step for which no plan exists
    with one more bar is left as it is (its bars stay) and the next touching step is repaired. [choice]
    The plan kept is the one whose touching stances come latest (``touch_times``) among those that leave
    the joint limits at most IK_SLACK_SAMPLES more often than the first plan: the robot walks farthest
    before a leg meets the terrain."""
    best, best_key, forbidden, given_up = plan, touch_times(plan, bad), {}, set()
    allowed = unreachable_samples(plan) + IK_SLACK_SAMPLES
    for _ in range(rounds):
        todo = [k for k in sorted(bad) if k not in given_up]
        if not todo:
            break
        k = todo[0]
        barred = _bar(forbidden, k, bad[k])
        try:
            layout = replan(barred, swings=False)  # the stance check needs no swings: they follow if it is kept
        except PlanningError:
            given_up.add(k)
            continue
        forbidden, bad = barred, violations(layout)
        key = touch_times(layout, bad)
        if key > best_key:
            plan = replan(barred)
            if unreachable_samples(plan) <= allowed:
                best, best_key = plan, key
    return best


def unreachable_samples(plan: WalkPlan) -> int:
    """How many feet of ``plan`` (stance and swing), sampled every ``REACH_CHECK_PERIOD`` at the planned
    body pose, have no solution of the closed-form leg IK within the URDF's joint limits."""
    from ldog_common.leg_ik import solve_leg
    from ldog_common.robot_model import load_robot

    chains = leg_shapes().chains
    ts = np.arange(0.0, plan.duration, REACH_CHECK_PERIOD)
    body, R = plan.body_at(ts)
    feet, _ = plan.contacts_at(ts)
    for step in plan.steps:
        on = (ts > step.t_liftoff) & (ts < step.t_touchdown)
        feet[on, contract.LEGS.index(step.leg)] = step.swing.evaluate(ts[on])
    p_B = np.einsum("nji,nkj->nki", R, feet - body[:, None, :]).tolist()
    guess = load_robot().q_nominal[7:].tolist()
    return sum(solve_leg(chains[i], p[i], guess[3 * i:3 * i + 3]) is None for p in p_B for i in range(4))


def leg_postures(body: BodyPlan, heading: float, geometry: LegGeometry, leg: int, times: tuple[float, float],
                 feet: tuple[np.ndarray, np.ndarray]) -> LegPostures:
    """``leg``'s cylinder axis points relative to its foot at lift-off and touch-down (``times``, feet
    ``feet``), the body where the plan puts it then."""
    ts = np.asarray(times, dtype=float)
    ang = body.attitude.evaluate(ts)
    R = rotation_zyx(heading, ang[:, 0], ang[:, 1])
    p_body = body.cog.evaluate(ts) - R @ geometry.com_B
    foot = np.asarray(feet, dtype=float)
    shapes = leg_shapes()
    pts = leg_points(shapes, leg, p_body, R, foot)
    return LegPostures(pts[0] - foot[0], pts[1] - foot[1], shapes.radii)


def _plan_once(height_map: HeightMap, feet0: np.ndarray, goal, params: PlannerParams, planner: str,
               geometry: LegGeometry, forbidden: dict[int, np.ndarray], swings: bool = True) -> WalkPlan:
    """One pass of ``make_plan``: footholds (without the ``forbidden`` ones), COG, body and swings (without
    ``swings``: every step's ``swing`` is None, a layout for the stance checks only)."""
    legs = params.legs
    leg_check = StanceLegCheck(legs.leg_clearance, params.cog.body_height) \
        if legs.leg_check and legs.leg_check_footholds else None
    fplan = plan_footholds(height_map, feet0, goal, geometry, params.footholds, body=params.body,
                           margin=params.cog.margin, forbidden=forbidden, leg_check=leg_check)
    cplan = plan_cog(fplan, params.cog, geometry, planner)
    states = fplan.states()
    body = plan_body(cplan.cog, states, fplan.legs, cplan.swing_times, fplan.heading, params.body,
                     params.cog.body_height, geometry, params.footholds.reach_min_fraction)
    steps = []
    for k, leg in enumerate(fplan.legs):
        t0, t1 = (float(x) for x in cplan.swing_times[k])
        traj = None
        if swings:
            postures = (leg_postures(body, fplan.heading, geometry, int(leg), (t0, t1),
                                     (states[k, leg], fplan.targets[k])) if params.legs.leg_check else None)
            traj = swing_trajectory(height_map, states[k, leg], fplan.targets[k], t0, t1, params.swing,
                                    geometry.foot_radius, postures)
        steps.append(Footstep(contract.LEGS[leg], t0, t1, states[k, leg], fplan.targets[k], traj))
    return WalkPlan(planner, contract.LEGS, fplan.initial, steps, body.cog, cplan.dco, cplan.si, cplan.so,
                    params.to_dict(), body.cog.end, fplan.heading, geometry.com_B, body.attitude)


def check_reach(plan: WalkPlan, geometry: LegGeometry, fraction: float = REACH_CHECK_FRACTION) -> None:
    """PlanningError if a stance foot leaves its hip's reach (at the planned body pose) along the plan."""
    ts = np.arange(0.0, plan.duration, REACH_CHECK_PERIOD)
    body, R = plan.body_at(ts)
    feet, stance = plan.contacts_at(ts)
    viol = geometry.reach_violation(feet, body, R, 0.0, fraction) * stance
    bad = np.flatnonzero(np.any(viol > REACH_TOL, axis=1))
    if bad.size:
        n = int(bad[0])
        i = int(np.argmax(viol[n]))
        raise PlanningError(f"at t={ts[n]:.2f} s the {contract.LEGS[i]} foot is {viol[n, i]:.3f} m beyond reach "
                            f"of its hip (body at {body[n, :2].round(3).tolist()})")
