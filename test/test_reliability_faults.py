"""Faults on real node processes: controller killed, sim killed, lossy/late link.

Independent references: the sim's safe-stop torque is recomputed from the recorded joint
velocities with the formula of ldog_sim/safe_stop.py (the applied torque of tick k is
in the state of tick k+1); tick continuity is read back from the recorder's bag; the relay's
own counts bound the misses the sim and controller report.
"""

from __future__ import annotations

import itertools
import json
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import ros_util
from diagnostic_msgs.msg import DiagnosticArray
from ldog_msgs.msg import ControllerDiagnostics, RobotState, SimStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ldog_sim.safe_stop import SafeStopParams, ramp_weight
from ldog_tools.faults.fault_relay import controller_remaps
from ldog_tools.faults.fault_report import record_row
from ldog_tools.recording.bag import BagReader, message_class
from msg_defs import contract, resources

pytestmark = [pytest.mark.ros, pytest.mark.reliability, pytest.mark.slow]
STARTUP_TIMEOUT = 90.0
HOST_PERIOD = 0.002
"""s: the ``servo: host`` tick (config/controller.yaml host_control_period)."""
SERVO_SETUPS = {
    # sim args, controller args, hold_controller args: host sends pure torques every 2 ms (the sim fades
    # the held torque per tick, checked against ldog_sim.safe_stop's formula); onboard sends servo commands at
    # 100 Hz (the servo fades the held command every physics step, checked by its bounds)
    "host": (["-p", f"control_period:={HOST_PERIOD}"], ["--ros-args", "-p", "servo:=host"], ["--torque"]),
    "onboard": ([], [], []),
}
EFFORT_LIMIT = 3.0
"""URDF effort limit of every joint (N m)."""
DAMPING_KD = resources.node_parameters("controller", "ldog_controller")["damping_kd"]
"""The controller's safety-state joint damping (N m s/rad, config/controller.yaml)."""
COMMAND_TIMEOUT = 0.2
"""The sim's command timeout in these runs (s, wall clock)."""
WARMUP_TICKS = 250
SAFE_TICKS_SEEN = 150
"""Ticks of safe stop watched before the controller is restarted."""
RESUMED_TICKS = 250
RESUME_STALLS = 2
"""Stalls (runs of missed commands) allowed over RESUMED_TICKS after a restarted controller took over. A
host stall of the new process longer than COMMAND_TIMEOUT costs one missed tick per timeout, and after the
sim's FREE_RUN_AFTER_MISSES a tick per control period until the controller answers again, so one stall
of a second misses tens of ticks. A lockstep loop that did not resume would miss every one of
RESUMED_TICKS; RESUMED_MISSES_LIMIT keeps that apart from a few stalls."""
RESUMED_MISSES_LIMIT = RESUMED_TICKS // 2
STAND_DRIFT = 0.01
"""A restarted controller holds the posture it finds within this body height (m) over RESUMED_TICKS. Under the
sim's damping-only safe stop LittleDog sits down: body 0.159 -> 0.048 m in ~0.45 s, joints up to 5 rad/s
(measured in-process with LittleDogSim and safe_torques); the new controller holds that posture, it does not
stand back up (that needs a stand-up behaviour in the controller core)."""
HERE = Path(__file__).parent
SIM_PERIOD = 0.01
"""s: config/sim.yaml control_period, the ``servo: onboard`` tick."""
MIN_CHECKED_SHARE = 0.8
PROBE_DEPTH = 1000
RECORDING_BYTES = 20_000
"""A bag this large holds flushed chunks of messages: the recorder is matched and writing."""
RECORDED = ["/ldog/robot_state", "/ldog/sim_status", "/diagnostics", "/ldog/controller_diagnostics"]
EXPECT = {"/ldog/robot_state": "ldog_msgs/msg/RobotState", "/ldog/sim_status": "ldog_msgs/msg/SimStatus",
          "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
          "/ldog/controller_diagnostics": "ldog_msgs/msg/ControllerDiagnostics"}


