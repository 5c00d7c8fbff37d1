"""The simulator node as a real process, driven in lockstep by a controller process."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import numpy as np
import pytest
import ros_util
from ldog_msgs.msg import SimStatus, TorqueCommand

from msg_defs import contract, convert
from msg_defs.resources import node_parameters

pytestmark = pytest.mark.ros
HOLD_SECONDS = 2.0
CONTROL_PERIOD = node_parameters("sim", "ldog_sim")["control_period"]
"""The sim node's tick (config/sim.yaml), s."""
EFFORT_LIMIT = 3.0
"""N m, every LittleDog joint (URDF): the hold's torques stay well inside it, so nothing is clamped."""
STARTUP_TIMEOUT = 60.0
HERE = Path(__file__).parent
REALTIME_WINDOW = 2.0
REALTIME_MIN_FRACTION, REALTIME_MAX_FRACTION = 0.3, 1.1
"""A loaded 2-core machine may not keep up with 500 Hz; it must never run faster than real time."""


class Observer(ros_util.GraphProbe):
    """Keeps the latest SimStatus; can send torque commands."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "observer")
        self.status: SimStatus | None = None
        self.subscribe(SimStatus, contract.TOPICS.sim_status, contract.sensor_qos(), self._on_status)
        self.cmd_pub = self.publisher(TorqueCommand, contract.TOPICS.torque_command, contract.sensor_qos())

    def _on_status(self, msg: SimStatus) -> None:
        self.status = msg


@pytest.fixture
def domain():
    return ros_util.fresh_domain_id()


def test_sim_stands_in_lockstep_with_a_controller_process(domain, tmp_path):
    ticks = round(HOLD_SECONDS / CONTROL_PERIOD)
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start([sys.executable, str(HERE / "hold_controller.py")], domain, tmp_path, "controller")
    obs = Observer(domain)
    try:
        ros_util.wait_for(lambda: obs.status is not None and obs.status.tick >= ticks, STARTUP_TIMEOUT,
                          f"{ticks} lockstep ticks", poll=obs.spin, procs=(sim, ctrl))
        status = obs.status
        assert status.missed_commands == 0, ros_util.log_text(sim)[-2000:]
        assert status.rejected_commands == 0
        assert not status.fallen
        assert status.base_pose_truth.position.z > 0.14
        # the servo's split: hold_controller sends q_ref, kp, kd and no feed-forward or force gain,
        # so everything applied is the servo's PD term (unclamped: the hold needs far less than the limit)
        split = convert.servo_split_from_msg(status)
        assert split is not None
        assert np.all(split.feedforward == 0.0) and np.all(split.force == 0.0)
        assert np.abs(split.applied).max() < EFFORT_LIMIT
        np.testing.assert_allclose(split.applied, split.pd, rtol=0, atol=1e-12)
        assert np.abs(split.pd).max() > 0.01  # the legs carry the body
    finally:
        obs.close()
        ros_util.stop(ctrl)
        assert ros_util.stop(sim) == 0


def test_sim_exits_by_itself_when_its_duration_has_run(domain, tmp_path):
    duration = 0.2
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", f"duration:={duration}"], domain, tmp_path, "sim")
    ctrl = ros_util.start([sys.executable, str(HERE / "hold_controller.py")], domain, tmp_path, "controller")
    try:
        assert sim.wait(timeout=STARTUP_TIMEOUT) == 0
        assert f"stopping at tick {round(duration / CONTROL_PERIOD)} " in ros_util.log_text(sim)
    finally:
        ros_util.stop(ctrl)
        ros_util.stop(sim)


def test_bad_commands_are_refused_and_counted(domain, tmp_path):
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", "command_timeout:=0.05"], domain, tmp_path, "sim")
    obs = Observer(domain)
    try:
        ros_util.wait_for(lambda: obs.status is not None, STARTUP_TIMEOUT, "the first SimStatus", poll=obs.spin,
                          procs=(sim,))
        nan_cmd = convert.torque_command(0, 0.0, np.full(12, np.nan))
        short_cmd = convert.torque_command(0, 0.0, np.zeros(12))
        short_cmd.effort = [0.0] * 5
        bad_names = convert.torque_command(0, 0.0, np.zeros(12))
        bad_names.joint_names = ["tail", *bad_names.joint_names[1:]]
        cases = ((nan_cmd, "NaN/inf"), (short_cmd, "expected 12"), (bad_names, "unknown ['tail']"))
        for count, (cmd, text) in enumerate(cases, start=1):

            def refused(cmd=cmd, count=count) -> bool:
                obs.cmd_pub.publish(cmd)
                return obs.status.rejected_commands >= count

            ros_util.wait_for(refused, STARTUP_TIMEOUT, f"rejection of a command with {text}", poll=obs.spin,
                              procs=(sim,))
            ros_util.wait_for(lambda text=text: text in obs.status.last_rejection, STARTUP_TIMEOUT,
                              f"the reason {text!r} in SimStatus", poll=obs.spin, procs=(sim,))
        assert sim.poll() is None  # still alive
        assert "rejected torque command" in ros_util.log_text(sim)
    finally:
        obs.close()
        assert ros_util.stop(sim) == 0


def test_realtime_mode_steps_on_wall_clock_with_the_latest_command(domain, tmp_path):
    """Real-time: the sim does not wait; sim time follows wall time and the robot stands."""
    import time

    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", "mode:=realtime"], domain, tmp_path, "sim_rt")
    ctrl = ros_util.start([sys.executable, str(HERE / "hold_controller.py")], domain, tmp_path, "controller_rt")
    obs = Observer(domain)
    try:
        ros_util.wait_for(lambda: obs.status is not None and obs.status.tick > 0, STARTUP_TIMEOUT,
                          "the first real-time tick", poll=obs.spin, procs=(sim, ctrl))
        tick0, wall0 = obs.status.tick, time.monotonic()
        ros_util.wait_for(lambda: time.monotonic() - wall0 > REALTIME_WINDOW, REALTIME_WINDOW * 3,
                          "a real-time window", poll=obs.spin, procs=(sim, ctrl))
        rate = (obs.status.tick - tick0) / (time.monotonic() - wall0)
        print(f"real-time: {rate:.0f} ticks/s of wall time (nominal {1 / CONTROL_PERIOD:.0f})")
        assert REALTIME_MIN_FRACTION / CONTROL_PERIOD < rate < REALTIME_MAX_FRACTION / CONTROL_PERIOD
        assert not obs.status.fallen and obs.status.base_pose_truth.position.z > 0.14
    finally:
        obs.close()
        ros_util.stop(ctrl)
        ros_util.stop(sim)


def test_ctrl_c_mid_walk_ends_each_node_with_its_summary_and_exit_0(domain, tmp_path):
    """SIGINT (Ctrl-C) while the lockstep loop runs: the sim finishes the tick under way, prints its
    summary line and exits 0, without an error from a publish on a shut-down context; then the
    controller the same."""
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    try:
        obs = Observer(domain)
        try:
            ros_util.wait_for(lambda: obs.status is not None and obs.status.tick >= round(1.0 / CONTROL_PERIOD),
                              STARTUP_TIMEOUT, "1 s of lockstep ticks", poll=obs.spin, procs=(sim, ctrl))
        finally:
            obs.close()
        for proc, summary in ((sim, "stopping at tick"), (ctrl, "stopping after")):
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=STARTUP_TIMEOUT)
            log = ros_util.log_text(proc)
            assert code == 0, log[-3000:]
            assert summary in log, log[-3000:]
            for bad in ("FATAL", "Traceback", "context is invalid"):
                assert bad not in log, log[-3000:]
    finally:  # a failed check leaves no process behind
        ros_util.stop(ctrl)
        ros_util.stop(sim)
