"""Every terrain course plans from (0, 0, 0) to its goal_x, and the plan is valid (paper Sec. IV).

Independent checks, with robot figures written here (littledog_model.md / URDF), not the
planner's: stance feet within the leg length of their hip-pitch joints at the sampled body
pose, and within ``height_reach_fraction`` of it where pinocchio places the hip-pitch joints of
a posture that reaches each foot (closed-form leg IK); joint targets inside the URDF limits
(whole-body IK of ``desired_state``); COG inside the support triangle with the design margin
during every single-leg swing; swing feet above
the perceived terrain by the clearance; body orientation consistent with its rates.
"""

import numpy as np
import pytest
from leg_util import pinocchio_extensions

from ldog_common.leg_ik import leg_chains, solve_leg
from ldog_common.terrain import course_height_map, load_course
from ldog_common.walk_plan import WalkPlan
from ldog_control.desired_state import whole_body_desired
from ldog_planner.cog_planner import CogParams
from ldog_planner.node_keys import planner_section
from ldog_planner.plan import PlannerParams, make_plan
from msg_defs import contract
from msg_defs.errors import PlanningError
from msg_defs.height_map import HeightMap
from msg_defs.resources import config_path, load_yaml

HIP_B = np.array([[0.101, 0.05985, 0.0], [-0.101, 0.05985, 0.0], [0.101, -0.05985, 0.0], [-0.101, -0.05985, 0.0]])
LEG = 0.0751 + np.hypot(0.0265, 0.0985)  # thigh + shank-to-foot (URDF)
R_FOOT = 0.0103
REACH_PERIOD = 0.02  # s
IK_PERIOD = 0.25  # s
EXTENSION_TOL = 1e-3  # m: the planner bounds the body height at samples 0.02 s apart
SAMPLES_PER_SWING = 40
MARGIN_TOL = 2e-3  # m: SI/SO are on the shifted diagonals; stretched swings may bulge by < 2 mm
CLEARANCE_TOL = 2e-3  # m: the planner's 5 mm profile vs the 1 cm map cells
END_COLUMN = 0.02  # m: no clearance asked this close (horizontally) to lift-off / touch-down
COURSES = ("flat", "steps", "gap", "slope", "barrier", "rocks", "round_rocks", "logs")
WIDE_GAP = 0.26  # m: wider than a static crawl with a 0.177 m leg can cross


def _params() -> PlannerParams:
    return PlannerParams.from_params(planner_section(dict(load_yaml(config_path("planner"))["ldog_planner"]
                                                          ["ros__parameters"])))