class LoopProbe(ros_util.GraphProbe):
    """Keeps every robot state by tick, the latest SimStatus, diagnostics by node."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "reliability_probe")
        self.states: dict[int, RobotState] = {}
        self.status: SimStatus | None = None
        self.statuses: dict[int, SimStatus] = {}
        self.diag: dict[str, list[dict[str, str]]] = {"ldog_sim": [], "ldog_controller": []}
        self.ctrl_diag: list[ControllerDiagnostics] = []
        qos = contract.sensor_qos()
        deep = QoSProfile(depth=PROBE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)  # a slow probe keeps them all
        self.subscribe(RobotState, contract.TOPICS.robot_state, deep, lambda m: self.states.__setitem__(m.tick, m))
        self.subscribe(SimStatus, contract.TOPICS.sim_status, deep, self._on_status)
        self.subscribe(DiagnosticArray, contract.TOPICS.diagnostics, qos, self._on_diag)
        self.subscribe(ControllerDiagnostics, contract.TOPICS.controller_diagnostics, qos, self.ctrl_diag.append)

    def _on_status(self, msg: SimStatus) -> None:
        self.status = msg
        self.statuses[msg.tick] = msg

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name in self.diag:
                self.diag[st.name].append({kv.key: kv.value for kv in st.values} | {"_message": st.message})

    @property
    def tick(self) -> int:
        return -1 if self.status is None else self.status.tick

    def last(self, node: str, key: str, default: str = "") -> str:
        return self.diag[node][-1].get(key, default) if self.diag[node] else default


def _recorder(out: Path, domain: int, log_dir: Path) -> ros_util.NodeProcess:
    argv = ["ldog_record", "--out", str(out), "--flush-period", "0.2", "--topics", *RECORDED]
    for topic, type_name in EXPECT.items():
        argv += ["--expect", f"{topic}={type_name}"]
    return ros_util.start(argv, domain, log_dir, "recorder")


def _bag_messages(out: Path) -> dict[str, list]:
    reader = BagReader(out)
    assert not reader.truncated and reader.warnings == [], reader.warnings
    got: dict[str, list] = {t: [] for t in RECORDED}
    for m in reader.messages():
        got[m.topic].append(deserialize_message(m.data, message_class(m.type)))
    return got


def _next_event(probe: LoopProbe) -> int:
    """The least ``command_timeouts`` count of the coming kill's safe stop (a stalled machine may have made some)."""
    probe.spin()
    return int(probe.last("ldog_sim", "command_timeouts", "0")) + 1


def _safe_stop_after(probe: LoopProbe, event: int, ticks: int, procs: tuple[ros_util.NodeProcess, ...]) -> int:
    """Wait until the sim's latest safe stop (number ``event`` or later) has lasted ``ticks``; its first tick.

    On a loaded machine a live controller can miss the timeout just before the kill: that safe
    stop ends when its late command comes, and the kill's own is a later one. So the latest safe
    stop counts, checked again after the wait.
    """
    def latest() -> int | None:
        stops = [d for d in probe.diag["ldog_sim"] if d["safe_stop"] == "true" and int(d["command_timeouts"]) >= event]
        return int(max(stops, key=lambda d: int(d["command_timeouts"]))["safe_since_tick"]) if stops else None

    since = None
    while since is None or latest() != since:
        ros_util.wait_for(lambda: latest() is not None, STARTUP_TIMEOUT, "the sim to notice the lost controller",
                          poll=probe.spin, procs=procs)
        since = latest()
        ros_util.wait_for(lambda s=since: probe.tick >= s + ticks, STARTUP_TIMEOUT,
                          "the sim to keep stepping in its safe stop", poll=probe.spin, procs=procs)
    return since


def _recording(out: Path) -> bool:
    """True once the recorder has flushed robot states to its bag (it is matched and writing them)."""
    return ros_util.flushed_count(out / f"{out.name}_0.mcap", contract.TOPICS.robot_state, RECORDING_BYTES) > 0


def _recorded_no_state(out: Path) -> bool:
    """True once the recorder has flushed a ControllerDiagnostics saying ``no_state``."""
    reader = ros_util.flushed(out / f"{out.name}_0.mcap")
    return reader is not None and any(
        deserialize_message(m.data, ControllerDiagnostics).safety_state == "no_state"
        for m in reader.messages([contract.TOPICS.controller_diagnostics]))


