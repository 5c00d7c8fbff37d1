"""Foothold search (method §4.1) on synthetic maps: reach, edges, cracks, gaps, errors."""

import numpy as np
import pinocchio as pin
import pytest
from leg_util import pinocchio_extensions

from ldog_common.leg_ik import leg_chains, solve_leg
from ldog_common.robot_model import load_robot
from ldog_planner.footholds import FootholdParams, plan_footholds, terrain_features
from ldog_planner.kinematics import leg_geometry
from ldog_planner.plan import start_feet
from msg_defs.errors import ConfigError, PlanningError
from msg_defs.height_map import HeightMap

RES = 0.01
X0, Y0 = -0.5, -0.4
NX, NY = 220, 80
PARAMS = FootholdParams()
# Independent robot figures (littledog_model.md): hip-pitch joints at (+-0.101, +-(0.03625+0.0236), 0),
# thigh 0.0751, shank-to-foot |(-0.0265, 0, -0.0985)|.
HIP = np.array([[0.101, 0.05985], [-0.101, 0.05985], [0.101, -0.05985], [-0.101, -0.05985]])
LEG = 0.0751 + np.hypot(0.0265, 0.0985)
FOOT_DROP = 0.1497  # body origin above foot centres in the nominal posture (robot.yaml)


def grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = X0 + RES * np.arange(NX)
    y = Y0 + RES * np.arange(NY)
    X, Y = np.meshgrid(x, y, indexing="ij")
    return X, Y, np.zeros((NX, NY))


def plan(h: np.ndarray, goal=(1.0, 0.0), params=PARAMS):
    hm = HeightMap(X0, Y0, RES, h)
    geo = leg_geometry()
    return plan_footholds(hm, start_feet(hm, (0.0, 0.0, 0.0), geo), goal, geo, params)


def test_flat_feet_reachable_through_each_stance():
    fp = plan(grid()[2])
    states = fp.states()
    assert fp.legs.size % 4 == 0 and fp.legs.size >= 4 * 10
    assert [int(i) for i in fp.legs[:4]] == [1, 0, 3, 2]  # LH, LF, RH, RF in contract indices
    n = fp.legs.size
    steps = np.linalg.norm(fp.targets[:, :2] - states[np.arange(n), fp.legs, :2], axis=1)
    np.testing.assert_allclose(steps[8:], PARAMS.step_length, atol=0.006)  # steady steps ~ L after 2 cycles
    # body reference: mean of the feet's offsets from their nominal positions; hip at every state
    for feet in states:
        body = np.mean(feet[:, :2] - np.array([[0.101, 0.05985], [-0.101, 0.05985], [0.101, -0.05985],
                                                [-0.101, -0.05985]]), axis=0)
        hips = np.column_stack([body + HIP, np.full(4, np.mean(feet[:, 2]) + FOOT_DROP)])
        assert np.all(np.linalg.norm(feet - hips, axis=1) <= LEG)
    assert fp.targets[-1, 0] > 0.85  # walked towards the goal at x = 1.0


def test_avoids_step_edge_and_crack():
    X, _, h = grid()
    h[X >= 0.40] = 0.03  # a 3 cm step up at x = 0.40 (level body: see report)
    crack = (X > 0.695) & (X < 0.715)  # a 2 cm crack, 3 cm deep, across the course
    h[crack] = 0.02
    fp = plan(h)
    x = fp.targets[:, 0]
    assert np.all(np.abs(x - 0.40) >= PARAMS.min_edge_distance - RES), x
    assert np.all(np.minimum(np.abs(x - 0.695), np.abs(x - 0.715)) >= PARAMS.min_edge_distance - RES), x
    on_top = x > 0.42
    np.testing.assert_allclose(fp.targets[on_top, 2], 0.03 + 0.0103, atol=1e-9)  # z = surface + foot radius


def test_steps_over_gap_and_adapts_step_length():
    X, _, h = grid()
    h[(X > 0.40) & (X < 0.47)] = -0.3  # a 7 cm wide, 30 cm deep gap
    fp = plan(h)
    x = fp.targets[:, 0]
    assert not np.any((x > 0.40 - PARAMS.min_edge_distance + RES) & (x < 0.47 + PARAMS.min_edge_distance - RES)), x
    states = fp.states()
    disp = fp.targets[:, 0] - states[np.arange(fp.legs.size), fp.legs, 0]
    crossing = (states[np.arange(fp.legs.size), fp.legs, 0] < 0.4) & (fp.targets[:, 0] > 0.47)
    assert np.any(crossing) and disp[crossing].max() > PARAMS.step_length + 0.01  # longer steps at the gap


