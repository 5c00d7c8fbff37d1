"""Whole-body desired state: IK accuracy, stance consistency, finite-difference derivatives."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ldog_common.task_space import TaskTarget
from ldog_control.control_law import ControllerConfig
from ldog_control.desired_state import (
    RATE_DAMPING_MAX,
    RATE_DAMPING_SIGMA,
    UnreachableTargetError,
    damped_leg_inverses,
    whole_body_desired,
)
from msg_defs.errors import ConfigError, MessageError

IK_MATCH_TOL = 1e-6
STANCE_ACC_TOL = 1e-8
FD_STEP = 1e-4
FD_TOL = 1e-6
SAMPLE_TIMES = (0.0, 0.13, 0.41, 0.77)

# A smooth synthetic walk-like target: body sways and bobs, rolls/pitches/yaws a little;
# feet 0, 1, 3 planted, foot 2 (rf) draws a smooth loop.
AMP_BODY = np.array([0.02, 0.015, 0.01])
FREQ_BODY = np.array([1.3, 1.7, 2.1])
AMP_ANG = np.array([0.08, 0.06, 0.1])
FREQ_ANG = np.array([1.1, 1.9, 0.7])
AMP_SWING = np.array([0.02, 0.01, 0.025])
FREQ_SWING = 2.3


def _feet_nominal(robot):
    data = robot.data()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    return np.array([data.oMf[f].translation for f in robot.foot_frames]), robot.q_nominal[:3].copy()


def _rpy_quat(rpy):
    R = pin.rpy.rpyToMatrix(*rpy)
    return R, pin.Quaternion(R).coeffs()  # (x, y, z, w)


def _angular(rpy, rpy_dot, rpy_ddot, h=1e-5):
    """ω_W and α_W of the RPY trajectory by differentiating R(t) (independent of the code)."""
    def omega(r, rd):
        R0 = pin.rpy.rpyToMatrix(*(r - h * rd))
        R1 = pin.rpy.rpyToMatrix(*(r + h * rd))
        return pin.log3(R1 @ R0.T) / (2 * h)
    w = omega(rpy, rpy_dot)
    # α = d/dt ω along the trajectory: ω(t) depends on rpy(t), rpy_dot(t)
    w1 = omega(rpy + h * rpy_dot, rpy_dot + h * rpy_ddot)
    w0 = omega(rpy - h * rpy_dot, rpy_dot - h * rpy_ddot)
    return w, (w1 - w0) / (2 * h)


def _target(robot, t: float) -> TaskTarget:
    feet0, body0 = _feet_nominal(robot)
    s, c = np.sin(FREQ_BODY * t), np.cos(FREQ_BODY * t)
    p = body0 + AMP_BODY * s
    v = AMP_BODY * FREQ_BODY * c
    a = -AMP_BODY * FREQ_BODY**2 * s
    sa, ca = np.sin(FREQ_ANG * t), np.cos(FREQ_ANG * t)
    rpy = AMP_ANG * sa
    rpy_dot = AMP_ANG * FREQ_ANG * ca
    rpy_ddot = -AMP_ANG * FREQ_ANG**2 * sa
    _, quat = _rpy_quat(rpy)
    omega, alpha = _angular(rpy, rpy_dot, rpy_ddot)
    feet = feet0.copy()
    vf = np.zeros((4, 3))
    af = np.zeros((4, 3))
    ph = FREQ_SWING * t
    feet[2] += AMP_SWING * np.array([np.sin(ph), np.sin(2 * ph), 1 - np.cos(ph)])
    vf[2] = AMP_SWING * FREQ_SWING * np.array([np.cos(ph), 2 * np.cos(2 * ph), np.sin(ph)])
    af[2] = AMP_SWING * FREQ_SWING**2 * np.array([-np.sin(ph), -4 * np.sin(2 * ph), np.cos(ph)])
    return TaskTarget(t, p, v, a, quat, omega, alpha, feet, vf, af, np.array([True, True, False, True]))


def test_ik_feet_match_targets(robot):
    data = robot.data()
    for t in SAMPLE_TIMES:
        target = _target(robot, t)
        q_d, _, _ = whole_body_desired(robot, data, target)
        check = robot.data()
        pin.framesForwardKinematics(robot.model, check, q_d)
        feet = np.array([check.oMf[f].translation for f in robot.foot_frames])
        np.testing.assert_allclose(feet, target.p_W_feet, atol=IK_MATCH_TOL)
        assert np.all(q_d[7:] >= robot.lower_limit) and np.all(q_d[7:] <= robot.upper_limit)
        np.testing.assert_allclose(q_d[:7], np.r_[target.p_W_body, target.quat_WB])


def test_stance_feet_do_not_accelerate(robot):
    """J_c a_d + J̇_c v_d = 0 for planted feet: pinocchio's classical foot acceleration."""
    data = robot.data()
    for t in SAMPLE_TIMES:
        target = _target(robot, t)
        q_d, v_d, a_d = whole_body_desired(robot, data, target)
        check = robot.data()
        pin.forwardKinematics(robot.model, check, q_d, v_d, a_d)
        pin.updateFramePlacements(robot.model, check)
        for i, f in enumerate(robot.foot_frames):
            vel = pin.getFrameVelocity(robot.model, check, f, pin.LOCAL_WORLD_ALIGNED).linear
            acc = pin.getFrameClassicalAcceleration(robot.model, check, f, pin.LOCAL_WORLD_ALIGNED).linear
            np.testing.assert_allclose(vel, target.v_W_feet[i], atol=STANCE_ACC_TOL)
            np.testing.assert_allclose(acc, target.a_W_feet[i], atol=STANCE_ACC_TOL)
            if target.stance[i]:
                assert np.abs(acc).max() < STANCE_ACC_TOL


