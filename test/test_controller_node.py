"""Sim + controller as separate processes in lockstep: stand and follow a body sway.

The sway is y_d(t) = y0 + A sin(2 pi t / T) from the controller's first tick; the error is
measured against the simulator's ground-truth base pose (SimStatus), not against anything
the controller reports.
"""

from __future__ import annotations

import numpy as np
import pytest
import ros_util
from ldog_msgs.msg import ControllerDiagnostics, SimStatus

from ldog_tools.bringup.walk import controller_config
from msg_defs import contract

pytestmark = [pytest.mark.ros, pytest.mark.slow]
SWAY_AMPLITUDE = 0.02
SWAY_PERIOD = 2.0
DURATION = 5.0
SERVO = "host"
"""The sway runs with the host computing the whole torque, the setting its limits were measured with
(with ``onboard`` and its stiffer gains LG-PD follows the sway about as well as LG-F/ID)."""
CONTROL_PERIOD = controller_config("LG-F/ID", SERVO).control_period
"""The setting's host tick (config/controller.yaml), s; the sim is run at the same."""
SETTLE = 1.0
"""The first second (transient from rest) is left out of the RMS."""
TIMEOUT = 120.0
START_Y = 0.0
"""The sim's default start_y: the body starts there, at rest."""
LG_FID_RMS_LIMIT = 0.008
"""LG-F/ID must follow the 2 cm sway within 8 mm RMS (measured in-process: 4.0 mm)."""
PD_WORSE_FACTOR = 2.0
LISTENER_DEPTH = 5000
"""Keep-last depth of the late listener's subscriptions: more ticks than run before it spins."""
"""LG-PD's RMS error must be at least this many times LG-F/ID's."""


