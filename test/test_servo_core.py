"""The on-board servo (ldog_sim/servo.py) against an independent evaluation of eqs. (6) and (9)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ldog_common.robot_model import load_robot
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_sim.physics import LittleDogSim
from ldog_sim.servo import OnboardServo, TickCommand
from ldog_sim.sim_config import SimConfig
from msg_defs import contract
from msg_defs.errors import MessageError
from msg_defs.servo_command import ServoCommand

HOLD = 0.03


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _random_command(rng: np.random.Generator, t: float = 0.0, kf: float = 0.4) -> ServoCommand:
    n = contract.NUM_JOINTS
    return ServoCommand(t, rng.normal(0, 0.2, n), rng.normal(0, 0.3, n), rng.normal(0, 1.0, n),
                        rng.uniform(5, 20, n), rng.uniform(0.01, 0.05, n), rng.normal(0, 3, (4, 3)),
                        np.full(4, kf))


def _leg_jacobians_by_frame(robot, q: np.ndarray) -> list[np.ndarray]:
    """Each foot's 3x3 translational Jacobian (W axes) w.r.t. its own leg's joints, by getFrameJacobian."""
    model, data = robot.model, robot.data()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    out = []
    for i, fid in enumerate(robot.foot_frames):
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        out.append(J[:, robot.leg_v_slices[i]])
    return out


def test_servo_evaluates_eqs_6_and_9_at_the_measured_state(robot):
    rng = np.random.default_rng(7)
    servo = OnboardServo(robot, robot.effort_limit * 100, HOLD)  # limits out of the way
    q = robot.q_nominal.copy()
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)).coeffs()
    q[7:] += rng.normal(0, 0.2, 12)
    v_j = rng.normal(0, 1.0, 12)
    forces = rng.normal(0, 4, (4, 3))
    cmd = _random_command(rng)
    s = 0.004
    tau, u_ff, u_pd, u_f = servo.evaluate(cmd, cmd.t + s, q[7:], v_j, q[3:7], forces)
    expected_pd = -cmd.kp * (q[7:] - (cmd.q_ref + cmd.v_ref * s)) - cmd.kd * (v_j - cmd.v_ref)
    expected_f = np.zeros(12)
    for i, J_f in enumerate(_leg_jacobians_by_frame(robot, q)):
        expected_f[3 * i:3 * i + 3] = cmd.kf[i] * J_f.T @ (forces[i] - cmd.f_hat[i])
    np.testing.assert_allclose(u_pd, expected_pd, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(u_f, expected_f, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(u_ff, cmd.tau_ff)
    np.testing.assert_allclose(tau, cmd.tau_ff + expected_pd + expected_f, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("hold_time", [0.0, HOLD])
@pytest.mark.parametrize("kf", [0.0, 0.4])
def test_the_float_path_gives_evaluates_numbers_bit_for_bit(robot, hold_time, kf):
    """``evaluate_floats`` (the per-physics-step path) against ``evaluate`` on numpy arrays, at
    instants before, inside and past the hold and with torques past the effort limits."""
    rng = np.random.default_rng(11)
    servo = OnboardServo(robot, robot.effort_limit, hold_time)
    for trial in range(40):
        cmd = _random_command(rng, t=1.0, kf=kf)
        if trial % 4 == 0:
            cmd = ServoCommand(cmd.t, rng.normal(0, 5.0, 12), cmd.q_ref, cmd.v_ref, cmd.kp, cmd.kd, cmd.f_hat, cmd.kf)
        q = robot.q_nominal.copy()
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.normal(0, 0.2, 3))).coeffs()
        q[7:] += rng.normal(0, 0.2, 12)
        v_j, forces = rng.normal(0, 1.0, 12), rng.normal(0, 4, (4, 3))
        tc = TickCommand(cmd)
        for s in (-0.001, 0.0, 0.004, HOLD + 0.002):
            expected = servo.evaluate(cmd, cmd.t + s, q[7:], v_j, q[3:7], forces)
            tau, u_pd, u_f = servo.evaluate_floats(tc, cmd.t + s, q[7:].tolist(), v_j.tolist(), q[3:7],
                                                   forces.tolist())
            for got, want in zip((tau, tc.tau_ff, u_pd, u_f), expected, strict=True):
                assert np.array(got).tobytes() == np.asarray(want, dtype=float).tobytes()


def test_reference_follows_the_commanded_velocity_then_holds(robot):
    servo = OnboardServo(robot, robot.effort_limit * 100, HOLD)
    n = contract.NUM_JOINTS
    q_ref, v_ref = np.linspace(-0.2, 0.2, n), np.linspace(1.0, -1.0, n)
    cmd = ServoCommand(1.0, np.zeros(n), q_ref, v_ref, np.ones(n), np.ones(n))
    q, v = np.zeros(n), np.zeros(n)
    for s in (0.0, 0.005, 0.01, HOLD - 0.001):  # u = (q_ref(t) - 0) + (v_ref(t) - 0)
        tau = servo.evaluate(cmd, 1.0 + s, q, v, None, np.zeros((4, 3)))[0]
        np.testing.assert_allclose(tau, q_ref + v_ref * s + v_ref, atol=1e-15)
    for s in (HOLD + 0.001, 1.0):  # past the hold time: the reference stops, its rate is 0
        tau = servo.evaluate(cmd, 1.0 + s, q, v, None, np.zeros((4, 3)))[0]
        np.testing.assert_allclose(tau, q_ref + v_ref * HOLD, atol=1e-15)
    held = OnboardServo(robot, robot.effort_limit * 100, 0.0)  # the paper's held angle reference, D on q̇
    for s in (0.0, 0.005, 1.0):
        np.testing.assert_allclose(held.evaluate(cmd, 1.0 + s, q, v, None, np.zeros((4, 3)))[0], q_ref, atol=1e-15)


def test_servo_clamps_to_the_effort_limit_and_fades_into_damping(robot):
    servo = OnboardServo(robot, robot.effort_limit, HOLD)
    n = contract.NUM_JOINTS
    cmd = ServoCommand(0.0, np.full(n, 10.0))
    v = np.linspace(-30, 30, n)
    tau = servo.evaluate(cmd, 0.0, np.zeros(n), v, None, np.zeros((4, 3)))[0]
    np.testing.assert_array_equal(tau, robot.effort_limit)
    fade = (0.0, 0.05, 0.05, 1.0)
    start = servo.evaluate(cmd, 0.0, np.zeros(n), v, None, np.zeros((4, 3)), fade)[0]
    np.testing.assert_array_equal(start, robot.effort_limit)
    half = servo.evaluate(ServoCommand(0.0, np.full(n, 0.5)), 0.025, np.zeros(n), v, None, np.zeros((4, 3)), fade)[0]
    np.testing.assert_allclose(half, 0.5 * 0.5 + 0.5 * np.clip(-0.05 * v, -1.0, 1.0))
    end = servo.evaluate(cmd, 0.2, np.zeros(n), v, None, np.zeros((4, 3)), fade)[0]
    np.testing.assert_allclose(end, np.clip(-0.05 * v, -1.0, 1.0))


def test_servo_at_the_command_instant_applies_what_the_host_law_computes(robot):
    """The host's eq. (6)/(9) total at the measured state equals the servo's first evaluation of the
    onboard command built from the same terms (same state, same measured forces)."""
    sim = LittleDogSim(SimConfig(control_period=0.01), robot)
    try:
        s = sim.reset()
        for _ in range(5):  # let the feet load, so the force term has something to act on
            s = sim.step(np.zeros(12))
        ctrl = WholeBodyController(robot, ControllerConfig.from_params({"variant": "MG-F/ID", "servo": "onboard"}))
        out = ctrl.step(s.t, s.q, s.v, s.foot_forces)
        assert not out.command.pure_torque and out.command.uses_force
        servo = OnboardServo(robot, robot.effort_limit, HOLD)  # D on q̇ − q̇_d, as the host law has it
        tau = servo.evaluate(out.command, s.t, s.q[7:], s.v[6:], s.q[3:7], s.foot_forces)[0]
        np.testing.assert_allclose(tau, out.tau, rtol=1e-9, atol=1e-9)
    finally:
        sim.close()


def test_a_pure_torque_servo_command_steps_exactly_as_torques(robot):
    tau = np.linspace(-0.3, 0.3, 12)
    runs = []
    for command in (tau, ServoCommand.torque(0.0, tau)):
        with LittleDogSim(SimConfig(control_period=0.002), robot) as sim:
            sim.reset()
            states = [sim.step(command) for _ in range(20)]
        runs.append(np.array([np.concatenate([s.truth_q, s.truth_v, s.foot_forces.ravel()]) for s in states]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_servo_command_validation_names_the_field():
    n = contract.NUM_JOINTS
    with pytest.raises(MessageError, match="kp must be >= 0"):
        ServoCommand(0.0, np.zeros(n), kp=-np.ones(n)).validate()
    with pytest.raises(MessageError, match="q_ref has shape"):
        ServoCommand(0.0, np.zeros(n), q_ref=np.zeros(3)).validate()
    with pytest.raises(MessageError, match="f_hat holds NaN"):
        ServoCommand(0.0, np.zeros(n), f_hat=np.full((4, 3), np.nan)).validate()
    assert ServoCommand.torque(0.0, np.zeros(n)).validate().pure_torque


MAIN_BEFORE_THE_SERVO = {"outcome": "fell", "ticks": 2579, "distance_m": 0.09718659788227707,
                         "foothold_error_mm_mean": 2.8715482004343302, "sim_time_s": 5.156}
"""Table I trial HG-PD, flat, seed 105, as commit ee4d3ef (before the two-rate architecture) ran it
(``ldog_experiment table1 --heights 0 --controllers HG-PD --seeds 105``).

