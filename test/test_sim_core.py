"""The simulator core: standing, force sensing, limits, determinism, noise and latency."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_sim.physics import GRAVITY, LittleDogSim
from ldog_sim.sim_config import SimConfig
from msg_defs.errors import ConfigError

# A PD hold of the nominal posture (N m/rad, N m s/rad), closed by the test as joint torques at
# 500 Hz (TORQUE_LOOP). The D gain must stay below about 2 I/dt for the lightest joint (shank
# about the knee, I ~ 8e-5 kg m^2, dt = 2 ms), or the sampled loop goes unstable while a foot is unloaded.
KP_HOLD, KD_HOLD = 8.0, 0.05
TORQUE_LOOP_PERIOD = 0.002
STAND_SECONDS = 5.0
WEIGHT_TOL = 0.02


def _hold(sim: LittleDogSim, seconds: float, push=None, q0=None):
    state = sim.reset(q0)
    q_nom = sim.robot.q_nominal[7:]
    states = []
    for _ in range(round(seconds / sim.config.control_period)):
        if push is not None:
            sim.apply_push(push)
        state = sim.step(-KP_HOLD * (state.q[7:] - q_nom) - KD_HOLD * state.v[6:])
        states.append(state)
    return states


def _torque_loop(**kwargs) -> SimConfig:
    return SimConfig(control_period=TORQUE_LOOP_PERIOD, **kwargs)


def test_stands_five_seconds_and_feet_carry_the_weight():
    with LittleDogSim(_torque_loop()) as sim:
        states = _hold(sim, STAND_SECONDS)
        weight = sim.robot.total_mass * GRAVITY
    assert not any(s.fallen for s in states)
    last = states[-250:]
    fz = np.mean([s.foot_forces[:, 2].sum() for s in last])
    assert fz == pytest.approx(weight, rel=WEIGHT_TOL)
    assert all(s.contact.all() for s in last)
    assert states[-1].q[2] > 0.14
    np.testing.assert_allclose(states[-1].imu_accel, [0, 0, GRAVITY], atol=0.05)


SLIDE_FRICTION = 0.3
"""foot_friction of the sliding test: low enough that the pushed robot slides before it tips."""
SLIDE_SECONDS = 1.5


def _speed_under_push(fraction: float) -> float:
    """Mean forward speed (m/s) over the last third of SLIDE_SECONDS of the standing robot pushed forward
    at its trunk every physics step by ``fraction`` of mu m g (mu = SLIDE_FRICTION)."""
    config = SimConfig(control_period=0.001, physics_period=0.001, servo_period=0.001, foot_friction=SLIDE_FRICTION)
    with LittleDogSim(config) as sim:
        push = np.array([fraction * SLIDE_FRICTION * sim.robot.total_mass * GRAVITY, 0.0, 0.0])
        states = _hold(sim, SLIDE_SECONDS, push=push)
    return float(np.mean([s.truth_v[0] for s in states[-len(states) // 3:]]))


def test_a_push_slides_the_robot_at_its_feet_friction_coefficient():
    """Coulomb: pushed at 0.8 of mu m g the standing robot stays, at 1.25 of it its feet slide, with mu the
    configured foot_friction (Bullet multiplies the two bodies' coefficients: the terrain's is 1)."""
    assert abs(_speed_under_push(0.8)) < 0.002
    assert _speed_under_push(1.25) > 0.1


def test_friction_forces_balance_a_steady_push():
    """Newton: at rest, the feet's forces sum to minus (push + gravity)."""
    push = np.array([1.0, -0.7, 0.0])
    with LittleDogSim(_torque_loop()) as sim:
        # apply_push acts for one physics step, so with 2 substeps the mean push is half of it
        states = _hold(sim, 3.0, push=push)
        weight = sim.robot.total_mass * GRAVITY
    mean_push = push / sim.config.substeps
    total = np.mean([s.foot_forces.sum(axis=0) for s in states[-100:]], axis=0)
    np.testing.assert_allclose(total, -mean_push + [0, 0, weight], atol=0.02)


def test_friction_on_a_body_created_after_the_robot_balances_a_steady_push():
    """Newton again, on a floor created after the robot as an obstacle revealed on approach is: PyBullet
    reports the friction against such a body with the other sign, and the sim reads it so."""
    import pybullet as pb

    from ldog_sim.physics import TERRAIN_COLOR, add_primitive, floor_box

    push = np.array([1.0, -0.7, 0.0])
    with LittleDogSim(_torque_loop()) as sim:
        pb.removeBody(sim.terrain_bodies[0], physicsClientId=sim.client)
        floor = add_primitive(sim.client, floor_box(sim.course), TERRAIN_COLOR)
        sim._set_surface(floor)
        sim._bodies_after_robot.add(floor)
        states = _hold(sim, 3.0, push=push)
        sim._bodies_after_robot.clear()  # read as a body created before the robot: the wrong sign
        misread = _hold(sim, 3.0, push=push)
        weight = sim.robot.total_mass * GRAVITY
    mean_push = push / sim.config.substeps
    for hold, sign in ((states, -1.0), (misread, 1.0)):
        total = np.mean([s.foot_forces.sum(axis=0) for s in hold[-100:]], axis=0)
        np.testing.assert_allclose(total, sign * mean_push + [0, 0, weight], atol=0.02)