def _tau(state: RobotState) -> np.ndarray:
    return np.array(state.tau_measured)


def _held_command(states: dict[int, RobotState], since: int, params: SafeStopParams,
                  period: float = HOST_PERIOD) -> np.ndarray:
    """The command the sim holds when it stops safely at tick ``since``.

    It is the torque in states ``since`` and ``since + 1`` (w = 1 at the first safe tick). If the probe
    missed both, it is solved from the first later tick k whose states k and k + 1 arrived, by inverting
    tau(k + 1) = w held + (1 - w) damping (w > 0 within the ramp); that tick then checks nothing, the
    others are checked against it.
    """
    for k in (since, since + 1):
        if k in states:
            return _tau(states[k])
    for k in range(since + 1, since + int(params.safe_ramp_time / period)):
        if k in states and k + 1 in states:
            w = ramp_weight((k - since) * period, params.safe_ramp_time)
            damping = np.clip(-params.safe_damping_kd * np.array(states[k].v[6:]), -params.safe_torque_limit,
                              params.safe_torque_limit)
            return (_tau(states[k + 1]) - (1 - w) * damping) / w
    raise AssertionError(f"no state of the safe ramp from tick {since} arrived at the probe")


def _check_safe_stop(states: dict[int, RobotState], since: int, n: int, params: SafeStopParams,
                     period: float = HOST_PERIOD) -> tuple[float, float, int]:
    """The safe stop, tick by tick, against the formula (the torque of tick k is in state k+1).

    A probe on a loaded machine may miss a state (its subscription's reliable keep-last history is
    only contract.SENSOR_QOS_DEPTH deep): ticks whose state k or k+1 did not arrive are not checked,
    but at least MIN_CHECKED_SHARE of them must be. Returns (largest per-tick change, largest
    |tau| after the ramp, ticks checked).
    """
    held = _held_command(states, since, params, period)
    worst_step, worst_after_ramp, checked = 0.0, 0.0, 0
    for k in range(since, since + n):
        if k not in states or k + 1 not in states:
            continue
        checked += 1
        elapsed = (k - since) * period
        w = ramp_weight(elapsed, params.safe_ramp_time)
        damping = np.clip(-params.safe_damping_kd * np.array(states[k].v[6:]), -params.safe_torque_limit,
                          params.safe_torque_limit)
        applied = _tau(states[k + 1])
        np.testing.assert_allclose(applied, w * held + (1 - w) * damping, atol=1e-12, err_msg=f"tick {k}")
        # tau(k+1) damps v(k) and tau(k) damped v(k-1): the damping part changes by kd |v(k) - v(k-1)| at most
        dv = (np.abs(np.array(states[k].v[6:]) - np.array(states[k - 1].v[6:])).max() if k - 1 in states
              else np.inf if k > since else 0.0)  # at k = since both torques are the held command
        bound = period / params.safe_ramp_time * (np.abs(held).max() + params.safe_torque_limit) \
            + params.safe_damping_kd * dv + 1e-12
        step = np.abs(applied - _tau(states[k])).max()
        assert step <= bound, dict(tick=k, since=since, w=w, step=step, bound=bound, dv=dv, held=held.tolist(),
                                   tau_k=_tau(states[k]).tolist(), tau_k1=applied.tolist())
        worst_step = max(worst_step, step)
        if elapsed > params.safe_ramp_time:
            worst_after_ramp = max(worst_after_ramp, np.abs(applied).max())
    assert worst_after_ramp <= params.safe_torque_limit
    assert checked >= MIN_CHECKED_SHARE * n, f"only {checked} of {n} safe ticks arrived at the probe"
    return worst_step, worst_after_ramp, checked