On the machine of that commit the walk repeats these numbers to the last bit. Another CPU takes other
floating-point code paths in the maths libraries (the same commit on an AMD EPYC with AVX-512: the
foothold error equal to 13 digits, the distance after the fall 1.2 mm longer), so the walk is compared
to rounding: the same outcome and tick count, the foothold error over every touch-down to
FOOTHOLD_RTOL, and the distance, which the fall amplifies, to FALL_DISTANCE_TOL."""
FOOTHOLD_RTOL = 1e-9
"""Relative: rounding of the same walk; a changed control law moves it in the first digits."""
FALL_DISTANCE_TOL = 0.003
"""m: the distance at the last tick of a fall, where rounding differences have grown for a second."""


URDF_DEFAULT_FRICTION = 0.5
"""Lateral friction PyBullet gives a URDF link without its own: the trunk's and legs' at that commit."""


def _friction_as_then(spec_of):
    """``trial_spec`` with the friction of that commit: the terrain then had the feet's coefficient f too,
    and Bullet multiplies the two (a foot's pair f², a leg's 0.5 f); with the terrain's at 1 the same
    pairs are foot_friction f² and leg_friction 0.5 f."""
    def spec(trial, cfg):
        out = spec_of(trial, cfg)
        f = out["sim"]["foot_friction"]
        out["sim"] = {**out["sim"], "foot_friction": f * f, "leg_friction": URDF_DEFAULT_FRICTION * f}
        return out
    return spec


ROBUSTNESS_OFF = {"follow_foot_down": False, "anchor_follow_down": False, "touchdown_wait": False,
                  "stumble_reflex": False, "anchor_rate_limit": False, "blocked_touchdown": False,
                  "damped_rates": False, "nearest_reach": False}
"""The controller features added after that commit, switched off (config/controller.yaml)."""


@pytest.mark.slow
def test_servo_host_walks_a_table1_trial_as_main_did_before_the_servo(tmp_path, monkeypatch):
    from dataclasses import replace

    from ldog_tools.bringup import batch
    from ldog_tools.experiments import experiment_trials
    from ldog_tools.experiments.experiment_config import ExperimentConfig
    from ldog_tools.experiments.experiment_trials import Trial, run_trial

    defaults = batch.default_controller_params
    monkeypatch.setattr(batch, "default_controller_params", lambda: defaults() | ROBUSTNESS_OFF)
    monkeypatch.setattr(experiment_trials, "trial_spec", _friction_as_then(experiment_trials.trial_spec))

    cfg = ExperimentConfig.load()
    cfg = replace(cfg, trial=replace(cfg.trial, servo="host"))
    got = run_trial(Trial("table1", "HG-PD", 105, height_cm=0.0), cfg, tmp_path, bags=False)
    numbers, want = got["numbers"], MAIN_BEFORE_THE_SERVO
    seen = {"outcome": got["outcome"], "ticks": got["ticks"], "sim_time_s": numbers["sim_time_s"]}
    assert seen == {k: want[k] for k in seen}
    assert numbers["foothold_error_mm_mean"] == pytest.approx(want["foothold_error_mm_mean"], rel=FOOTHOLD_RTOL)
    assert numbers["distance_m"] == pytest.approx(want["distance_m"], abs=FALL_DISTANCE_TOL)