def test_friction_on_a_height_field_balances_a_steady_push():
    """Newton on a height field made before the robot (the slope course's plateau, 7.9 cm up): Bullet
    reports the friction against a concave shape in the other order than against a box made then."""
    push = np.array([1.0, -0.7, 0.0])
    with LittleDogSim(_torque_loop(course="slope")) as sim:
        q = sim.robot.q_nominal.copy()
        q[0], q[2] = 1.1, q[2] + 0.079 + 0.002  # standing on the plateau (x 0.90-1.35)
        states = _hold(sim, 3.0, push=push, q0=q)
        weight = sim.robot.total_mass * GRAVITY
        assert sim.course.height(1.1, 0.0) == pytest.approx(0.079)
    assert all(s.contact.all() for s in states[-100:])
    total = np.mean([s.foot_forces.sum(axis=0) for s in states[-100:]], axis=0)
    np.testing.assert_allclose(total, -push / sim.config.substeps + [0, 0, weight], atol=0.02)


def test_links_other_than_feet_on_the_terrain_are_reported():
    """Standing on its feet, no other link touches the ground; let go (zero torque), the robot sinks
    onto its legs or trunk and those contacts appear in ``leg_contacts``, never a foot."""
    with LittleDogSim(_torque_loop()) as sim:
        standing = _hold(sim, 1.0)
        limp = [sim.step(np.zeros(12)) for _ in range(round(2.0 / sim.config.control_period))]
    assert not any(s.leg_contacts for s in standing)
    touched = {link for s in limp for link, _ in s.leg_contacts}
    assert touched and not any(link.endswith("foot") for link in touched), touched


def test_torques_are_clamped_to_the_effort_limits():
    with LittleDogSim() as sim:
        sim.reset()
        s = sim.step(np.full(12, 100.0))
        np.testing.assert_allclose(s.tau_measured, sim.effort_limit)
        with pytest.raises(ValueError, match="12 finite torques"):
            sim.step(np.full(12, np.nan))


SERVO_KP, SERVO_KD = 48.0, 0.05
"""A stiff hold (N m/rad, N m s/rad): stable when the on-board servo closes it every 1 ms physics step."""


def test_the_onboard_servo_holds_a_stiff_stance_that_100_hz_torques_cannot():
    """The same PD hold, from 100 Hz host ticks: evaluated by the servo next to the joints it stands
    still with the feet carrying the weight; computed by the host and held for 10 ms as torque, the
    sampled loop on the light shank (I ~ 6e-5 kg m^2) is unstable and the joints shake."""
    from msg_defs.servo_command import ServoCommand

    n = 12
    kp, kd = np.full(n, SERVO_KP), np.full(n, SERVO_KD)
    speeds = {}
    for mode in ("servo", "torque"):
        with LittleDogSim(SimConfig(control_period=0.01)) as sim:
            state = sim.reset()
            q_nom = sim.robot.q_nominal[7:]
            weight = sim.robot.total_mass * GRAVITY
            states = []
            for _ in range(200):  # 2 s
                if mode == "servo":
                    cmd = ServoCommand(state.t, np.zeros(n), q_nom, np.zeros(n), kp, kd)
                else:
                    cmd = -kp * (state.q[7:] - q_nom) - kd * state.v[6:]
                state = sim.step(cmd)
                states.append(state)
        speeds[mode] = float(np.max(np.abs([s.truth_v[6:] for s in states[-50:]])))
        if mode == "servo":
            assert not any(s.fallen for s in states)
            fz = np.mean([s.foot_forces[:, 2].sum() for s in states[-50:]])
            assert fz == pytest.approx(weight, rel=WEIGHT_TOL)
    assert speeds["servo"] < 0.05, speeds  # rad/s: at rest
    assert speeds["torque"] > 20 * speeds["servo"], speeds


def _trajectory(cfg: SimConfig, ticks: int = 200) -> np.ndarray:
    with LittleDogSim(cfg) as sim:
        return np.array([np.concatenate([s.q, s.v, s.foot_forces.ravel()]) for s in _hold(sim, ticks * 0.002)])