def check_controller_torques(diags: list[ControllerDiagnostics], states: dict[int, RobotState]) -> tuple[int, int]:
    """Each diagnostics' ``tau_total`` against its unclamped value clipped at ±EFFORT_LIMIT: the sum of its
    terms (eq. 6) or, in a safety state (no terms), the damping −kd q̇ of its tick's state (ticks whose state
    is not in ``states`` are skipped). Returns (ticks checked, joint values clamped)."""
    checked, clamped = 0, 0
    for d in diags:
        if len(d.tau_feedforward) == contract.NUM_JOINTS:
            raw = (np.array(d.tau_feedforward) + np.array(d.tau_feedback_p) + np.array(d.tau_feedback_d)
                   + np.array(d.tau_force))
        elif d.tick in states:
            raw = -DAMPING_KD * np.array(states[d.tick].v[6:])
        else:
            continue
        np.testing.assert_allclose(d.tau_total, np.clip(raw, -EFFORT_LIMIT, EFFORT_LIMIT), rtol=0.0, atol=1e-12,
                                   err_msg=f"tick {d.tick} ({d.safety_state})")
        checked += 1
        clamped += int(np.count_nonzero(np.abs(raw) > EFFORT_LIMIT))
    return checked, clamped


def _check_servo_fade(statuses: dict[int, SimStatus], since: int, n: int, params: SafeStopParams,
                      period: float) -> tuple[float, float, int]:
    """The servo's safe stop, from what it reports it applied (SimStatus, tick means; tick k's torque is in
    the status of tick k+1): once the ramp is over, no feed-forward and no force term, and pure damping
    within the safe torque limit (the servo's clamp at the effort limit: test_servo_core). Returns (largest
    per-tick change, largest |tau| after the ramp, ticks checked)."""
    worst_step, worst_after_ramp, checked = 0.0, 0.0, 0
    for k in range(since, since + n):
        if k + 1 not in statuses:
            continue
        st = statuses[k + 1]
        applied = np.array(st.tau_applied)
        assert applied.shape == (contract.NUM_JOINTS,), f"tick {k}: no servo split in SimStatus"
        checked += 1
        if k in statuses and len(statuses[k].tau_applied):
            worst_step = max(worst_step, float(np.abs(applied - np.array(statuses[k].tau_applied)).max()))
        if (k - since) * period > params.safe_ramp_time:  # the whole tick is past the ramp
            np.testing.assert_array_equal(np.abs(st.tau_servo_feedforward), 0.0, err_msg=f"tick {k}")
            np.testing.assert_array_equal(np.abs(st.tau_servo_force), 0.0, err_msg=f"tick {k}")
            np.testing.assert_allclose(st.tau_servo_pd, applied, atol=1e-12, err_msg=f"tick {k}")
            worst_after_ramp = max(worst_after_ramp, float(np.abs(applied).max()))
    assert worst_after_ramp <= params.safe_torque_limit + 1e-12
    assert checked >= MIN_CHECKED_SHARE * n, f"only {checked} of {n} safe ticks arrived at the probe"
    return worst_step, worst_after_ramp, checked


def _check_stop(probe: LoopProbe, servo: str, since: int, n: int, params: SafeStopParams) -> tuple[float, float, int]:
    if servo == "host":
        return _check_safe_stop(probe.states, since, n, params, HOST_PERIOD)
    return _check_servo_fade(probe.statuses, since, n, params, SIM_PERIOD)


def _stalls(statuses: dict[int, SimStatus], first: int, last: int) -> int:
    """Runs of consecutive ticks after ``first`` up to ``last`` whose SimStatus counts a newly missed command."""
    ticks = [k for k in sorted(statuses) if first <= k <= last]
    missing = [statuses[b].missed_commands > statuses[a].missed_commands for a, b in itertools.pairwise(ticks)]
    return sum(1 for k, m in enumerate(missing) if m and (k == 0 or not missing[k - 1]))


def _z_at(states: dict[int, RobotState], tick: int) -> float:
    """Body height (motion capture) at ``tick`` or the first later tick the probe received."""
    return states[min(k for k in states if k >= tick)].mocap_pose[2]


