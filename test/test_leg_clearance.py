"""Leg clearance over the perceived terrain (ldog_planner/leg_clearance.py and its use in the plan)."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from ldog_common.robot_model import load_robot, urdf_path
from ldog_common.terrain import course_height_map
from ldog_planner.body_pose import BodyPlan
from ldog_planner.kinematics import leg_geometry
from ldog_planner.leg_clearance import (
    LEG_REPAIRS,
    LegClearanceParams,
    clearances,
    leg_points,
    leg_shapes,
    stance_violations,
)
from ldog_planner.plan import PlannerParams, leg_postures, make_plan, touch_times
from ldog_planner.swing import swing_trajectory
from ldog_sim.conversions import pin_to_bullet
from msg_defs import contract
from msg_defs.errors import ConfigError
from msg_defs.height_map import HeightMap

SEED = 3
POSES = 60
JOINT_SPREAD = 0.7
"""Hip pitch and knee within this of the nominal posture (rad), hip roll within ROLL_SPREAD."""
ROLL_SPREAD = 0.2
RES = 0.0025
SIGN_MARGIN = 0.006
"""Cases nearer than this (m) to contact in PyBullet are not compared (the axis samples and the map's
interpolation approximate the cylinders)."""


def _random_pose(robot, rng) -> np.ndarray:
    model = robot.model
    q = robot.q_nominal.copy()
    q[:3] = rng.uniform(-0.5, 0.5, 3)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3))).coeffs()
    for leg in contract.LEGS:
        for joint, spread in (("hip_roll", ROLL_SPREAD), ("hip_pitch", JOINT_SPREAD), ("knee", JOINT_SPREAD)):
            iq = model.joints[model.getJointId(f"{leg}_{joint}")].idx_q
            q[iq] += rng.uniform(-spread, spread)
    return q


def test_leg_points_are_the_collision_cylinders_axes():
    """From the body pose and the foot alone (the planner's view), the points lie on the URDF's thigh and
    lower-leg cylinder axes as pinocchio's forward kinematics places them."""
    robot = load_robot()
    model, data = robot.model, robot.data()
    geom = pin.buildGeomFromUrdf(model, str(urdf_path()), pin.COLLISION)
    shapes = leg_shapes()
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for _ in range(POSES):
        q = _random_pose(robot, rng)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for i, leg in enumerate(contract.LEGS):
            ref = []
            for joint, n in (("hip_pitch", 6), ("knee", 8)):
                jid = model.getJointId(f"{leg}_{joint}")
                cyl = next(o for o in geom.geometryObjects
                           if o.parentJoint == jid and hasattr(o.geometry, "halfLength"))
                ends = [data.oMi[jid].act(cyl.placement.act(np.array([0.0, 0.0, s * cyl.geometry.halfLength])))
                        for s in (-1.0, 1.0)]
                ref.append(np.linspace(ends[0], ends[1], n))
            pts = leg_points(shapes, i, data.oMi[1].translation, data.oMi[1].rotation,
                             data.oMf[robot.foot_frames[i]].translation)
            worst = max(worst, float(np.max(np.abs(pts - np.concatenate(ref)))))
    assert worst < 1e-9, f"largest deviation from pinocchio's cylinder axes: {worst:.3g} m"


def _box_map(x0: float, x1: float, top: float) -> HeightMap:
    x = np.arange(-1.0, 1.0, RES)
    y = np.arange(-1.0, 1.0, RES)
    X, _ = np.meshgrid(x, y, indexing="ij")
    return HeightMap(-1.0, -1.0, RES, np.where((X >= x0) & (X <= x1), top, -1.0))


def test_clearance_sign_agrees_with_bullet():
    """A box across the path under a leg: the leg's least clearance has the sign of PyBullet's distance
    between the leg's links and the box (an independent geometry), wherever that is clear of contact,
    except on the cautious side at the lower leg's end."""
    robot = load_robot()
    model, data = robot.model, robot.data()
    shapes = leg_shapes()
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf_path()), useFixedBase=True, physicsClientId=client)
        link = {pb.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
                for j in range(pb.getNumJoints(body, physicsClientId=client))}
        joint = {pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
                 for j in range(pb.getNumJoints(body, physicsClientId=client))}
        r_B_com = np.asarray(pb.getDynamicsInfo(body, -1, physicsClientId=client)[3])
        rng = np.random.default_rng(SEED)
        compared = 0
        unsafe, cautious = [], []
        for _ in range(POSES):
            q = _random_pose(robot, rng)
            base, jq, _ = pin_to_bullet(q, np.zeros(contract.NV), r_B_com)
            pb.resetBasePositionAndOrientation(body, base.p_W_com.tolist(), base.quat_WB.tolist(),
                                               physicsClientId=client)
            for name, a in zip(contract.JOINT_NAMES, jq, strict=True):
                pb.resetJointState(body, joint[name], float(a), physicsClientId=client)
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacements(model, data)
            i = int(rng.integers(4))
            leg = contract.LEGS[i]
            foot = data.oMf[robot.foot_frames[i]].translation
            pts = leg_points(shapes, i, data.oMi[1].translation, data.oMi[1].rotation, foot)
            x0 = foot[0] + rng.uniform(-0.12, 0.08)
            x1 = x0 + rng.uniform(0.01, 0.06)
            top = foot[2] + rng.uniform(0.0, 0.08)
            half = [(x1 - x0) / 2, 1.0, (top + 1.0) / 2]
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
            box = pb.createMultiBody(0.0, shape, basePosition=[(x0 + x1) / 2, 0.0, (top - 1.0) / 2],
                                     physicsClientId=client)
            dist = min(c[8] for lk in (f"{leg}_upper_leg", f"{leg}_lower_leg")
                       for c in pb.getClosestPoints(body, box, 0.5, linkIndexA=link[lk], physicsClientId=client))
            pb.removeBody(box, physicsClientId=client)
            if abs(dist) < SIGN_MARGIN:
                continue
            ours = float(np.min(clearances(_box_map(x0, x1, top), pts, shapes.radii)))
            compared += 1
            if (ours > 0) != (dist > 0):
                cautious.append((dist, ours, top - foot[2])) if dist > 0 else unsafe.append((dist, ours))
    finally:
        pb.disconnect(client)
    assert compared >= POSES // 2
    assert not unsafe, f"clear by our clearance, in contact by PyBullet: {unsafe}"
    # the one approximation on the cautious side: a cylinder's flat lower end is taken as round, so a box
    # top less than a radius above the foot centre, under the lower leg's end, counts as touching
    assert all(h < shapes.radii[-1] for *_, h in cautious), cautious
    assert len(cautious) <= compared // 10, f"{len(cautious)} cautious of {compared}: {cautious}"


