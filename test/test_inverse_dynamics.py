"""Floating-base ID (eqs. 3, 4, 7) against pinocchio's own constrained forward dynamics."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

from ldog_control.inverse_dynamics import (
    BASE_SIGMA_MIN,
    FORCE_DISTRIBUTIONS,
    ID_METHODS,
    TANGENTIAL_TORQUE_WEIGHT,
    FloatingBaseID,
    degraded_solve,
    reference_qr,
    stance_rows,
)

N_CONFIGS = 25
CONFIG_SPREAD = 0.3
ACC_TOL = 1e-8
FORCE_TOL = 1e-8
WEIGHT_RTOL = 1e-9
FD_STEP = 1e-6
FD_TOL = 1e-7
GRAVITY = 9.81
STANCE_SETS = [np.array(s, dtype=bool) for s in itertools.product([False, True], repeat=4) if sum(s) >= 3]
DEGRADED_SETS = [np.array(s, dtype=bool) for s in itertools.product([False, True], repeat=4) if sum(s) < 3]


def _constraints(robot, stance):
    models = pin.StdVec_RigidConstraintModel()
    datas = pin.StdVec_RigidConstraintData()
    for fid, on in zip(robot.foot_frames, stance, strict=True):
        if on:
            frame = robot.model.frames[fid]
            cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, robot.model, frame.parentJoint,
                                          frame.placement, pin.LOCAL_WORLD_ALIGNED)
            models.append(cm)
            datas.append(cm.createData())
    return models, datas


def _forward(robot, q, v, tau12, stance):
    """pinocchio.constraintDynamics with rigid 3D point contacts at the stance feet."""
    model = robot.model
    data = model.createData()
    models, datas = _constraints(robot, stance)
    pin.initConstraintDynamics(model, data, models, datas)
    a = pin.constraintDynamics(model, data, q, v, np.r_[np.zeros(6), tau12], models, datas)
    return a.copy(), np.array(data.lambda_c).reshape(-1, 3)


def _foot_acc(robot, q, v, a):
    """Classical foot accelerations J a + J̇ v (4, 3), W axes, from pinocchio."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, v, a)
    return np.array([pin.getFrameClassicalAcceleration(robot.model, data, f, pin.LOCAL_WORLD_ALIGNED).linear
                     for f in robot.foot_frames])


def _jacobian_fd(robot, q):
    """(12, 18) foot position Jacobian by central differences along pin.integrate."""
    model = robot.model
    data = model.createData()

    def feet(qq):
        pin.framesForwardKinematics(model, data, qq)
        return np.concatenate([data.oMf[f].translation for f in robot.foot_frames])

    J = np.zeros((12, model.nv))
    for j in range(model.nv):
        dv = np.zeros(model.nv)
        dv[j] = FD_STEP
        J[:, j] = (feet(pin.integrate(model, q, dv)) - feet(pin.integrate(model, q, -dv))) / (2 * FD_STEP)
    return J


def _random_states(robot, rng, n=N_CONFIGS):
    for _ in range(n):
        q = pin.integrate(robot.model, robot.q_nominal, CONFIG_SPREAD * rng.standard_normal(robot.model.nv))
        yield q, rng.standard_normal(robot.model.nv), rng.standard_normal(robot.model.nv)


def _stance_cases(robot, rng, ident, n):
    """(q, v, a_des, stance, J_c, b = M a_des + h) for random states and every 3/4-foot stance set."""
    data = robot.model.createData()
    for q, v, a_des in _random_states(robot, rng, n):
        J = ident.foot_jacobians(q).copy()
        b = pin.rnea(robot.model, data, q, v, a_des)
        for stance in STANCE_SETS:
            yield q, v, a_des, stance, J[stance_rows(stance)], b


def _project(robot, q, v, a, stance, J):
    """a_des made constraint-consistent: a − J_c⁺ (J_c a + J̇_c v)."""
    rows = stance_rows(stance)
    resid = _foot_acc(robot, q, v, a).reshape(-1)[rows]
    return a - np.linalg.pinv(J[rows]) @ resid


def test_foot_jacobians_match_finite_differences(robot, rng):
    ident = FloatingBaseID(robot)
    for q, _, _ in _random_states(robot, rng, 5):
        J = ident.foot_jacobians(q)
        np.testing.assert_allclose(J, _jacobian_fd(robot, q), atol=FD_TOL)
        for i in range(4):  # eq. (9) relies on the joint part being block diagonal
            others = np.delete(J[3 * i:3 * i + 3, 6:].reshape(3, 4, 3), i, axis=1)
            assert not others.any()