@pytest.mark.parametrize("servo", list(SERVO_SETUPS))
def test_controller_sigkill_gives_a_safe_stop_and_a_restarted_controller_takes_over(tmp_path, servo):
    domain = ros_util.fresh_domain_id()
    params = SafeStopParams()
    sim_args, ctrl_args, _ = SERVO_SETUPS[servo]
    out = tmp_path / "bag"
    rec = _recorder(out, domain, tmp_path)
    probe = LoopProbe(domain)
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", f"command_timeout:={COMMAND_TIMEOUT}", *sim_args], domain,
                         tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller", *ctrl_args], domain, tmp_path, "controller")
    ctrl2 = None
    try:
        ros_util.wait_for(lambda: probe.tick >= WARMUP_TICKS and _recording(out), STARTUP_TIMEOUT,
                          "the controller in charge and the recorder taking states", poll=probe.spin,
                          procs=(sim, ctrl, rec))
        event = _next_event(probe)
        ctrl.kill()
        killed = time.monotonic()
        ros_util.wait_for(lambda: int(probe.last("ldog_sim", "command_timeouts", "0")) >= event, STARTUP_TIMEOUT,
                          "the sim to notice the lost controller", poll=probe.spin, procs=(sim, rec))
        noticed = time.monotonic() - killed
        since = _safe_stop_after(probe, event, SAFE_TICKS_SEEN, (sim, rec))
        ctrl2 = ros_util.start(["ldog_controller", *ctrl_args], domain, tmp_path, "controller2")
        ros_util.wait_for(lambda: probe.last("ldog_sim", "safe_stop") == "false" and probe.ctrl_diag
                          and probe.ctrl_diag[-1].tick > since + SAFE_TICKS_SEEN, STARTUP_TIMEOUT,
                          "the restarted controller to take over", poll=probe.spin, procs=(sim, ctrl2, rec))
        resumed = probe.ctrl_diag[-1].tick
        missed_at_resume, counted_from = probe.status.missed_commands, probe.status.tick
        # the states themselves, not only the status: a SimStatus of a tick can arrive before its RobotState
        ros_util.wait_for(lambda: max(probe.states, default=-1) >= resumed + RESUMED_TICKS, STARTUP_TIMEOUT,
                          "ticks after the restart",
                          poll=probe.spin, procs=(sim, ctrl2, rec))
        missed_after = probe.status.missed_commands - missed_at_resume
        stalls = _stalls(probe.statuses, counted_from, resumed + RESUMED_TICKS)
        assert missed_after < RESUMED_MISSES_LIMIT and stalls <= RESUME_STALLS, \
            f"lockstep did not resume cleanly: {missed_after} missed in {stalls} stalls"
        assert rec.stop() == 0
    finally:
        probe.close()
        for p in (ctrl2, ctrl, sim, rec):
            if p is not None:
                p.stop()
    log = ros_util.log_text(sim)
    assert "controller lost" in log and "controller back" in log

    worst_step, worst_after_ramp, n_checked = _check_stop(probe, servo, since, SAFE_TICKS_SEEN, params)
    z = {k: _z_at(probe.states, k) for k in (resumed, resumed + RESUMED_TICKS)}
    print(f"servo {servo}: controller kill: noticed after {noticed:.2f} s (timeout {COMMAND_TIMEOUT} s), "
          f"safe stop from tick {since}, max |dtau|/tick {worst_step:.3f} N m, "
          f"max |tau| after ramp {worst_after_ramp:.3f} N m; "
          f"resumed at tick {resumed} ({missed_after} missed in {stalls} stalls over {RESUMED_TICKS} ticks), "
          f"body z {z[resumed]:.4f} -> {z[resumed + RESUMED_TICKS]:.4f} m")
    # how soon the loss is noticed is reported, not asserted (a timing goal on a shared machine); asserted:
    # the sim waited its full command timeout before it stopped safely
    age = float(re.search(r"controller lost: no command for tick \d+ for ([0-9.]+) s", log).group(1))
    assert COMMAND_TIMEOUT <= age
    assert abs(z[resumed + RESUMED_TICKS] - z[resumed]) < STAND_DRIFT

    # the bag: closed cleanly, every tick once (tick 0 may repeat while waiting), the event recorded
    bag = _bag_messages(out)
    ticks = [m.tick for m in bag["/ldog/robot_state"]]
    first, last = ticks[0], ticks[-1]  # DDS matching on a loaded machine may start the bag after tick 0
    assert sorted(set(ticks)) == list(range(first, last + 1)) and ticks == sorted(ticks)
    assert first < since and last >= resumed + RESUMED_TICKS  # the whole fault is in the bag
    lost = sum(1 for k in range(first, last + 1) if k not in set(ticks))
    sim_diag = [{kv.key: kv.value for kv in st.values} for a in bag["/diagnostics"] for st in a.status
                if st.name == "ldog_sim"]
    assert any(d["safe_stop"] == "true" and d["safe_since_tick"] == str(since) for d in sim_diag)
    assert max(s.missed_commands for s in bag["/ldog/sim_status"]) >= SAFE_TICKS_SEEN
    record_row(f"controller SIGKILL mid-stand (servo: {servo})", 1, 1, lost,
               f"noticed {noticed:.2f} s, max dtau {worst_step:.3f} N m/tick, {n_checked} safe ticks checked")