def test_validation_names_the_value():
    with pytest.raises(ConfigError, match="leg_clearance"):
        LegClearanceParams(leg_clearance=-0.01)
    with pytest.raises(ConfigError, match="leg_check"):
        LegClearanceParams(leg_check="yes")
    with pytest.raises(ConfigError, match="leg_replans"):
        LegClearanceParams(leg_replans=-1)
    with pytest.raises(ConfigError, match="leg_check_footholds"):
        LegClearanceParams(leg_check_footholds="yes")
    with pytest.raises(ConfigError, match="leg_repair"):
        LegClearanceParams(leg_repair="latest")


END_COLUMN = 0.02
"""m: the swing's ends (this close horizontally to lift-off or touch-down) are left out: there the
leg stands in the postures the stance checks judge."""


def _least_leg_clearance(hm, step, postures, traj) -> float:
    shapes = leg_shapes()
    t = np.linspace(step.t_liftoff, step.t_touchdown, 200)
    feet = traj.evaluate(t)
    d0 = np.linalg.norm(feet[:, :2] - step.start[:2], axis=1)
    d1 = np.linalg.norm(feet[:, :2] - step.target[:2], axis=1)
    mid = (d0 > END_COLUMN) & (d1 > END_COLUMN)
    if not np.any(mid):
        return np.inf
    return min(float(np.min(clearances(hm, feet[mid, None, :] + offsets[None], shapes.radii)))
               for offsets in (postures.liftoff, postures.touchdown))


def test_swings_keep_the_legs_higher_over_logs():
    """On the `logs` course, every swing flown above the legs' shadow keeps its leg (in the lift-off and
    touch-down postures) at least as far above the terrain as the foot-only hull would, and some by more."""
    hm = course_height_map("logs")
    params = PlannerParams()
    plan = make_plan(hm, (0.0, 0.0, 0.0), (1.6, 0.0), params)
    body = BodyPlan(plan.cog, plan.attitude)
    r = load_robot().foot_radius
    gains = []
    for step in plan.steps:
        postures = leg_postures(body, plan.heading, leg_geometry(), contract.LEGS.index(step.leg),
                                (step.t_liftoff, step.t_touchdown), (step.start, step.target))
        plain = swing_trajectory(hm, step.start, step.target, step.t_liftoff, step.t_touchdown, params.swing, r)
        with_legs = _least_leg_clearance(hm, step, postures, step.swing)
        without = _least_leg_clearance(hm, step, postures, plain)
        assert with_legs >= min(without, params.swing.clearance) - 1e-9, (step.leg, step.t_liftoff, with_legs, without)
        gains.append(with_legs - without)
    assert max(gains) > 0.005, max(gains)


def _plain(params: PlannerParams, **legs) -> PlannerParams:
    return replace(params, legs=replace(params.legs, **legs))