def test_infeasible_requests_raise_with_where_and_why():
    X, _, h = grid()
    with pytest.raises(PlanningError, match=r"goal \(5\.000"):
        plan(h, goal=(5.0, 0.0))
    wide = h.copy()
    wide[(X > 0.4) & (X < 0.8)] = np.nan  # 40 cm unknown strip: nothing in reach
    with pytest.raises(PlanningError, match=r"no admissible foothold.*unknown"):
        plan(wide)
    hm = HeightMap(X0, Y0, RES, h)
    geo = leg_geometry()
    with pytest.raises(PlanningError, match="off the map"):
        start_feet(hm, (-0.45, 0.0, 0.0), geo)
    with pytest.raises(ConfigError, match="step_length"):
        FootholdParams(step_length=0.5)


def test_terrain_features_match_a_brute_force_window():
    """Patch height range and edge test against a per-cell loop (unknown cells and the map border count)."""
    rng = np.random.default_rng(3)
    h = rng.uniform(0.0, 0.03, (23, 17))
    h[5, 7] = np.nan
    feat = terrain_features(HeightMap(0.0, 0.0, RES, h), PARAMS)
    k = max(1, round(PARAMS.patch_radius / RES))
    pad = np.pad(h, k, constant_values=np.nan)
    brute = np.array([[np.ptp(pad[i:i + 2 * k + 1, j:j + 2 * k + 1]) for j in range(h.shape[1])]
                      for i in range(h.shape[0])])
    np.testing.assert_array_equal(np.isnan(feat.patch_range), np.isnan(brute))
    np.testing.assert_allclose(feat.patch_range[~np.isnan(brute)], brute[~np.isnan(brute)], atol=1e-15)
    assert np.isnan(brute[0, 0]) and np.isnan(brute[5, 7])  # border and unknown neighbourhoods stay unknown


def test_leg_extension_is_the_hip_pitch_to_foot_distance_at_any_hip_roll():
    robot, geo = load_robot(), leg_geometry()
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(100):
        q = robot.q_nominal.copy()
        q[7:] = rng.uniform(robot.lower_limit, robot.upper_limit)
        q[:3] = rng.uniform(-0.2, 0.2, 3)
        R = pin.rpy.rpyToMatrix(*rng.uniform(-0.4, 0.4, 3))
        q[3:7] = pin.Quaternion(R).coeffs()
        feet, extensions = pinocchio_extensions(robot, q)
        worst = max(worst, float(np.max(np.abs(geo.leg_extension(feet, q[:3], R) - extensions))))
    assert worst < 1e-12


def test_a_foot_no_hip_roll_places_is_out_of_reach():
    """A foot nearer its hip-roll joint than the pitch offset w (0.0236 m, littledog_model.md) cannot be
    placed; reach_violation counts it short by sqrt(w² - |d|²), w at the joint itself, and a reachable
    foot beside it by nothing."""
    geo = leg_geometry()
    w = 0.0236
    roll_lf = np.array([0.101, 0.03625, 0.0])  # lf hip-roll joint in the body frame (littledog_model.md)
    feet = geo.foot_B.copy()  # the nominal posture's feet
    for near in (0.0, 0.5 * w, 0.9 * w):
        feet[0] = roll_lf + np.array([0.0, 0.0, -near])
        viol = geo.reach_violation(feet, np.zeros(3), np.eye(3), 0.0, 1.0)
        assert viol[0] == pytest.approx(np.sqrt(w**2 - near**2), abs=1e-4)
        assert np.all(viol[1:] == 0.0)  # the other legs stand nominally
    assert np.isnan(geo.leg_extension(feet, np.zeros(3), np.eye(3))[0])


def test_the_highest_body_puts_a_stance_leg_at_its_reach_fraction():
    """height_bounds' z_hi, the body placed there and the leg solved by the closed-form IK: pinocchio
    measures that leg extended to exactly max_fraction of its length (a foot out to the side too)."""
    robot, geo = load_robot(), leg_geometry()
    chains = leg_chains(robot)
    fraction = 0.95
    for i, side in ((0, 0.0), (2, -0.04), (1, 0.04), (3, 0.0)):
        foot = geo.foot_B[i] + np.array([0.04, side, 0.0])
        R = pin.rpy.rpyToMatrix(0.05, -0.1, 0.1)
        stance = np.arange(4) == i
        feet = np.tile(foot, (4, 1))
        _, z_hi = geo.height_bounds(feet, stance, np.zeros(2), R, 0.0, fraction)
        body = np.array([0.0, 0.0, float(z_hi)])
        q = robot.q_nominal.copy()
        q[:3], q[3:7] = body, pin.Quaternion(R).coeffs()
        s = robot.leg_q_slices[i]
        angles = solve_leg(chains[i], (R.T @ (foot - body)).tolist(), q[s].tolist())
        assert angles is not None
        q[s] = angles
        np.testing.assert_allclose(pinocchio_extensions(robot, q)[1][i], fraction * LEG, atol=1e-9)