def test_derivatives_match_finite_differences(robot):
    data = robot.data()
    model = robot.model
    for t in SAMPLE_TIMES:
        q0, v0, _ = whole_body_desired(robot, data, _target(robot, t - FD_STEP))
        q1, v1, _ = whole_body_desired(robot, data, _target(robot, t + FD_STEP))
        _, v, a = whole_body_desired(robot, data, _target(robot, t))
        np.testing.assert_allclose(pin.difference(model, q0, q1) / (2 * FD_STEP), v, atol=FD_TOL)
        np.testing.assert_allclose((v1 - v0) / (2 * FD_STEP), a, atol=FD_TOL * 10)


def test_base_velocity_is_expressed_in_the_body_frame(robot):
    """A pure yawed body with world-x velocity: pinocchio's v is (Rᵀ v_W, Rᵀ ω_W)."""
    feet0, body0 = _feet_nominal(robot)
    yaw = 0.7
    R, quat = _rpy_quat([0.0, 0.0, yaw])
    feet = (feet0 - body0) @ R.T + body0
    vW = np.array([0.1, 0.0, 0.0])
    wW = np.array([0.0, 0.0, 0.2])
    target = TaskTarget(0.0, body0, vW, np.zeros(3), quat, wW, np.zeros(3), feet, np.zeros((4, 3)),
                        np.zeros((4, 3)), np.ones(4, dtype=bool))
    _, v_d, a_d = whole_body_desired(robot, robot.data(), target)
    np.testing.assert_allclose(v_d[:3], [0.1 * np.cos(yaw), -0.1 * np.sin(yaw), 0.0], atol=1e-12)
    np.testing.assert_allclose(v_d[3:6], wW, atol=1e-12)
    # constant world velocity seen from a turning frame: d/dt (Rᵀ v_W) = −ω_B × v_B
    np.testing.assert_allclose(a_d[:3], -np.cross(v_d[3:6], v_d[:3]), atol=1e-12)


REACH_SAMPLES = 20000
"""Random joint configurations of one leg, within its limits, that the nearest posture is compared with."""
REACH_TOLERANCE = 1e-3