def test_runs_are_reproducible_from_config_and_seed():
    noisy = _torque_loop(seed=3, noise_joint_angle=0.002, noise_foot_force=0.3, noise_mocap_position=0.001)
    a, b = _trajectory(noisy), _trajectory(noisy)
    np.testing.assert_array_equal(a, b)
    c = _trajectory(_torque_loop(seed=4, noise_joint_angle=0.002, noise_foot_force=0.3, noise_mocap_position=0.001))
    assert np.abs(a - c).max() > 1e-4


def test_latency_delays_readings_by_whole_ticks():
    with LittleDogSim(SimConfig(latency_ticks=3)) as sim:
        sim.reset()
        ticks = [sim.step(np.zeros(12)).tick for _ in range(6)]
    assert ticks == [0, 0, 0, 1, 2, 3]


@pytest.mark.parametrize("params, match", [
    ({"course": "moon"}, "choose one of"),
    ({"control_period": -0.002}, "out of range"),
    ({"control_period": 0.0025}, "whole multiple"),
    ({"seed": -1}, "out of range"),
    ({"obstacle_height": 0.5}, "out of range"),
    ({"warp": 1}, "unknown simulator parameters"),
    ({"seed": "x"}, "must be of type int"),
])
def test_bad_parameters_name_the_value(params, match):
    with pytest.raises(ConfigError, match=match):
        SimConfig.from_params(params)


def test_start_yaw_turns_the_standing_robot_about_world_z():
    import pinocchio as pin

    yaw = 0.6
    with LittleDogSim(_torque_loop(start_x=0.1, start_y=-0.05)) as straight, \
            LittleDogSim(_torque_loop(start_x=0.1, start_y=-0.05, start_yaw=yaw)) as turned:
        q0, q1 = straight.reset().truth_q, turned.reset().truth_q
        robot = turned.robot
        R = pin.Quaternion(q1[6], *q1[3:6]).toRotationMatrix()
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(0.0, 0.0, yaw), atol=1e-9)
        np.testing.assert_allclose(q1[:3], q0[:3], atol=1e-9)
        np.testing.assert_allclose(q1[7:], q0[7:], atol=1e-9)
        feet = []
        for q in (q0, q1):
            data = robot.data()
            pin.framesForwardKinematics(robot.model, data, q)
            feet.append(np.array([data.oMf[f].translation for f in robot.foot_frames]))
        # the yawed stance is the straight one turned about the vertical through the body origin
        c, s = np.cos(yaw), np.sin(yaw)
        rel = feet[0] - q0[:3]
        np.testing.assert_allclose(feet[1] - q1[:3], rel @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]),
                                   atol=1e-9)
        states = _hold(turned, 1.0)
    assert not any(st.fallen for st in states)
    q = states[-1].truth_q
    assert pin.rpy.matrixToRpy(pin.Quaternion(q[6], *q[3:6]).toRotationMatrix())[2] == pytest.approx(yaw, abs=0.02)


@pytest.mark.parametrize("speed, thrown", [(0.4, False), (0.9, True)])
def test_a_thrown_robot_counts_as_fallen(speed, thrown):
    """``fall_speed`` (0.6 m/s): a body sent flying level and high is fallen, a fast walk is not."""
    with LittleDogSim(SimConfig(fall_speed=0.6)) as sim:
        s = sim.reset()
        v = np.zeros(18)
        v[0] = speed  # base frame x = world x at yaw 0
        sim.set_state(s.truth_q, v)
        s = sim.step(np.zeros(12))
        assert s.truth_q[2] > sim.config.fall_height + 0.05  # neither low ...
        assert not s.fallen or thrown  # ... nor tilted: only the speed can make it fallen
        assert s.fallen == thrown
    with LittleDogSim(SimConfig(fall_speed=0.0)) as sim:  # 0: no speed check
        s = sim.reset()
        sim.set_state(s.truth_q, v)
        assert not sim.step(np.zeros(12)).fallen


def test_compliant_feet_sink_by_their_load_over_the_stiffness():
    """``contact_model: compliant``: standing still, each foot sinks below where the rigid contact
    holds it by its measured normal force over ``contact_stiffness`` (Hooke's law), within 5 %."""
    from ldog_common.robot_model import foot_positions

    feet_z, loads = {}, None
    for model in ("rigid", "compliant"):
        with LittleDogSim(_torque_loop(contact_model=model)) as sim:
            last = _hold(sim, 2.0)[-100:]
            data = sim.robot.data()
            feet_z[model] = np.mean([foot_positions(sim.robot, data, s.truth_q)[:, 2] for s in last], axis=0)
            if model == "compliant":
                loads = np.mean([s.foot_forces[:, 2] for s in last], axis=0)
                k = sim.config.contact_stiffness
    sink = feet_z["rigid"] - feet_z["compliant"]
    print("sink (mm)", 1000 * sink, "load/k (mm)", 1000 * loads / k)
    np.testing.assert_allclose(sink, loads / k, rtol=0.05)
