"""Controller safety: tilt latches damping, brief untrackable targets are ridden out, bad states refused."""

from __future__ import annotations

import numpy as np
import pytest
import ros_util
from ldog_msgs.msg import ControllerDiagnostics, RobotState, TorqueCommand

from ldog_common.robot_model import foot_positions
from ldog_common.task_space import TaskTarget
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from msg_defs import contract, convert

TIMEOUT = 60.0


def _state(robot):
    q = robot.q_nominal.copy()
    return q, np.zeros(contract.NV), np.tile([0.0, 0.0, robot.total_mass * 9.81 / 4], (4, 1))


def test_tilt_latches_a_damping_command(robot):
    ctrl = WholeBodyController(robot, ControllerConfig())
    q, v, f = _state(robot)
    assert ctrl.step(0.0, q, v, f).safety_state == "ok"
    tilted = q.copy()
    tilted[3:7] = [np.sin(0.5), 0.0, 0.0, np.cos(0.5)]  # 1 rad roll
    v = np.zeros(contract.NV)
    v[6:] = 1.0
    out = ctrl.step(0.002, tilted, v, f)
    assert out.safety_state == "tilt" and "tilt_limit" in out.safety_reason
    np.testing.assert_allclose(out.tau, -ctrl.config.damping_kd * v[6:])
    assert ctrl.step(0.004, q, v, f).safety_state == "tilt"  # latched, even when level again


def test_brief_untrackable_targets_hold_the_last_posture_then_stop(robot):
    """With ``nearest_reach`` off a target out of reach is untrackable (with it on, see below)."""
    ctrl = WholeBodyController(robot, ControllerConfig(nearest_reach=False), anchor_stance=False)
    q, v, f = _state(robot)
    good = ctrl.step(0.0, q, v, f)
    far = TaskTarget.standing(q[:3], foot_positions(robot, robot.data(), q) + [0.5, 0.0, 0.0])
    ctrl.target = lambda t, q, plan_time=None: far  # a target no leg can reach
    for k in range(ctrl.max_bad_target_ticks):
        out = ctrl.step(0.002 * (k + 1), q, v, f)
        assert out.safety_state == "ok"
        np.testing.assert_array_equal(out.q_d, good.q_d)
    assert ctrl.step(1.0, q, v, f).safety_state == "bad_plan"
    assert ctrl.bad_target_ticks == ctrl.max_bad_target_ticks


def test_a_target_out_of_reach_is_tracked_as_the_nearest_posture_by_default(robot):
    ctrl = WholeBodyController(robot, ControllerConfig(), anchor_stance=False)
    q, v, f = _state(robot)
    feet = foot_positions(robot, robot.data(), q)
    far = TaskTarget.standing(q[:3], feet + [0.5, 0.0, 0.0])
    ctrl.target = lambda t, q, plan_time=None: far
    outs = [ctrl.step(0.01 * (k + 1), q, v, f) for k in range(ctrl.max_bad_target_ticks + 2)]
    assert all(out.safety_state == "ok" for out in outs) and ctrl.bad_target_ticks == 0
    reached = foot_positions(robot, robot.data(), outs[-1].q_d)
    # every leg stretched forwards, towards its target: each foot ahead of where it stood
    assert np.all(reached[:, 0] > feet[:, 0] + 0.02), reached[:, 0] - feet[:, 0]


@pytest.mark.ros
@pytest.mark.slow
def test_controller_process_refuses_bad_states_and_keeps_answering(robot, tmp_path):
    domain = ros_util.fresh_domain_id()
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    probe = ros_util.GraphProbe(domain, "bad_state_source")
    commands: list[TorqueCommand] = []
    diags: list[ControllerDiagnostics] = []
    probe.subscribe(TorqueCommand, contract.TOPICS.torque_command, contract.sensor_qos(), commands.append)
    probe.subscribe(ControllerDiagnostics, contract.TOPICS.controller_diagnostics, contract.sensor_qos(), diags.append)
    pub = probe.publisher(RobotState, contract.TOPICS.robot_state, contract.sensor_qos())
    q, v, f = _state(robot)
    good = convert.robot_state_msg(7, 0.014, q, v, np.zeros(12), f, np.ones(4, bool), q[3:7], np.zeros(3),
                                   [0, 0, 9.81], q[:3], q[3:7])
    nan_q = q.copy()
    nan_q[9] = np.nan
    bad = convert.robot_state_msg(5, 0.010, nan_q, v, np.zeros(12), f, np.ones(4, bool), q[3:7], np.zeros(3),
                                  [0, 0, 9.81], q[:3], q[3:7])
    short = convert.robot_state_msg(6, 0.012, q, v, np.zeros(12), f, np.ones(4, bool), q[3:7], np.zeros(3),
                                    [0, 0, 9.81], q[:3], q[3:7])
    short.q = short.q[:10]
    try:
        spin = probe.spin

        def refused_nan() -> bool:
            pub.publish(bad)
            return "NaN/inf" in ros_util.log_text(ctrl)

        ros_util.wait_for(refused_nan, TIMEOUT, "the NaN state refused in the log", poll=spin, procs=(ctrl,))

        def answered_good() -> bool:
            pub.publish(short)
            pub.publish(good)
            return any(c.tick == 7 for c in commands)

        ros_util.wait_for(answered_good, TIMEOUT, "a command for the good state", poll=spin, procs=(ctrl,))
        assert {c.tick for c in commands} == {7}  # the NaN (5) and the short (6) state got no command
        assert all(np.all(np.isfinite(c.effort)) for c in commands)
        assert ctrl.poll() is None
        assert "refused robot state" in ros_util.log_text(ctrl)
        ros_util.wait_for(lambda: bool(diags), TIMEOUT, "the diagnostics of the good tick", poll=spin, procs=(ctrl,))
        assert diags[-1].tick == 7 and diags[-1].safety_state == "ok"
    finally:
        probe.close()
        assert ros_util.stop(ctrl) == 0