@pytest.mark.parametrize("servo", list(SERVO_SETUPS))
def test_realtime_sim_also_stops_safely_when_its_controller_dies(tmp_path, servo):
    domain = ros_util.fresh_domain_id()
    params = SafeStopParams()
    sim_args, _, hold_args = SERVO_SETUPS[servo]
    probe = LoopProbe(domain)
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", "mode:=realtime", "-p",
                          f"command_timeout:={COMMAND_TIMEOUT}", *sim_args], domain, tmp_path, "sim_rt")
    ctrl = ros_util.start([sys.executable, str(HERE / "hold_controller.py"), *hold_args], domain, tmp_path,
                          "hold_rt")
    try:
        ros_util.wait_for(lambda: probe.tick >= WARMUP_TICKS, STARTUP_TIMEOUT, "real-time ticks", poll=probe.spin,
                          procs=(sim, ctrl))
        event = _next_event(probe)
        ctrl.kill()
        since = _safe_stop_after(probe, event, SAFE_TICKS_SEEN + 1, (sim,))
    finally:
        probe.close()
        ctrl.stop()
        sim.stop()
    worst_step, worst_after_ramp, _ = _check_stop(probe, servo, since, SAFE_TICKS_SEEN, params)
    print(f"servo {servo}: real-time controller kill: safe stop from tick {since}, "
          f"max |dtau|/tick {worst_step:.3f} N m, max |tau| after ramp {worst_after_ramp:.3f} N m")
    record_row(f"controller SIGKILL, real-time sim (servo: {servo})", 1, 1, 0, f"max dtau {worst_step:.3f} N m/tick")


def test_sim_sigkill_puts_the_controller_in_its_safe_state_and_the_bag_closes(tmp_path):
    domain = ros_util.fresh_domain_id()
    out = tmp_path / "bag"
    rec = _recorder(out, domain, tmp_path)
    probe = LoopProbe(domain)
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    try:
        ros_util.wait_for(lambda: probe.tick >= WARMUP_TICKS and _recording(out), STARTUP_TIMEOUT,
                          "a running loop, recorded", poll=probe.spin, procs=(sim, ctrl, rec))
        sim.kill()
        killed = time.monotonic()
        ros_util.wait_for(lambda: probe.ctrl_diag and probe.ctrl_diag[-1].safety_state == "no_state",
                          STARTUP_TIMEOUT, "the controller's safe state", poll=probe.spin, procs=(ctrl, rec))
        noticed = time.monotonic() - killed
        ros_util.wait_for(lambda: probe.last("ldog_controller", "safety_state") == "no_state", STARTUP_TIMEOUT,
                          "no_state on /diagnostics", poll=probe.spin, procs=(ctrl, rec))
        safe = probe.ctrl_diag[-1]
        assert int(probe.last("ldog_controller", "stale_events", "0")) >= 1
        assert "no robot state" in safe.safety_reason
        assert ctrl.poll() is None  # still alive, waiting for a sim
        # the recorder gets the no_state diagnostics after the probe did: stop it once it has flushed one
        ros_util.wait_for(lambda: _recorded_no_state(out), STARTUP_TIMEOUT, "no_state in the bag",
                          poll=probe.spin, procs=(ctrl, rec))
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=30) == 0
    finally:
        probe.close()
        for p in (ctrl, sim, rec):
            p.stop()
    bag = _bag_messages(out)
    ticks = sorted({m.tick for m in bag["/ldog/robot_state"]})
    assert ticks == list(range(ticks[0], ticks[-1] + 1)) and ticks[-1] >= WARMUP_TICKS
    assert any(d.safety_state == "no_state" for d in bag["/ldog/controller_diagnostics"])
    # the no_state command damps the joint rates of the last state the controller had (its tick)
    states = probe.states | {m.tick: m for m in bag["/ldog/robot_state"]}
    assert safe.tick in states, f"the state of tick {safe.tick} is neither in the bag nor at the probe"
    assert check_controller_torques([safe], states)[0] == 1
    assert "no robot state" in ros_util.log_text(ctrl)
    print(f"sim kill: controller safe after {noticed:.2f} s (state_timeout 0.5 s); bag closed with "
          f"{len(bag['/ldog/robot_state'])} states")
    record_row("sim SIGKILL", 1, 1, 0, f"controller no_state after {noticed:.2f} s, bag closed")