def test_unreachable_target_raises_without_nearest_reach(robot):
    feet0, body0 = _feet_nominal(robot)
    feet = feet0.copy()
    feet[0, 2] -= 0.3  # far below the reach of a 0.17 m leg
    target = TaskTarget.standing(body0, feet)
    with pytest.raises(UnreachableTargetError, match="lf_foot") as info:
        whole_body_desired(robot, robot.data(), target, nearest=False)
    assert isinstance(info.value, MessageError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("drop", [0.06, 0.3])
def test_a_target_out_of_reach_gives_the_nearest_posture(robot, rng, drop):
    """With ``nearest`` (the controller's ``nearest_reach``) the leg reaches as close to a target out of
    reach as any of many random configurations within its joint limits does (forward kinematics by
    pinocchio), and the other legs reach theirs exactly."""
    feet0, body0 = _feet_nominal(robot)
    feet = feet0.copy()
    feet[0, 2] -= drop  # below lf's reach
    target = TaskTarget.standing(body0, feet)
    q_d, v_d, a_d = whole_body_desired(robot, robot.data(), target)
    assert np.isfinite(v_d).all() and np.isfinite(a_d).all()
    data, model = robot.data(), robot.model
    p_B_target = feet - body0  # body at identity orientation
    pin.framesForwardKinematics(model, data, np.concatenate((np.zeros(6), [1.0], q_d[7:])))
    got = [data.oMf[f].translation.copy() for f in robot.foot_frames]
    miss = float(np.linalg.norm(got[0] - p_B_target[0]))
    for leg in range(1, 4):
        np.testing.assert_allclose(got[leg], p_B_target[leg], atol=1e-8)
    lf = robot.leg_v_slices[0]
    lo, hi = robot.lower_limit[lf.start - 6:lf.stop - 6], robot.upper_limit[lf.start - 6:lf.stop - 6]
    q = np.concatenate((np.zeros(6), [1.0], robot.q_nominal[7:]))
    best = np.inf
    for sample in rng.uniform(lo, hi, size=(REACH_SAMPLES, 3)):
        q[7 + lf.start - 6:7 + lf.stop - 6] = sample
        pin.framesForwardKinematics(model, data, q)
        best = min(best, float(np.linalg.norm(data.oMf[robot.foot_frames[0]].translation - p_B_target[0])))
    assert miss > 0.005  # out of reach: no configuration gets there
    assert miss <= best + REACH_TOLERANCE, (miss, best)


def test_nearest_reach_is_a_validated_switch():
    assert ControllerConfig().nearest_reach is True
    assert ControllerConfig.from_params({"nearest_reach": False}).nearest_reach is False
    with pytest.raises(ConfigError, match="nearest_reach"):
        ControllerConfig.from_params({"nearest_reach": 1})


def _leg_sigma(robot, q_d, leg: int) -> float:
    """Smallest singular value of ``leg``'s foot Jacobian (3 x 3 joint block) at q_d, by pinocchio."""
    data = robot.data()
    pin.computeJointJacobians(robot.model, data, q_d)
    J = pin.getFrameJacobian(robot.model, data, robot.foot_frames[leg], pin.LOCAL_WORLD_ALIGNED)[:3]
    return float(np.linalg.svd(J[:, robot.leg_v_slices[leg]], compute_uv=False)[-1])


def test_damped_leg_inverse_is_the_regularised_pseudo_inverse(rng):
    """Against the SVD form V diag(σ / (σ² + λ²)) Uᵀ: a leg below σ₀ gets it with λ² = (1 − (σ/σ₀)²) λ_max²,
    a leg above σ₀ none (the exact solve)."""
    blocks = [rng.normal(size=(3, 3)) * 0.05 for _ in range(4)]
    U, s, Vt = np.linalg.svd(blocks[1])
    blocks[1] = U @ np.diag([s[0], s[1], 0.3 * RATE_DAMPING_SIGMA]) @ Vt  # leg 1 nearly singular
    for i in (0, 2, 3):
        U, s, Vt = np.linalg.svd(blocks[i])
        blocks[i] = U @ np.diag(np.maximum(s, 3 * RATE_DAMPING_SIGMA)) @ Vt
    J = np.zeros((12, 12))
    for i, b in enumerate(blocks):
        J[3 * i:3 * i + 3, 3 * i:3 * i + 3] = b
    dets = [abs(float(np.linalg.det(b))) for b in blocks]
    damped = damped_leg_inverses(J, dets)
    assert set(damped) == {1}
    assert set(damped_leg_inverses(J, [np.inf] * 4)) == set()  # |det J_f| past the screen: no SVD, exact
    U, s, Vt = np.linalg.svd(blocks[1])
    lam2 = (1.0 - (s[-1] / RATE_DAMPING_SIGMA) ** 2) * RATE_DAMPING_MAX**2
    np.testing.assert_allclose(damped[1], Vt.T @ np.diag(s / (s**2 + lam2)) @ U.T, rtol=1e-10, atol=1e-12)


def _stretched_lf(robot) -> tuple[TaskTarget, float]:
    """A standing target whose body moves forwards and up (also along lf's straightening leg, its singular
    direction) over lf's foot, lowered until lf's leg is below half the damping threshold; and that σ."""
    feet0, body0 = _feet_nominal(robot)
    v_body = np.array([0.05, 0.0, 0.02])
    data = robot.data()
    for drop in np.arange(0.0, 0.1, 0.0005):
        feet = feet0.copy()
        feet[0, 2] -= drop
        target = TaskTarget(0.0, body0, v_body, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3),
                            np.zeros(3), feet, np.zeros((4, 3)), np.zeros((4, 3)), np.ones(4, dtype=bool))
        sigma = _leg_sigma(robot, whole_body_desired(robot, data, target)[0], 0)
        if sigma < 0.5 * RATE_DAMPING_SIGMA:
            return target, sigma
    pytest.fail("no foot height within lf's reach puts its leg below the damping threshold")