def _gap_widened(width: float) -> HeightMap:
    """The gap course's map with its gap widened to ``width`` (the far platform moved away)."""
    hm = course_height_map("gap")
    x = hm.x0 + hm.resolution * np.arange(hm.shape[0])
    h = hm.heights.copy()
    deep = np.flatnonzero(h[:, hm.shape[1] // 2] < -0.1)
    near = x[deep[0]]
    h[(x >= near) & (x < near + width - 1e-9), :] = h[deep[0], hm.shape[1] // 2]
    return HeightMap(hm.x0, hm.y0, hm.resolution, h)


_CACHE: dict = {}


def _planned(name: str) -> tuple[WalkPlan, HeightMap]:
    if name not in _CACHE:
        hm, goal_x = course_height_map(name), load_course(name).goal_x
        _CACHE[name] = (make_plan(hm, (0.0, 0.0, 0.0), (goal_x, 0.0), _params()), hm)
    return _CACHE[name]


def _rot(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _triangle_margin(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Signed distances (n,) of points p (n, 2) to the nearest edge of tri (3, 2); > 0 inside."""
    best = np.full(len(p), np.inf)
    for u, v, w in ((tri[0], tri[1], tri[2]), (tri[1], tri[2], tri[0]), (tri[2], tri[0], tri[1])):
        e = v - u
        n = np.array([-e[1], e[0]]) / np.hypot(*e)
        n = n if (w - u) @ n > 0 else -n
        best = np.minimum(best, (p - u) @ n)
    return best


def _worst_stance_extension(robot, plan: WalkPlan) -> float:
    """The largest hip-pitch-to-foot distance (m) of a stance leg along ``plan``, every REACH_PERIOD."""
    chains = leg_chains(robot)
    q = robot.q_nominal.copy()
    q[:7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    worst = 0.0
    for t in np.arange(0.0, plan.duration, REACH_PERIOD):
        s = plan.sample(t)
        p_B = (s.p_W_feet - s.p_W_body) @ _rot(s.quat_WB)
        for i in np.flatnonzero(s.stance):
            leg = robot.leg_q_slices[i]
            angles = solve_leg(chains[i], p_B[i].tolist(), robot.q_nominal[leg].tolist())
            assert angles is not None, (t, contract.LEGS[i], p_B[i])
            q[leg] = angles
        feet, extensions = pinocchio_extensions(robot, q)
        for i in np.flatnonzero(s.stance):
            np.testing.assert_allclose(feet[i], p_B[i], atol=1e-9)
            worst = max(worst, float(extensions[i]))
    return worst


@pytest.mark.parametrize("name", COURSES)
def test_course_plan_is_valid(name, robot):
    plan, hm = _planned(name)
    goal_x = load_course(name).goal_x
    end = plan.sample(plan.duration).p_W_body
    assert end[0] > goal_x - 0.1, end  # walked to the goal (stops within about a step of it)
    # reach: stance feet within the leg length of the hip-pitch joints at the sampled pose
    worst = 0.0
    for t in np.arange(0.0, plan.duration, REACH_PERIOD):
        s = plan.sample(t)
        hips = s.p_W_body + HIP_B @ _rot(s.quat_WB).T
        d = np.linalg.norm(s.p_W_feet - hips, axis=1)[s.stance]
        worst = max(worst, float(d.max()))
    assert worst <= LEG, (name, worst)
    # joint limits: the whole-body IK of desired_state reaches every target within the URDF limits
    data = robot.data()
    q = None
    for t in np.arange(0.0, plan.duration, IK_PERIOD):
        q_d, _, _ = whole_body_desired(robot, data, plan.sample(t), q)
        q = q_d[7:]
        assert np.all(q >= robot.lower_limit - 1e-9) and np.all(q <= robot.upper_limit + 1e-9)
    # extension: each stance leg's hip-pitch joint to foot distance within the planner's
    # height_reach_fraction of the leg, measured by pinocchio at a posture (closed-form leg IK,
    # base at identity) that puts the foot where the plan has it relative to the body
    worst_extension = _worst_stance_extension(robot, plan)
    assert worst_extension <= float(plan.params["height_reach_fraction"]) * LEG + EXTENSION_TOL, \
        (name, worst_extension / LEG)
    # static stability: the COG inside the support triangle with the design margin in every swing
    m = CogParams.from_params(plan.params).margin
    worst_margin = np.inf
    for step in plan.steps:
        i = contract.LEGS.index(step.leg)
        ts = np.linspace(step.t_liftoff, step.t_touchdown, SAMPLES_PER_SWING)
        tri = np.delete(plan.footholds_at(step.t_liftoff), i, axis=0)[:, :2]
        worst_margin = min(worst_margin, float(_triangle_margin(plan.cog.evaluate(ts)[:, :2], tri).min()))
    assert worst_margin >= m - MARGIN_TOL, (name, worst_margin)
    # swing clearance above the perceived terrain under the foot (away from lift-off / touch-down)
    clearance = float(plan.params["clearance"])
    for step in plan.steps:
        ts = np.linspace(step.t_liftoff, step.t_touchdown, 200)
        p = step.swing.evaluate(ts)
        away = ((np.linalg.norm(p[:, :2] - step.start[:2], axis=1) > END_COLUMN)
                & (np.linalg.norm(p[:, :2] - step.target[:2], axis=1) > END_COLUMN))
        ground = np.asarray(hm.height(p[:, 0], p[:, 1]))
        gap = p[away, 2] - R_FOOT - ground[away]
        assert gap.size == 0 or gap.min() >= clearance - CLEARANCE_TOL, (name, step.leg, step.t_liftoff, gap.min())
        assert np.all(p[:, 2] - R_FOOT >= ground - CLEARANCE_TOL)  # never inside the terrain


@pytest.mark.parametrize("name", ["steps", "rocks", "slope"])
def test_orientation_rates_are_consistent(name):
    """omega and alpha are the derivatives of the sampled attitude (finite differences)."""
    plan, _ = _planned(name)
    dt = 1e-5
    for t in np.linspace(1.0, plan.duration - 1.0, 25):
        a, b, c = plan.sample(t - dt), plan.sample(t), plan.sample(t + dt)
        Ra, Rb, Rc = _rot(a.quat_WB), _rot(b.quat_WB), _rot(c.quat_WB)
        W = (Rc - Ra) / (2 * dt) @ Rb.T  # skew(omega)
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], b.omega_W, atol=1e-6)
        np.testing.assert_allclose((c.omega_W - a.omega_W) / (2 * dt), b.alpha_W, atol=1e-4)
        np.testing.assert_allclose((c.p_W_body - a.p_W_body) / (2 * dt), b.v_W_body, atol=1e-6)
        np.testing.assert_allclose((c.v_W_body - a.v_W_body) / (2 * dt), b.a_W_body, atol=1e-4)
    knots = plan.attitude.knots[1:-1]
    for t in knots:  # C2: no jumps of alpha at the knots
        np.testing.assert_allclose(plan.sample(t - 1e-7).alpha_W, plan.sample(t + 1e-7).alpha_W, atol=1e-3)


def test_rocks_footholds_on_slabs_away_from_cracks():
    """Each foot sphere fits on one slab: the terrain is flat within the foot radius of the foothold."""
    plan, hm = _planned("rocks")
    ang = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    for step in plan.steps:
        x, y, z = step.target
        h = np.asarray(hm.height(x + R_FOOT * np.cos(ang), y + R_FOOT * np.sin(ang)))
        assert np.ptp(np.append(h, hm.height(x, y))) < 1e-6, (step.leg, step.target)
        assert z == pytest.approx(float(hm.height(x, y)) + R_FOOT)


def test_a_26cm_gap_is_infeasible_for_a_static_crawl():
    """A 26 cm gap (platform edges at 0.50 and 0.76): no statically stable crawl with a 0.177 m
    leg crosses it (front hip <= 0.48 + 0.101, target >= 0.78): a clear error, not a bad plan."""
    hm = _gap_widened(WIDE_GAP)
    with pytest.raises(PlanningError, match=r"no admissible foothold.*height difference: [1-9]"):
        make_plan(hm, (0.0, 0.0, 0.0), (load_course("gap").goal_x, 0.0), _params())


def test_vectorised_contacts_equal_the_per_time_queries():
    plan, _ = _planned("gap")
    ts = np.concatenate([np.linspace(-1.0, plan.duration + 1.0, 301), [s.t_liftoff for s in plan.steps],
                         [s.t_touchdown for s in plan.steps]])
    feet, stance = plan.contacts_at(ts)
    np.testing.assert_array_equal(feet, np.array([plan.footholds_at(t) for t in ts]))
    np.testing.assert_array_equal(stance, np.array([plan.stance_at(t) for t in ts]))
