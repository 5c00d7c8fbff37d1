"""The closed-form leg IK against pinocchio's forward kinematics."""

from __future__ import annotations

import numpy as np

from ldog_common.leg_ik import LegIK, foot_positions_B

N_CONFIGS = 300


def test_closed_form_ik_inverts_pinocchio_fk(robot, rng):
    ik = LegIK(robot)
    data = robot.data()
    lo, hi = robot.lower_limit, robot.upper_limit
    for _ in range(N_CONFIGS):
        # random configurations near the walking range (the full range folds legs through the body)
        q = np.clip(robot.q_nominal[7:] + rng.uniform(-0.5, 0.5, 12), lo, hi)
        feet = foot_positions_B(robot, data, q)
        sol, bad = ik.solve(feet, q)
        assert bad == -1
        np.testing.assert_allclose(foot_positions_B(robot, data, sol), feet, atol=1e-10)
        np.testing.assert_allclose(sol, q, atol=1e-8)  # the branch nearest the guess is the original


def test_unreachable_target_names_the_leg(robot):
    ik = LegIK(robot)
    feet = foot_positions_B(robot, robot.data(), robot.q_nominal[7:])
    feet[2, 2] -= 0.5  # rf foot half a metre below its hip
    sol, bad = ik.solve(feet)
    assert sol is None and bad == 2