class Recorder(ros_util.GraphProbe):
    """Keeps the ground-truth body y/z of every tick and the controller diagnostics."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "sway_observer")
        self.truth: dict[int, tuple[float, float]] = {}
        self.missed = 0
        self.diag: list[ControllerDiagnostics] = []
        # deep histories: at the 100 Hz host tick the lockstep loop outruns this observer's spinning
        self.subscribe(SimStatus, contract.TOPICS.sim_status, contract.sensor_qos(LISTENER_DEPTH), self._on_status)
        self.subscribe(ControllerDiagnostics, contract.TOPICS.controller_diagnostics,
                       contract.sensor_qos(LISTENER_DEPTH),
                       self.diag.append)

    def _on_status(self, msg: SimStatus) -> None:
        self.truth[msg.tick] = (msg.base_pose_truth.position.y, msg.base_pose_truth.position.z)
        self.missed = msg.missed_commands


def _sway_run(variant: str, tmp_path) -> tuple[float, float, int, list]:
    """(RMS sway error, min body height, missed ticks, diagnostics) of one 5 s run."""
    domain = ros_util.fresh_domain_id()
    ticks = round(DURATION / CONTROL_PERIOD)
    rec = Recorder(domain)
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", f"control_period:={CONTROL_PERIOD}"], domain, tmp_path,
                         f"sim_{variant.replace('/', '')}")
    # the loop starts once this observer's diagnostics subscription is matched (the sim takes the commands):
    # at the 100 Hz host tick the lockstep loop would otherwise run ahead of the DDS discovery
    ctrl = ros_util.start(["ldog_controller", "--ros-args", "-p", f"variant:={variant}", "-p",
                           f"sway_amplitude:={SWAY_AMPLITUDE}", "-p", f"sway_period:={SWAY_PERIOD}", "-p",
                           "wait_for_subscribers:=1", "-p", f"servo:={SERVO}"], domain, tmp_path,
                          f"ctrl_{variant.replace('/', '')}")
    try:
        ros_util.wait_for(lambda: max(rec.truth, default=-1) >= ticks, TIMEOUT, f"{ticks} ticks of {variant}",
                          poll=rec.spin, procs=(sim, ctrl))
        missed = rec.missed
    finally:
        ros_util.stop(ctrl)
        ros_util.stop(sim)
        rec.close()
    k = np.array([i for i in sorted(rec.truth) if i <= ticks])
    y = np.array([rec.truth[i][0] for i in k])
    z = np.array([rec.truth[i][1] for i in k])
    t = k * CONTROL_PERIOD
    y_d = START_Y + SWAY_AMPLITUDE * np.sin(2 * np.pi * t / SWAY_PERIOD)
    keep = t >= SETTLE
    return float(np.sqrt(np.mean((y - y_d)[keep] ** 2))), float(z.min()), missed, rec.diag


def test_lg_fid_follows_a_body_sway_and_lg_pd_does_worse(tmp_path):
    rms_fid, z_fid, missed, diag = _sway_run("LG-F/ID", tmp_path)
    rms_pd, z_pd, _, _ = _sway_run("LG-PD", tmp_path)
    print(f"sway RMS error: LG-F/ID {1000 * rms_fid:.2f} mm, LG-PD {1000 * rms_pd:.2f} mm; "
          f"min body height {z_fid:.3f} / {z_pd:.3f} m")
    assert missed == 0
    assert z_fid > 0.14  # stood the whole time
    assert rms_fid < LG_FID_RMS_LIMIT
    assert rms_pd > PD_WORSE_FACTOR * rms_fid
    ok = [d for d in diag if d.safety_state == "ok"]
    assert len(ok) > 0.9 * len(diag) and all(d.id_assumptions_ok for d in ok)
    # the diagnostics explain the torque: the terms add up to the total (before clamping)
    d = ok[len(ok) // 2]
    parts = (np.array(d.tau_feedforward) + np.array(d.tau_feedback_p) + np.array(d.tau_feedback_d)
             + np.array(d.tau_force))
    np.testing.assert_allclose(np.clip(parts, -3.0, 3.0), d.tau_total, atol=1e-9)


def test_controller_waits_for_its_subscribers_and_then_answers_the_held_tick(tmp_path):
    """``wait_for_subscribers:=3``: with only the sim on the commands, no answer (the lockstep sim
    holds tick 0); once a listener adds two subscriptions to each, the loop starts at tick 0."""
    from ldog_msgs.msg import TorqueCommand
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    domain = ros_util.fresh_domain_id()
    rec = Recorder(domain)  # diagnostics: 1 subscriber
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim_wait")
    ctrl = ros_util.start(["ldog_controller", "--ros-args", "-p", "wait_for_subscribers:=3"], domain, tmp_path,
                          "ctrl_wait")
    listener = None
    try:
        ros_util.wait_for(lambda: "waiting for 3 subscribers" in ros_util.log_text(ctrl), TIMEOUT,
                          "the controller waiting for subscribers", poll=rec.spin, procs=(sim, ctrl))
        assert not rec.diag and max(rec.truth, default=0) == 0  # nothing answered, tick 0 held
        listener = ros_util.GraphProbe(domain, "late_listener")
        commands: list[TorqueCommand] = []
        diags: list[ControllerDiagnostics] = []
        # a history deep enough for every tick until the test has spun (the contract's depth of 10
        # overflowed in a clean-clone run: the first command seen was tick 26)
        deep = QoSProfile(depth=LISTENER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        for _ in range(2):  # commands: sim + 2; diagnostics: observer + 2
            listener.subscribe(TorqueCommand, contract.TOPICS.torque_command, deep, commands.append)
            listener.subscribe(ControllerDiagnostics, contract.TOPICS.controller_diagnostics, deep, diags.append)

        def spin_both() -> None:
            rec.spin()
            listener.spin()

        # the listener's callbacks run one per spin, so it is still draining when the observer has
        # seen 100 ticks: wait for both
        ros_util.wait_for(lambda: max(rec.truth, default=0) > 100 and commands and diags, TIMEOUT,
                          "the loop running and the listener receiving", poll=spin_both, procs=(sim, ctrl))
    finally:
        ros_util.stop(ctrl)
        ros_util.stop(sim)
        rec.close()
        if listener is not None:
            listener.close()
    assert min(c.tick for c in commands) == 0 and min(d.tick for d in diags) == 0
