"""Per-tick fast paths give the same numbers as the general code they shortcut."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_control.fastmath import cross3, inv3, mat3_vec
from ldog_control.task_space import TRUSTED_FIELDS, TaskTarget
from ldog_planner.kinematics import rotation_zyx
from ldog_planner.plan import make_plan
from ldog_sim.terrain import course_height_map
from ldog_tools.batch import default_planner_params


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


def test_inv3_and_mat3_vec_equal_numpy(rng):
    for _ in range(50):
        m, x = rng.normal(size=(3, 3)), rng.normal(size=3)
        inv, det = inv3(m.tolist())
        assert det == pytest.approx(np.linalg.det(m), abs=1e-13)
        np.testing.assert_allclose(inv, np.linalg.inv(m), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(mat3_vec(inv, x.tolist()), np.linalg.solve(m, x), rtol=1e-10, atol=1e-12)
    inv, det = inv3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])  # rank 2
    assert det == 0.0 and np.isnan(inv).all()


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