@pytest.mark.parametrize("distribution", FORCE_DISTRIBUTIONS)
@pytest.mark.parametrize("method", ID_METHODS)
def test_id_realises_consistent_accelerations_in_pinocchio(robot, rng, method, distribution):
    """τ into pinocchio's constrained FD gives back a_des and the predicted forces."""
    ident = FloatingBaseID(robot, method, distribution)
    checked = 0
    for q, v, a_raw in _random_states(robot, rng):
        J = ident.foot_jacobians(q).copy()
        for stance in STANCE_SETS:
            a_des = _project(robot, q, v, a_raw, stance, J)
            result = ident.compute(q, v, a_des, stance)
            assert result.assumptions_ok and result.rank == 3 * stance.sum() and result.reason == ""
            a, lam = _forward(robot, q, v, result.tau, stance)
            np.testing.assert_allclose(a, a_des, atol=ACC_TOL)
            np.testing.assert_allclose(result.contact_forces[stance], lam, atol=FORCE_TOL)
            assert not result.contact_forces[~stance].any()
            checked += 1
    assert checked == N_CONFIGS * len(STANCE_SETS)


def test_any_a_des_gives_a_constraint_satisfying_motion(robot, rng):
    """With an inconsistent a_des the torques still only produce forces where eq. 1 says."""
    ident = FloatingBaseID(robot)
    for q, v, a_des in _random_states(robot, rng, 8):
        for stance in STANCE_SETS:
            result = ident.compute(q, v, a_des, stance)
            a, lam = _forward(robot, q, v, result.tau, stance)
            np.testing.assert_allclose(_foot_acc(robot, q, v, a)[stance], 0.0, atol=ACC_TOL)
            # pinocchio's forces balance the same τ: M a + h = Sᵀτ + J_cᵀλ
            data = robot.model.createData()
            J = ident.foot_jacobians(q)[stance_rows(stance)]
            lhs = pin.rnea(robot.model, data, q, v, a)
            np.testing.assert_allclose(lhs, np.r_[np.zeros(6), result.tau] + J.T @ lam.reshape(-1), atol=1e-9)


@pytest.mark.parametrize("method", ID_METHODS)
def test_both_methods_and_svd_fallback_agree_with_the_literal_qr(robot, rng, method):
    """qr (no Q formed) and kkt equal eqs. (3)-(4)-(7) computed term by term with Q."""
    ident = FloatingBaseID(robot, method=method)
    for q, v, a_des, stance, J_c, b in _stance_cases(robot, rng, ident, 5):
        rows = stance_rows(stance)
        result = ident.compute(q, v, a_des, stance)
        tau_qr, lam_qr = reference_qr(b, J_c)
        np.testing.assert_allclose(result.tau, tau_qr, atol=1e-9)
        np.testing.assert_allclose(result.contact_forces.reshape(-1)[rows], lam_qr, atol=1e-9)
        # the rank-revealing fallback is the same math when eq. (5) holds
        tau_d, lam_d, rank, _ = degraded_solve(b, J_c)
        assert rank == rows.size
        np.testing.assert_allclose(tau_d, tau_qr, atol=1e-9)
        np.testing.assert_allclose(lam_d, lam_qr, atol=1e-9)


def test_four_feet_standing_still_carry_the_weight(robot):
    ident = FloatingBaseID(robot)
    zero = np.zeros(robot.model.nv)
    result = ident.compute(robot.q_nominal, zero, zero, np.ones(4, dtype=bool))
    weight = robot.total_mass * GRAVITY
    assert result.contact_forces[:, 2].sum() == pytest.approx(weight, rel=WEIGHT_RTOL)
    np.testing.assert_allclose(result.contact_forces[:, :2].sum(axis=0), 0.0, atol=1e-9)
    assert robot.total_mass == pytest.approx(2.746, abs=1e-3)  # the reference's figure
    assert -robot.model.gravity.linear[2] == pytest.approx(GRAVITY)


@pytest.mark.parametrize("stance", DEGRADED_SETS, ids=lambda s: "".join("x" if f else "." for f in s))
def test_too_few_feet_degrade_gracefully(robot, rng, stance):
    ident = FloatingBaseID(robot)
    data = robot.model.createData()
    for q, v, a_des in _random_states(robot, rng, 3):
        result = ident.compute(q, v, a_des, stance)
        b = pin.rnea(robot.model, data, q, v, a_des)
        assert not result.assumptions_ok and result.reason
        assert result.rank == 3 * stance.sum()
        assert np.all(np.isfinite(result.tau)) and np.all(np.isfinite(result.contact_forces))
        assert np.linalg.norm(result.tau) <= np.linalg.norm(b) / BASE_SIGMA_MIN
        assert not result.contact_forces[~stance].any()
        if not stance.any():  # no contact: each joint gets its own rows of M v̇_d + h
            np.testing.assert_allclose(result.tau, b[6:], atol=1e-9)


