"""Per-tick fast paths give the same numbers as the general code they shortcut."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.fastmath import cross3, rotation_rows, transpose_times, unit_quaternion
from ldog_common.rotations import rotation_zyx
from ldog_common.task_space import TRUSTED_FIELDS, TaskTarget
from ldog_common.terrain import course_height_map
from ldog_planner.plan import make_plan
from ldog_tools.bringup.batch import default_planner_params


@pytest.fixture(scope="module")
def steps_plan():
    return make_plan(course_height_map("steps"), (0.0, 0.0, 0.0), (1.0, 0.0), default_planner_params())


def test_evaluate3_equals_evaluate_inside_and_outside_the_span(steps_plan):
    polys = [steps_plan.cog, steps_plan.attitude, *(s.swing for s in steps_plan.steps[:8])]
    for poly in polys:
        for t in np.linspace(poly.start - 0.2, poly.end + 0.2, 101):
            p, v, a = poly.evaluate3(float(t))
            np.testing.assert_allclose(p, poly.evaluate(t), atol=1e-12)
            np.testing.assert_allclose(v, poly.evaluate(t, 1), atol=1e-10)
            np.testing.assert_allclose(a, poly.evaluate(t, 2), atol=1e-8)


def test_cross3_equals_numpy_cross(rng):
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-15)


def test_float_rotation_helpers_equal_numpy_and_pinocchio(rng):
    import pinocchio as pin

    for _ in range(50):
        quat = rng.normal(size=4) * rng.uniform(0.5, 2.0)  # not unit: unit_quaternion normalises
        R = np.array(rotation_rows(*unit_quaternion(quat)))
        x, y, z, w = quat / np.linalg.norm(quat)
        np.testing.assert_allclose(R, pin.Quaternion(w, x, y, z).toRotationMatrix(), atol=1e-15)
        v = rng.normal(size=3)
        np.testing.assert_allclose(transpose_times(R.tolist(), v.tolist()), R.T @ v, atol=1e-15)


def test_leg_jacobian_lu_solves_and_gives_each_legs_determinant(rng):
    import pinocchio as pin

    from ldog_common.robot_model import load_robot
    from ldog_control.desired_state import leg_jacobian_lu

    robot = load_robot()
    data = robot.data()
    for _ in range(20):
        q = robot.q_nominal.copy()
        q[7:] = rng.uniform(robot.lower_limit, robot.upper_limit)
        pin.computeJointJacobians(robot.model, data, q)
        J = np.vstack([pin.getFrameJacobian(robot.model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3, 6:]
                       for f in robot.foot_frames])
        lu, dets = leg_jacobian_lu(J)
        expected = [abs(np.linalg.det(J[3 * i:3 * i + 3, s.start - 6:s.stop - 6]))
                    for i, s in enumerate(robot.leg_v_slices)]
        np.testing.assert_allclose(dets, expected, rtol=1e-10, atol=1e-15)
        b = rng.normal(size=12)
        np.testing.assert_allclose(J @ lu.solve(b), b, atol=1e-9)
    # a stretched leg (foot on the line through the hip pitch and knee axes): det J_f vanishes
    from ldog_common.leg_ik import leg_chains

    g = leg_chains(robot)[0]
    q = robot.q_nominal.copy()
    q[robot.leg_q_slices[0].start + 2] = np.arctan2(-g.b_x, g.b_z)  # R_y(θ3) (b_x, b_z) has no x part
    pin.computeJointJacobians(robot.model, data, q)
    J = np.vstack([pin.getFrameJacobian(robot.model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3, 6:]
                   for f in robot.foot_frames])
    _, dets = leg_jacobian_lu(J)
    assert dets[0] < 1e-9 * min(dets[1:])


def test_scalar_rotation_zyx_equals_the_vectorised_one(rng):
    for yaw, pitch, roll in rng.uniform(-np.pi, np.pi, (200, 3)):
        scalar = rotation_zyx(float(yaw), float(pitch), float(roll))
        vectorised = rotation_zyx(np.array([yaw]), np.array([pitch]), np.array([roll]))[0]
        np.testing.assert_array_equal(scalar, vectorised)
        np.testing.assert_allclose(scalar @ scalar.T, np.eye(3), atol=1e-15)


def test_swing_at_equals_a_search_of_all_steps(steps_plan):
    from msg_defs import contract

    for t in np.linspace(-0.5, steps_plan.duration + 0.5, 997):
        for i, leg in enumerate(contract.LEGS):
            brute = [s for s in steps_plan.steps if s.leg == leg and s.t_liftoff <= t < s.t_touchdown]
            assert steps_plan.swing_at(i, float(t)) is (brute[0] if brute else None)
            assert (steps_plan.swing_at(i, float(t)) is None) == bool(steps_plan.stance_at(float(t))[i])


def test_plan_samples_would_pass_validation(steps_plan):
    """sample() builds TaskTargets unchecked; the checked constructor must accept the same values."""
    for t in np.linspace(0.0, steps_plan.duration, 200):
        fast = steps_plan.sample(t)
        checked = TaskTarget(*(getattr(fast, name) for name in TRUSTED_FIELDS))
        for name in TRUSTED_FIELDS[1:]:
            np.testing.assert_allclose(np.asarray(getattr(checked, name), dtype=float),
                                       np.asarray(getattr(fast, name), dtype=float), atol=1e-12)


def test_initial_plan_cache_returns_the_plan_make_plan_makes():
    from ldog_common.robot_model import foot_positions, load_robot
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.batch import initial_plan

    robot = load_robot()
    with LittleDogSim(SimConfig(start_x=0.013), robot) as sim:
        q = sim.reset().q
        first = initial_plan(sim, q, (0.4, 0.0), robot)
        assert initial_plan(sim, q, (0.4, 0.0), robot) is first
        other = initial_plan(sim, q, (0.5, 0.0), robot)
        assert other is not first and other.cog.end > first.cog.end
        fresh = make_plan(sim.perceived_height_map(), foot_positions(robot, robot.data(), q), (0.4, 0.0),
                          default_planner_params())
    assert fresh.to_json() == first.to_json()


def test_one_noise_draw_per_tick_equals_one_normal_draw_per_channel():
    from ldog_sim.physics import NOISE_CHANNELS, LittleDogSim
    from ldog_sim.sim_config import SimConfig

    sigmas = {name: 0.001 * (i + 1) for i, (name, _) in enumerate(NOISE_CHANNELS)}
    sigmas["accel"] = 0.0  # a channel that is off draws nothing
    config = SimConfig(seed=11, **{f"noise_{name}": s for name, s in sigmas.items()})
    with LittleDogSim(config) as sim:
        rng = np.random.default_rng(config.seed)
        for _ in range(3):
            noise = sim._noise()
            for name, size in NOISE_CHANNELS:
                if sigmas[name]:
                    np.testing.assert_array_equal(noise[name], rng.normal(0.0, sigmas[name], size))
            assert set(noise) == {name for name in sigmas if sigmas[name]}


def test_times_equals_numpy(rng):
    from ldog_common.fastmath import times

    for _ in range(50):
        R = np.array(rotation_rows(*unit_quaternion(rng.normal(size=4))))
        v = rng.normal(size=3)
        np.testing.assert_allclose(times(R.tolist(), v.tolist()), R @ v, atol=1e-15)


TILT_EPS = np.finfo(float).eps
NEAR_ENDS = (0.0, 1e-9, 1e-6, 1e-3, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi)


def test_tilt_angle_is_the_angle_a_rotation_about_a_horizontal_axis_tilts_the_body(rng):
    """Reference: a body turned by θ about any horizontal axis, with any yaw before and after, has its z axis
    θ from W's (the yaws turn about z and leave that angle alone). The rotations are pinocchio's; the
    controller's path (rotation_rows of the quaternion) is checked too."""
    import pinocchio as pin

    from ldog_common.fastmath import tilt_angle

    def yaw(angle: float) -> np.ndarray:
        return pin.AngleAxis(angle, np.array([0.0, 0.0, 1.0])).toRotationMatrix()

    angles = [*rng.uniform(0.01, np.pi - 0.01, 200), *NEAR_ENDS]
    for theta in angles:
        heading = rng.uniform(-np.pi, np.pi)
        axis = np.array([np.cos(heading), np.sin(heading), 0.0])
        R = yaw(rng.uniform(-np.pi, np.pi)) @ pin.AngleAxis(theta, axis).toRotationMatrix() @ yaw(
            rng.uniform(-np.pi, np.pi))
        quat = pin.Quaternion(R)
        # R[2, 2] = cos θ carries a few ulp of rounding; acos turns an error δ into δ / sin θ, and at most
        # sqrt(2 δ) at θ = 0 or π
        delta = 8 * TILT_EPS
        tol = max(1e-14, min(delta / max(np.sin(theta), 1e-300), np.sqrt(2 * delta)))
        assert tilt_angle(R[2, 2]) == pytest.approx(theta, abs=tol), theta
        fast = rotation_rows(*unit_quaternion([quat.x, quat.y, quat.z, quat.w]))
        assert tilt_angle(fast[2][2]) == pytest.approx(theta, abs=tol), theta
    # rounding past ±1 (|R[2, 2]| a hair above 1) is clamped, not a math domain error
    assert tilt_angle(1.0 + 1e-12) == 0.0 and tilt_angle(-1.0 - 1e-12) == pytest.approx(np.pi)
