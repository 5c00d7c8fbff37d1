"""Control law (eqs. 6, 9): variants, gains, config, term decomposition, clamping, and the
sign of the force term proven in PyBullet."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from ldog_control.control_law import (
    GAIN_SETS,
    LAWS,
    VARIANT_NAMES,
    ControlLaw,
    ControllerConfig,
    Gains,
    Variant,
    damping_command,
)
from ldog_control.desired_state import leg_inverse_kinematics
from ldog_control.node_keys import controller_section
from msg_defs import contract
from msg_defs.errors import ConfigError
from msg_defs.resources import node_parameters, urdf_path

SMALL = 0.01  # state errors small enough that nothing clamps


def _config(variant: str, **extra) -> ControllerConfig:
    return ControllerConfig.from_params({"variant": variant, **extra})


def _state(robot, rng):
    q = pin.integrate(robot.model, robot.q_nominal, 0.1 * rng.standard_normal(robot.model.nv))
    v = 0.1 * rng.standard_normal(robot.model.nv)
    q_d = pin.integrate(robot.model, q, SMALL * rng.standard_normal(robot.model.nv))
    v_d = v + SMALL * rng.standard_normal(robot.model.nv)
    a_d = 0.1 * rng.standard_normal(robot.model.nv)
    F_m = rng.standard_normal((4, 3))
    return q, v, q_d, v_d, a_d, F_m


# -- variants and config ----------------------------------------------------------------------

def test_all_twelve_variants_parse():
    assert len(VARIANT_NAMES) == 12 == len(set(VARIANT_NAMES))
    parsed = {Variant.parse(n) for n in VARIANT_NAMES}
    assert {(v.gain_set, v.law) for v in parsed} == {(g, law) for g in GAIN_SETS for law in LAWS}
    for name in VARIANT_NAMES:
        assert Variant.parse(name).name == name
    lg = Variant.parse("LG-F/ID")
    assert (lg.gain_set, lg.law, lg.uses_id, lg.uses_force) == ("LG", "F/ID", True, True)
    assert not Variant.parse("HG-PD").uses_id and not Variant.parse("HG-PD").uses_force
    assert Variant.parse("MG-F").uses_force and not Variant.parse("MG-F").uses_id
    assert Variant.parse("MG-ID").uses_id and not Variant.parse("MG-ID").uses_force


@pytest.mark.parametrize("bad", ["lg-f/id", "LG-FID", "XG-PD", "LG", "", "HG-F/ID ", "LG_F/ID"])
def test_bad_variant_names_list_the_valid_ones(bad):
    with pytest.raises(ConfigError) as info:
        Variant.parse(bad)
    for name in VARIANT_NAMES:
        assert name in str(info.value)
    with pytest.raises(ConfigError):
        _config(bad)


def test_gain_sets_scale_kp_and_kd_but_not_kf(robot):
    hg = _config("HG-PD", kp_hip_roll=6.0, kp_hip_pitch=9.0, kp_knee=12.0, kd_knee=0.06).gains
    np.testing.assert_allclose(hg.kp, np.tile([6.0, 9.0, 12.0], 4))
    assert hg.kd[2::3].tolist() == [0.06] * 4
    for name, factor in (("MG", 0.5), ("LG", 1.0 / 6.0)):
        g = _config(f"{name}-PD", kp_hip_roll=6.0, kp_hip_pitch=9.0, kp_knee=12.0, kd_knee=0.06).gains
        np.testing.assert_allclose(g.kp, hg.kp * factor)
        np.testing.assert_allclose(g.kd, hg.kd * factor)
        assert g.kf == hg.kf


def test_yaml_section_is_accepted(robot):
    params = controller_section(node_parameters("controller", "ldog_controller"))
    assert set(params) | set(ControllerConfig.override_names()) == set(ControllerConfig.param_names())
    assert not set(params) & set(ControllerConfig.override_names())
    for servo in ("host", "onboard"):  # each setting takes its own block
        cfg = ControllerConfig.from_params(params | {"servo": servo})
        assert cfg.variant.name == "LG-F/ID" and cfg.servo == servo
        assert cfg.kf == params[f"{servo}_kf"] and cfg.control_period == params[f"{servo}_control_period"]
        assert cfg.kp_hg == tuple(params[f"{servo}_kp_{j}"] for j in ("hip_roll", "hip_pitch", "knee"))
        assert cfg.kd_hg == tuple(params[f"{servo}_kd_{j}"] for j in ("hip_roll", "hip_pitch", "knee"))
    assert ControllerConfig.from_params(params | {"kp_knee": 3.0}).kp_hg[2] == 3.0  # a plain key overrides


@pytest.mark.parametrize(("key", "value", "match"), [
    ("kp_knee", -1.0, "kp_knee"),
    ("kd_hip_roll", -0.1, "kd_hip_roll"),
    ("kf", -0.5, "kf"),
    ("kp_hip_pitch", "high", "kp_hip_pitch"),
    ("effort_limit_scale", 1.5, "effort_limit_scale"),
    ("effort_limit_scale", 0.0, "effort_limit_scale"),
    ("state_timeout", 0.0, "state_timeout"),
    ("tilt_limit", -0.2, "tilt_limit"),
    ("variant", 3, "variant"),
    ("kp_ankle", 1.0, "unknown"),
])
def test_invalid_parameters_are_refused(key, value, match):
    with pytest.raises(ConfigError, match=match):
        ControllerConfig.from_params({key: value})


def test_gains_refuse_bad_shapes_and_negatives():
    with pytest.raises(ConfigError):
        Gains(np.ones(11), np.ones(12), 0.1)
    with pytest.raises(ConfigError):
        Gains(np.ones(12), -np.ones(12), 0.1)


# -- the law ------------------------------------------------------------------------------------

def _independent_force_term(robot, q, F_err, kf):
    """K_F J_fᵀ ΔF per leg with J_f from pinocchio.computeFrameJacobian (W axes)."""
    data = robot.model.createData()
    out = np.zeros(12)
    for i, (f, s) in enumerate(zip(robot.foot_frames, robot.leg_v_slices, strict=True)):
        J = pin.computeFrameJacobian(robot.model, data, q, f, pin.LOCAL_WORLD_ALIGNED)[:3, s]
        out[s.start - 6:s.stop - 6] = kf * J.T @ F_err[i]
    return out


@pytest.mark.parametrize("variant", VARIANT_NAMES)
def test_terms_decompose_and_follow_eq6(robot, rng, variant):
    cfg = _config(variant)
    law = ControlLaw(robot, cfg)
    gains = cfg.gains
    stance = np.array([True, True, False, True])
    for _ in range(3):
        q, v, q_d, v_d, a_d, F_m = _state(robot, rng)
        c = law.compute(q, v, q_d, v_d, a_d, stance, F_m)
        np.testing.assert_allclose(c.tau_p, -gains.kp * (q[7:] - q_d[7:]), atol=1e-12)
        np.testing.assert_allclose(c.tau_d, -gains.kd * (v[6:] - v_d[6:]), atol=1e-12)
        parts = c.tau_feedforward + c.tau_p + c.tau_d + c.tau_force
        assert np.all(np.abs(parts) < law.limit)  # small errors: no clamping here
        np.testing.assert_allclose(c.tau_total, parts, atol=1e-12)
        if cfg.variant.law == "PD":
            assert not c.tau_feedforward.any() and not c.tau_force.any()
            assert not c.contact_forces_predicted.any()
        else:
            assert not c.contact_forces_predicted[~stance].any() and c.contact_forces_predicted[stance].any()
        if cfg.variant.uses_id:
            assert c.tau_feedforward.any()
        else:
            assert not c.tau_feedforward.any()
        if cfg.variant.uses_force:
            expected = _independent_force_term(robot, q, F_m - c.contact_forces_predicted, gains.kf)
            np.testing.assert_allclose(c.tau_force, expected, atol=1e-12)
        else:
            assert not c.tau_force.any()
        assert c.id_assumptions_ok


def test_total_is_clamped_to_the_effort_limits(robot, rng):
    for scale in (1.0, 0.5):
        law = ControlLaw(robot, _config("HG-F/ID", effort_limit_scale=scale))
        q, v, _, v_d, a_d, F_m = _state(robot, rng)
        q_d = q.copy()
        q_d[7:] += np.where(np.arange(12) % 2 == 0, 2.0, -2.0)  # 16 N m of P action, far beyond 3 N m
        c = law.compute(q, v, q_d, v_d, a_d, np.ones(4, dtype=bool), F_m)
        limit = scale * robot.effort_limit
        np.testing.assert_allclose(np.abs(c.tau_total), limit)
        assert np.all(np.sign(c.tau_total) == np.sign(c.tau_p))


def test_damping_command(robot, rng):
    v = rng.standard_normal(18)
    np.testing.assert_allclose(damping_command(v, 0.2), -0.2 * v[6:])
    limit = np.full(12, 0.1)
    np.testing.assert_allclose(damping_command(100 * v, 0.2, limit), np.clip(-20 * v[6:], -0.1, 0.1))
    np.testing.assert_allclose(damping_command(v, _config("LG-ID", damping_kd=0.07)), -0.07 * v[6:])
    law = ControlLaw(robot, _config("LG-ID", damping_kd=0.07))
    np.testing.assert_allclose(law.damping(v), np.clip(-0.07 * v[6:], -law.limit, law.limit))


# -- eq. (9) sign in PyBullet ------------------------------------------------------------------

BASE_HEIGHT = 0.30
PUSH_LEG = 0  # lf
PRESS_DEPTH = 0.003
LIFT = 0.015
PHYSICS_DT = 0.001
SUBSTEPS = 2
SETTLE_S = 1.5
AVERAGE_S = 0.5
BOX_HALF = 0.03
YIELD_RATIO = 0.85
QUASI_STATIC_RTOL = 0.25


def _press_force(robot, variant: str, gravity: float) -> float:
    """Mean force of an unperceived box on the lf foot, pressed PRESS_DEPTH deep (base fixed)."""
    model = robot.model
    data = model.createData()
    q_nom = robot.q_nominal.copy()
    q_nom[:3] = [0.0, 0.0, BASE_HEIGHT]
    pin.framesForwardKinematics(model, data, q_nom)
    foot = data.oMf[robot.foot_frames[PUSH_LEG]].translation.copy()
    box_top = foot[2] - robot.foot_radius + PRESS_DEPTH  # nominal foot PRESS_DEPTH inside the box
    p_B = np.array([data.oMf[f].translation for f in robot.foot_frames]) - q_nom[:3]
    p_B[PUSH_LEG, 2] += PRESS_DEPTH + LIFT  # start with the foot above the box
    q_start = leg_inverse_kinematics(robot, data, p_B)

    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -gravity, physicsClientId=cid)
        pb.setTimeStep(PHYSICS_DT, physicsClientId=cid)
        body = pb.loadURDF(str(urdf_path()), basePosition=[0, 0, BASE_HEIGHT], useFixedBase=True,
                           flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        names = {}
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            info = pb.getJointInfo(body, j, physicsClientId=cid)
            names[info[1].decode()] = j
            names[info[12].decode()] = j
        joints = [names[n] for n in contract.JOINT_NAMES]
        foot_link = names[contract.FOOT_FRAMES[PUSH_LEG]]
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[BOX_HALF] * 3, physicsClientId=cid)
        box = pb.createMultiBody(0, shape, basePosition=[foot[0], foot[1], box_top - BOX_HALF], physicsClientId=cid)
        for jid, angle in zip(joints, q_start, strict=True):
            pb.resetJointState(body, jid, float(angle), 0.0, physicsClientId=cid)
        pb.setJointMotorControlArray(body, joints, pb.VELOCITY_CONTROL, forces=[0.0] * 12, physicsClientId=cid)

        law = ControlLaw(robot, _config(variant))
        swing = np.zeros(4, dtype=bool)  # the plan knows of no contact: F̂ = 0
        zero_v = np.zeros(model.nv)
        q = q_nom.copy()
        v = zero_v.copy()
        forces = []
        ticks = round((SETTLE_S + AVERAGE_S) / (PHYSICS_DT * SUBSTEPS))
        F_m = np.zeros((4, 3))
        for tick in range(ticks):
            js = pb.getJointStates(body, joints, physicsClientId=cid)
            q[7:] = [s[0] for s in js]
            v[6:] = [s[1] for s in js]
            tau = law.compute(q, v, q_nom, zero_v, zero_v, swing, F_m).tau_total
            F_m = np.zeros((4, 3))
            for _ in range(SUBSTEPS):
                pb.setJointMotorControlArray(body, joints, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=cid)
                pb.stepSimulation(physicsClientId=cid)
                for cp in pb.getContactPoints(bodyA=body, bodyB=box, linkIndexA=foot_link, physicsClientId=cid):
                    # box-on-foot: +normal along contactNormalOnB; the friction with the sign of a body
                    # created after the robot (LittleDogSim._add_foot_forces)
                    F_m[PUSH_LEG] += (cp[9] * np.asarray(cp[7]) + cp[10] * np.asarray(cp[11])
                                      + cp[12] * np.asarray(cp[13])) / SUBSTEPS
            if tick * PHYSICS_DT * SUBSTEPS >= SETTLE_S:
                forces.append(F_m[PUSH_LEG].copy())
    finally:
        pb.disconnect(cid)
    return float(np.mean(forces, axis=0)[2])


@pytest.mark.parametrize(("without", "with_term", "gravity"), [
    ("HG-PD", "HG-F", 0.0),  # PD alone vs PD + u_F; no gravity, so PD's equilibrium is the command
    ("HG-ID", "HG-F/ID", 9.81),  # with gravity, compensated by u_ID (swing: degraded ID = joint rows)
])
def test_force_term_makes_the_leg_yield_to_unexpected_contact(robot, without, with_term, gravity):
    """The same leg pressed into an unperceived box: the eq. (9) term lowers the force."""
    force_without = _press_force(robot, without, gravity)
    force_with = _press_force(robot, with_term, gravity)
    assert force_without > 1.0  # the box really is in the way
    assert 0.0 < force_with < YIELD_RATIO * force_without
    kf = _config(with_term).kf
    # quasi-static prediction F = k d / (1 + K_F), loosely (contact chatter, leg nonlinearity)
    assert force_with == pytest.approx(force_without / (1.0 + kf), rel=QUASI_STATIC_RTOL)


@pytest.mark.parametrize(("key", "value"), [("host_kp_knee", float("nan")), ("host_control_period", -1.0),
                                            ("onboard_kd_hip_roll", -0.1)])
def test_a_bad_value_in_either_servo_block_is_refused(key: str, value: float) -> None:
    """Both settings' gain blocks are checked whichever is active, so a switch never meets a bad value."""
    bare = key.split("_", 1)[1]
    for servo in ("onboard", "host"):
        with pytest.raises(ConfigError, match=bare):
            ControllerConfig.from_params({"servo": servo, key: value})
    good = ControllerConfig.from_params({"servo": "onboard", "host_kp_knee": 3.0})
    assert good.kp_hg == ControllerConfig.from_params({"servo": "onboard"}).kp_hg  # the inactive block is not used