def test_rank_deficient_jacobian_degrades_gracefully(robot, rng):
    """J_c with dependent rows (rf rows copied from lf): finite torques, rank reported."""
    ident = FloatingBaseID(robot)
    for q, v, a_des in _random_states(robot, rng, 3):
        J = ident.foot_jacobians(q).copy()
        J[6:9] = J[0:3]
        result = ident.compute(q, v, a_des, np.ones(4, dtype=bool), foot_jacobian=J)
        assert not result.assumptions_ok and "rank 9" in result.reason and result.rank == 9
        assert np.all(np.isfinite(result.tau)) and np.all(np.isfinite(result.contact_forces))


def test_singular_leg_in_stance_stays_finite(robot):
    """A stretched stance leg (knee 0) keeps J_c full rank: eq. (5) still holds, finite τ."""
    ident = FloatingBaseID(robot)
    q = robot.q_nominal.copy()
    q[robot.leg_q_slices[0]] = [0.0, 0.0, 0.0]
    zero = np.zeros(robot.model.nv)
    for stance in STANCE_SETS:
        result = ident.compute(q, zero, zero, stance)
        assert np.all(np.isfinite(result.tau)) and np.abs(result.tau).max() < 10.0
        a, lam = _forward(robot, q, zero, result.tau, stance)
        np.testing.assert_allclose(a, 0.0, atol=1e-7)  # a_des = 0 is consistent with v = 0
        np.testing.assert_allclose(result.contact_forces[stance], lam, atol=1e-7)


def _min_tangential_reference(b, J_c, weight):
    """argmin ‖P_t λ‖² + weight ‖τ‖² s.t. Sᵀτ + J_cᵀλ = b, over all (τ, λ) at once: one
    equality-constrained least-squares KKT solve (no null-space basis, unlike the module)."""
    k = J_c.shape[0]
    n = 12
    x_dim = n + k
    H = np.zeros((x_dim, x_dim))
    H[:n, :n] = weight * np.eye(n)
    tangential = np.ones(k, dtype=bool)
    tangential[2::3] = False
    H[n:, n:] = np.diag(tangential.astype(float))
    C = np.hstack([np.vstack([np.zeros((6, n)), np.eye(n)]), J_c.T])  # (18, n+k)
    kkt = np.block([[H, C.T], [C, np.zeros((18, 18))]])
    sol = np.linalg.lstsq(kkt, np.r_[np.zeros(x_dim), b], rcond=None)[0]
    return sol[:n], sol[n:x_dim]


def test_min_tangential_is_the_constrained_least_squares_optimum(robot, rng):
    """The same eq. (1) solution set, the least tangential cost: equal to an independent KKT
    solve, and never more tangential force than eq. (4)'s min-torque split."""
    paper = FloatingBaseID(robot)
    tangential = FloatingBaseID(robot, force_distribution="min_tangential")

    def cost(r):
        return np.sum(r.contact_forces[:, :2] ** 2) + TANGENTIAL_TORQUE_WEIGHT * r.tau @ r.tau

    for q, v, a_des, stance, J_c, b in _stance_cases(robot, rng, paper, 8):
        r0 = paper.compute(q, v, a_des, stance)
        r1 = tangential.compute(q, v, a_des, stance)
        tau_ref, lam_ref = _min_tangential_reference(b, J_c, TANGENTIAL_TORQUE_WEIGHT)
        np.testing.assert_allclose(r1.tau, tau_ref, atol=1e-8)
        np.testing.assert_allclose(r1.contact_forces.reshape(-1)[stance_rows(stance)], lam_ref, atol=1e-8)
        assert cost(r1) <= cost(r0) + 1e-12


def test_min_tangential_unloads_a_raised_inclined_foot(robot):
    """A front foot 5 cm up and forward (a step) while standing: eq. (4) pushes it sideways
    along the leg; min_tangential keeps the weight and cuts the largest |λ_t|/λ_n."""
    from ldog_common.robot_model import foot_positions
    from ldog_common.task_space import TaskTarget
    from ldog_control.desired_state import whole_body_desired

    data = robot.data()
    feet = foot_positions(robot, data, robot.q_nominal).copy()
    feet[0] += [0.03, 0.0, 0.05]
    target = TaskTarget.standing(robot.q_nominal[:3].copy(), feet, 0.0)
    q, _, _ = whole_body_desired(robot, data, target, None)
    zero = np.zeros(robot.model.nv)
    stance = np.ones(4, dtype=bool)
    ratios = {}
    for dist in FORCE_DISTRIBUTIONS:
        f = FloatingBaseID(robot, force_distribution=dist).compute(q, zero, zero, stance).contact_forces
        assert f[:, 2].sum() == pytest.approx(robot.total_mass * GRAVITY, rel=WEIGHT_RTOL)
        ratios[dist] = float(np.max(np.linalg.norm(f[:, :2], axis=1) / f[:, 2]))
    assert ratios["min_tangential"] < 0.5 * ratios["min_torque"], ratios