LOSSY_TICKS = 400
LOSSY_COMMAND_TIMEOUT = 0.2
"""Long enough that relay delays (<= 10 ms) plus a loaded machine's scheduling never time out."""


@pytest.mark.parametrize("drop,delay", [(0.1, (1, 5)),
                                        pytest.param(0.2, (5, 5), marks=[pytest.mark.soak, pytest.mark.slow],
                                                     id="drop20-delay5")])
def test_lossy_late_link_degrades_gracefully(tmp_path, drop, delay):
    domain = ros_util.fresh_domain_id()
    ticks = LOSSY_TICKS
    stats_path = tmp_path / "relay.json"
    probe = LoopProbe(domain)
    sim = ros_util.start(["ldog_sim", "--ros-args", "-p", f"command_timeout:={LOSSY_COMMAND_TIMEOUT}"], domain,
                         tmp_path, "sim")
    relay = ros_util.start(["ldog_fault_relay", "--drop", str(drop), "--delay-min", str(delay[0]),
                            "--delay-max", str(delay[1]), "--seed", "7", "--stats", str(stats_path)],
                           domain, tmp_path, "relay")
    ctrl = ros_util.start(["ldog_controller", "--ros-args", *controller_remaps()], domain, tmp_path, "controller")
    try:
        ros_util.wait_for(lambda: probe.tick >= ticks and probe.last("ldog_controller", "ticks", "0") != "0",
                          STARTUP_TIMEOUT * 2, f"{ticks} ticks over the lossy link", poll=probe.spin,
                          procs=(sim, relay, ctrl))
        ros_util.wait_for(lambda: int(probe.last("ldog_controller", "ticks", "0")) >= ticks // 2, STARTUP_TIMEOUT,
                          "controller diagnostics", poll=probe.spin, procs=(sim, relay, ctrl))
        status, cdiag, sdiag = probe.status, probe.diag["ldog_controller"][-1], probe.diag["ldog_sim"][-1]
    finally:
        probe.close()
        ctrl.stop()
        relay.stop()
        sim.stop()
    relay_stats = json.loads(stats_path.read_text())
    dropped = relay_stats["state"]["dropped"] + relay_stats["command"]["dropped"]
    applied = np.array([s.tau_measured for s in probe.states.values()])
    checked, clamped = check_controller_torques(probe.ctrl_diag, probe.states)
    print(f"lossy link drop={drop} delay={delay}: relay {relay_stats}; sim missed {status.missed_commands}, "
          f"timeouts {sdiag['command_timeouts']}; controller missed_states {cdiag['missed_states']}, "
          f"old_states {cdiag['old_states']}; body z {status.base_pose_truth.position.z:.3f} m; "
          f"{checked} of {len(probe.ctrl_diag)} commands checked, {clamped} joint torques clamped")
    assert dropped > 0
    assert checked >= MIN_CHECKED_SHARE * len(probe.ctrl_diag) > 0
    assert np.all(np.isfinite(applied))  # the sim's clamp at the effort limit: test_sim_core
    assert 0 < int(sdiag["command_timeouts"]) <= dropped
    assert int(cdiag["missed_states"]) > 0
    assert not status.fallen and status.base_pose_truth.position.z > 0.12
    record_row(f"message loss {drop:.0%} + delay {delay[0]}-{delay[1]} ticks", 1, 1, dropped,
               f"sim timeouts {sdiag['command_timeouts']}, controller missed_states {cdiag['missed_states']}")
