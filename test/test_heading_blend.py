"""Heading blend: a plan's heading entered from the measured yaw, with exact rates (finite differences)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ldog_common.rotations import wrap_angle, yaw_of, yaw_quaternion
from ldog_common.task_space import TaskTarget
from ldog_control.heading_blend import HeadingBlend, turned

BLEND = 0.5
HEADING = 0.3
H = 1e-4
FD_TOL = 1e-6


def _plan_rotation(t: float) -> np.ndarray:
    """A plan-like attitude: constant heading, pitch and roll moving."""
    return pin.rpy.rpyToMatrix(0.2 * np.cos(3.0 * t), 0.1 * np.sin(2.0 * t), HEADING)


def _omega(rot, t: float) -> np.ndarray:
    return pin.log3(rot(t + H) @ rot(t - H).T) / (2 * H)


def _alpha(rot, t: float) -> np.ndarray:
    return (_omega(rot, t + H) - _omega(rot, t - H)) / (2 * H)


def _target(t: float) -> TaskTarget:
    z3, z43 = np.zeros(3), np.zeros((4, 3))
    quat = pin.Quaternion(_plan_rotation(t)).coeffs()  # (x, y, z, w)
    return TaskTarget(t, np.array([0.1, 0.0, 0.16]), z3, z3, quat, _omega(_plan_rotation, t),
                      _alpha(_plan_rotation, t), np.zeros((4, 3)), z43, z43, np.ones(4, dtype=bool))


def _rotation(target: TaskTarget) -> np.ndarray:
    x, y, z, w = target.quat_WB
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def test_yaw_helpers_agree_with_pinocchio():
    for yaw in (-3.0, -0.4, 0.0, 0.7, 3.1):
        x, y, z, w = yaw_quaternion(yaw)
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(0.0, 0.0, yaw), atol=1e-12)
        R2 = pin.rpy.rpyToMatrix(0.3, -0.2, yaw)
        assert yaw_of(pin.Quaternion(R2).coeffs()) == pytest.approx(pin.rpy.matrixToRpy(R2)[2], abs=1e-12)
    assert wrap_angle(3.5) == pytest.approx(3.5 - 2 * np.pi) and wrap_angle(-0.2) == pytest.approx(-0.2)


@pytest.mark.parametrize("delta", [0.04, -0.6])
def test_turned_rates_match_finite_differences_of_the_turned_rotation(delta):
    measured = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, HEADING + delta)).coeffs()
    blend = HeadingBlend(BLEND)
    blend.apply(_target(0.0), 0.0, measured)  # t0 = 0, delta0 = delta

    def rot(t: float) -> np.ndarray:
        return _rotation(blend.apply(_target(t), t, measured))

    for t in (0.05, 0.2, 0.31, 0.45):
        out = blend.apply(_target(t), t, measured)
        np.testing.assert_allclose(out.omega_W, _omega(rot, t), atol=FD_TOL)
        np.testing.assert_allclose(out.alpha_W, _alpha(rot, t), atol=1e3 * FD_TOL)  # second difference


def test_blend_starts_at_the_measured_yaw_and_ends_on_the_plan():
    delta = -0.05
    measured = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, HEADING + delta)).coeffs()
    blend = HeadingBlend(BLEND)
    t0 = 2.0
    first = blend.apply(_target(t0), t0, measured)
    assert yaw_of(first.quat_WB) == pytest.approx(yaw_of(_target(t0).quat_WB) + delta, abs=1e-12)
    # the fade starts at rest: the plan's angular velocity, turned with the body, no added yaw rate
    np.testing.assert_allclose(first.omega_W, pin.rpy.rpyToMatrix(0.0, 0.0, delta) @ _target(t0).omega_W,
                               atol=1e-12)
    half = blend.apply(_target(t0 + BLEND / 2), t0 + BLEND / 2, measured)
    assert yaw_of(half.quat_WB) - yaw_of(_target(t0 + BLEND / 2).quat_WB) == pytest.approx(delta / 2, abs=1e-9)
    end = _target(t0 + BLEND)
    assert blend.apply(end, t0 + BLEND, measured) is end
    # a new plan measures its offset again
    blend.reset()
    again = blend.apply(_target(5.0), 5.0, pin.Quaternion(_plan_rotation(5.0)).coeffs())
    assert again is not None and yaw_of(again.quat_WB) == pytest.approx(HEADING, abs=1e-12)


def test_turned_by_zero_is_the_target():
    t = _target(0.4)
    out = turned(t, 0.0, 0.0, 0.0)
    for name in ("quat_WB", "omega_W", "alpha_W", "p_W_body", "p_W_feet"):
        np.testing.assert_allclose(getattr(out, name), getattr(t, name), atol=1e-15)


@pytest.mark.parametrize("blend_time", [BLEND, 0.0])
def test_a_yawed_robot_enters_the_plan_heading_without_a_step(blend_time):
    """In the closed loop (PyBullet): the first desired posture faces where the robot stands; after the
    blend the body faces the plan. With blending off the first target is the plan's heading at once."""
    from ldog_control.control_law import ControllerConfig
    from ldog_control.controller import WholeBodyController
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.batch import default_controller_params, initial_plan

    start_yaw, seconds = 0.05, 0.8  # the blend and then some, before the first lift-off
    with LittleDogSim(SimConfig(start_yaw=start_yaw)) as sim:
        ticks = round(seconds / sim.config.control_period)
        s = sim.reset()
        plan = initial_plan(sim, s.q, (0.6, 0.0), sim.robot)
        params = default_controller_params() | {"variant": "LG-F/ID", "heading_blend_time": blend_time}
        ctrl = WholeBodyController(sim.robot, ControllerConfig.from_params(params))
        ctrl.set_plan(plan, s.t + 0.5)
        yaws = []
        for _ in range(ticks):
            out = ctrl.step(s.t, s.q, s.v, s.foot_forces)
            yaws.append((yaw_of(out.q_d[3:7]), yaw_of(s.truth_q[3:7])))
            s = sim.step(out.command)
            assert not s.fallen
    desired, measured = np.array(yaws).T
    plan_yaw = plan.heading
    assert abs(start_yaw - plan_yaw) > 0.04
    if blend_time:
        assert desired[0] == pytest.approx(start_yaw, abs=1e-9)
        period = ctrl.config.control_period
        assert np.abs(np.diff(desired)).max() < 2.0 * abs(start_yaw - plan_yaw) * period / blend_time
        assert desired[-1] == pytest.approx(plan_yaw, abs=1e-9)
        assert measured[-1] == pytest.approx(plan_yaw, abs=0.01)
    else:
        assert desired[0] == pytest.approx(plan_yaw, abs=1e-9)