def test_flat_plans_do_not_change():
    """On flat ground no leg comes near the terrain: the plan is the same with the checks (the foothold
    search's leg test included) and without them."""
    hm = course_height_map("flat")
    params = _plain(PlannerParams(), leg_check_footholds=True)
    on = make_plan(hm, (0.0, 0.0, 0.0), (0.6, 0.0), params)
    off = make_plan(hm, (0.0, 0.0, 0.0), (0.6, 0.0), _plain(params, leg_check=False))
    assert stance_violations(on, hm, params.legs) == {}
    ts = np.linspace(0.0, on.duration, 200)
    np.testing.assert_array_equal(on.contacts_at(ts)[0], off.contacts_at(ts)[0])
    for a, b in zip(on.steps, off.steps, strict=True):
        np.testing.assert_array_equal(a.swing.evaluate(ts), b.swing.evaluate(ts))


@pytest.mark.parametrize("repair", LEG_REPAIRS)
def test_replanning_removes_stances_on_a_step_edge(repair):
    """The `steps` course: the first plan stands legs against the steps' edges; the re-plans leave fewer."""
    hm = course_height_map("steps")
    params = _plain(PlannerParams(), leg_repair=repair)
    once = make_plan(hm, (0.0, 0.0, 0.0), (1.7, 0.0), _plain(params, leg_replans=0))
    final = make_plan(hm, (0.0, 0.0, 0.0), (1.7, 0.0), params)
    before, after = stance_violations(once, hm, params.legs), stance_violations(final, hm, params.legs)
    assert len(before) >= 3, before
    assert len(after) < len(before), (before, after)


@pytest.mark.parametrize("course", ["rocks", "round_rocks", "slope"])
def test_the_foothold_search_leaves_fewer_stances_touching_in_the_first_plan(course):
    """The foothold search's own leg test estimates the body at both ends of each stance; the plan's check,
    at the body path the COG planner then makes, finds fewer touching stances in the first plan (no re-plans)
    than without that test."""
    hm = course_height_map(course)
    params = _plain(PlannerParams(), leg_replans=0)
    goal = (1.6, 0.0)
    with_test = make_plan(hm, (0.0, 0.0, 0.0), goal, _plain(params, leg_check_footholds=True))
    without = make_plan(hm, (0.0, 0.0, 0.0), goal, _plain(params, leg_check_footholds=False))
    on, off = stance_violations(with_test, hm, params.legs), stance_violations(without, hm, params.legs)
    print(f"{course}: touching stances {len(on)} with the search's leg test, {len(off)} without")
    assert len(on) < len(off), (on, off)


def test_touch_times_order_plans_by_when_a_leg_first_touches():
    """Of two plans, the one whose touching stances begin later (compared in time order) is the larger;
    a plan that touches nowhere is larger than any that does."""
    plan = make_plan(course_height_map("flat"), (0.0, 0.0, 0.0), (0.4, 0.0), PlannerParams())
    downs = [s.t_touchdown for s in plan.steps]
    xy = np.zeros(2)
    early, late = {0: xy}, {3: xy}
    assert touch_times(plan, late) > touch_times(plan, early)
    assert touch_times(plan, {}) > touch_times(plan, late) == (downs[3], np.inf)
    assert touch_times(plan, {0: xy, 5: xy}) > touch_times(plan, {0: xy, 4: xy})
    assert touch_times(plan, {0: xy}) > touch_times(plan, {0: xy, 4: xy})  # fewer after the same first


EARLIEST_ROUNDS = 60
"""The re-plans ``leg_repair: earliest`` was measured with (docs/method.md)."""


def test_earliest_repair_keeps_the_walk_before_the_first_touching_stance_and_touches_later():
    """`barrier` from the origin: the first plan puts legs into the barrier. The earliest-first repair only
    ever bars footholds of the first touching step and after it, so every foothold before it is the first
    plan's (the search is sequential), and the plan kept touches later than the first plan and than the
    default ``all``'s (measured with 60 rounds: the first touching stance at 27.3 s instead of 19.0 s)."""
    hm = course_height_map("barrier")
    params = _plain(PlannerParams(), leg_repair="earliest", leg_replans=EARLIEST_ROUNDS)
    once = make_plan(hm, (0.0, 0.0, 0.0), (1.2, 0.0), _plain(params, leg_replans=0))
    final = make_plan(hm, (0.0, 0.0, 0.0), (1.2, 0.0), params)
    other = make_plan(hm, (0.0, 0.0, 0.0), (1.2, 0.0), PlannerParams())
    before, after = stance_violations(once, hm, params.legs), stance_violations(final, hm, params.legs)
    first = min(before)
    for a, b in zip(once.steps[:first], final.steps[:first], strict=True):
        assert a.leg == b.leg
        np.testing.assert_array_equal(a.target, b.target)
    assert touch_times(final, after) > touch_times(once, before)
    assert touch_times(final, after) > touch_times(other, stance_violations(other, hm, params.legs))