def test_a_nearly_stretched_leg_gets_bounded_damped_rates(robot):
    """A stance body moving (forwards and up) over a foot held where its leg is almost straight: that leg's
    joint rates are the damped least-squares solution of its foot's rate (lstsq of [J_f; λ I] q̇ = [ẋ; 0] at
    q_d), within |ẋ| / (2 λ) and a tenth of the exact solve's; the other legs keep the exact rates."""
    target, sigma = _stretched_lf(robot)
    q_d, v_d, _ = whole_body_desired(robot, robot.data(), target)
    check = robot.data()
    pin.computeJointJacobians(robot.model, check, q_d)
    lam = np.sqrt(1.0 - (sigma / RATE_DAMPING_SIGMA) ** 2) * RATE_DAMPING_MAX
    for leg, s in enumerate(robot.leg_v_slices):
        J = pin.getFrameJacobian(robot.model, check, robot.foot_frames[leg], pin.LOCAL_WORLD_ALIGNED)[:3]
        x_dot = -J[:, :6] @ v_d[:6]  # the foot held still: the leg's joints undo the base's motion
        if leg == 0:
            A = np.vstack([J[:, s], lam * np.eye(3)])
            expect = np.linalg.lstsq(A, np.r_[x_dot, np.zeros(3)], rcond=None)[0]
            np.testing.assert_allclose(v_d[s], expect, rtol=1e-8, atol=1e-10)
            assert np.linalg.norm(v_d[s]) <= np.linalg.norm(x_dot) / (2 * lam) + 1e-12
            exact = np.linalg.solve(J[:, s], x_dot)
            assert np.linalg.norm(exact) > 10 * np.linalg.norm(v_d[s])  # what the damping took away
        else:
            np.testing.assert_allclose(J[:, s] @ v_d[s], x_dot, atol=STANCE_ACC_TOL)


def test_the_damping_switched_off_gives_the_exact_rates(robot):
    """``damped=False`` (the controller's ``damped_rates: false``): the stretched leg's rates realise its foot's
    rate exactly, and the setting is a validated bool of the controller's parameters."""
    target, _ = _stretched_lf(robot)
    q_d, v_d, _ = whole_body_desired(robot, robot.data(), target, damped=False)
    check = robot.data()
    pin.computeJointJacobians(robot.model, check, q_d)
    J = pin.getFrameJacobian(robot.model, check, robot.foot_frames[0], pin.LOCAL_WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(J @ v_d, np.zeros(3), atol=STANCE_ACC_TOL)
    assert ControllerConfig.from_params({"damped_rates": False}).damped_rates is False
    assert ControllerConfig().damped_rates is True
    with pytest.raises(ConfigError, match="damped_rates"):
        ControllerConfig.from_params({"damped_rates": "yes"})
