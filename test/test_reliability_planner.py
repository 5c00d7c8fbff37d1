"""Planner restarted mid-walk: the controller keeps its last valid plan, a replan is picked up.

Real processes: sim (lockstep), controller, planner. The planner is SIGKILLed while the robot
walks its plan; the controller must go on tracking that plan (its plan time keeps rising, its
safety state stays ``ok``). A restarted planner plans again from the robot's state then and
publishes a new latched plan; the controller must switch to it (its plan time drops back to the
new plan's start) and keep sending finite torques within the effort limit.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import ros_util
from test_reliability_faults import LoopProbe, check_controller_torques

from ldog_tools.faults.fault_report import record_row
from msg_defs.resources import node_parameters

pytestmark = [pytest.mark.ros, pytest.mark.reliability, pytest.mark.slow]
TIMEOUT = 120.0
GOAL_X = 0.6
"""A goal far enough that the walk is still going when the planner dies (m)."""
WALKING_PLAN_TIME = 1.0
"""The planner is killed once the controller is this far into its plan (s of plan time)."""
HELD_PLAN_TIME = 1.0
"""Plan time the controller must track on its own while the planner is dead (s)."""
REPLAN_GOAL_X = 1.5
"""The restarted planner's goal (m), beyond where the first plan ends (``GOAL_X``): however far the
lockstep walk got while the new planner process started (at 6x real time, the first plan's 25 s of walk
take about 4 s of wall time), there is a walk left to re-plan from the feet where they are."""
AFTER_REPLAN_TICKS = 250
"""Ticks of the new plan watched after the switch."""
CONTROL_PERIOD = node_parameters("sim", "ldog_sim")["control_period"]
"""s per tick: a diagnostics message's sim time is its tick times this."""
PROFILE_MESSAGES = 500
"""Messages another process publishes in the UDP profile's check."""
PROFILE_TIMEOUT = 30.0
PUBLISHER = """
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("udp_profile_publisher")
pub = node.create_publisher(String, "/udp_profile_check", 10)
while pub.get_subscription_count() == 0:
    rclpy.spin_once(node, timeout_sec=0.05)
for _ in range(int(sys.argv[1])):
    pub.publish(String(data="x" * 100))
    time.sleep(0.002)
time.sleep(1.0)
"""


def _udp_counters() -> dict[str, int]:
    """The kernel's UDP counters (/proc/net/snmp): RcvbufErrors counts datagrams dropped on a full socket buffer."""
    try:
        rows = [line.split() for line in open("/proc/net/snmp") if line.startswith("Udp:")]
    except OSError:
        return {}
    return {k: int(v) for k, v in zip(rows[0][1:], rows[1][1:], strict=False)} if len(rows) >= 2 else {}


def _planner(domain: int, log_dir, name: str, goal_x: float = GOAL_X) -> ros_util.NodeProcess:
    return ros_util.start(["ldog_planner", "--ros-args", "-p", f"goal_x:={goal_x}"], domain, log_dir, name)


def test_udp_localhost_profile_carries_the_data_over_udp(tmp_path, monkeypatch):
    """Under ``use_udp_localhost`` the messages of another process arrive as UDP datagrams: the
    kernel's UDP counter rises by at least one per message (over shared memory it rises by the
    discovery traffic only)."""
    from std_msgs.msg import String

    ros_util.use_udp_localhost(monkeypatch)
    domain = ros_util.fresh_domain_id()
    probe = ros_util.GraphProbe(domain)
    got: list[int] = []
    probe.subscribe(String, "/udp_profile_check", 10, lambda _msg: got.append(1))
    udp_before = _udp_counters()
    pub = ros_util.start([sys.executable, "-c", PUBLISHER, str(PROFILE_MESSAGES)], domain, tmp_path, "publisher")
    try:
        ros_util.wait_for(lambda: pub.poll() is not None, PROFILE_TIMEOUT, "the publisher to finish",
                          poll=probe.spin)
        for _ in range(20):
            probe.spin()
        datagrams = _udp_counters().get("InDatagrams", 0) - udp_before.get("InDatagrams", 0)
    finally:
        ros_util.stop(pub)
        probe.close()
    assert len(got) >= PROFILE_MESSAGES // 2, f"received {len(got)} of {PROFILE_MESSAGES}:\n{pub.log()}"
    assert datagrams >= len(got), f"{datagrams} UDP datagrams for {len(got)} messages"


def _plan_start(d) -> float:
    """Sim time (s) at which the plan of diagnostics ``d`` started: its tick's time less its plan time
    (the plan clock runs with the sim's: ``touchdown_wait`` is off)."""
    return d.tick * CONTROL_PERIOD - d.plan_time


def test_planner_restart_keeps_the_plan_and_a_replan_is_picked_up(tmp_path, monkeypatch):
    ros_util.use_udp_localhost(monkeypatch)
    domain = ros_util.fresh_domain_id()
    probe = LoopProbe(domain)
    diag = probe.ctrl_diag
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    planner = _planner(domain, tmp_path, "planner")
    planner2 = None
    try:
        ros_util.wait_for(lambda: diag and diag[-1].plan_time > WALKING_PLAN_TIME, TIMEOUT,
                          "the controller walking its plan", poll=probe.spin, procs=(sim, ctrl, planner))
        planner.kill()
        killed_at = diag[-1].plan_time
        ros_util.wait_for(lambda: diag[-1].plan_time > killed_at + HELD_PLAN_TIME, TIMEOUT,
                          "the controller tracking its last plan alone", poll=probe.spin, procs=(sim, ctrl))
        held = [d for d in diag if d.plan_time > killed_at]
        assert all(d.safety_state == "ok" for d in held), {d.safety_state for d in held}
        before_restart = diag[-1].plan_time
        start_before = _plan_start(diag[-1])
        n_before = len(diag)

        def on_new_plan(d) -> bool:
            """The new plan starts after the restart, later than the old one by more than the held time:
            told by any one message, also when the probe, lagging under load, drops the first ones."""
            return _plan_start(d) > start_before + HELD_PLAN_TIME

        def switched_plan() -> bool:
            return any(on_new_plan(d) for d in diag[n_before:])

        udp_before = _udp_counters()
        planner2 = _planner(domain, tmp_path, "planner2", REPLAN_GOAL_X)
        try:
            ros_util.wait_for(switched_plan, TIMEOUT, "the controller switching to the restarted planner's plan",
                              poll=probe.spin, procs=(sim, ctrl, planner2))
        except AssertionError as exc:  # the planner logs which inputs it still lacks
            udp_after = _udp_counters()
            udp = {k: udp_after[k] - udp_before.get(k, 0)
                   for k in ("InDatagrams", "NoPorts", "RcvbufErrors", "InErrors") if k in udp_after}
            seen = diag[n_before:]
            probe_view = (f"the probe got {len(seen)} controller diagnostics since the restart "
                          f"(plan times {seen[0].plan_time:.2f} .. {seen[-1].plan_time:.2f}, "
                          f"plan starts {min(map(_plan_start, seen)):.2f} .. {max(map(_plan_start, seen)):.2f} s, "
                          f"ticks {seen[0].tick} .. {seen[-1].tick}, "
                          f"need a start > {start_before + HELD_PLAN_TIME:.2f} s), "
                          f"latest robot state tick {max(probe.states, default=-1)}" if seen else
                          f"the probe got no controller diagnostics since the restart "
                          f"(latest robot state tick {max(probe.states, default=-1)})")
            raise AssertionError(f"{exc}; {probe_view}; host UDP counters since the restart {udp}; "
                                 f"the controller's log (tail):\n{ctrl.log(ros_util.LOG_TAIL_CHARS)}\n"
                                 f"the restarted planner's log:\n"
                                 f"{ros_util.log_text(planner2)}\nthe sim's log (tail):\n"
                                 f"{sim.log(ros_util.LOG_TAIL_CHARS)}") from None
        switched = next(d for d in diag[n_before:] if on_new_plan(d))
        ros_util.wait_for(lambda: diag[-1].tick >= switched.tick + AFTER_REPLAN_TICKS, TIMEOUT,
                          "ticks of the new plan", poll=probe.spin, procs=(sim, ctrl, planner2))
    finally:
        probe.close()
        for p in (planner2, planner, ctrl, sim):
            if p is not None:
                p.stop()
    after = [d for d in diag if d.tick >= switched.tick]
    tau = np.array([d.tau_total for d in after])
    assert np.all(np.isfinite(tau))
    checked, clamped = check_controller_torques(after, probe.states)  # each the law's, clipped at the limit
    assert checked >= 0.8 * len(after) > 0
    states = {d.safety_state for d in after}
    log = ros_util.log_text(ctrl)
    assert log.count("plan 1:") >= 2  # the restarted planner counts from 1 again; the controller took both
    print(f"planner restart: killed at plan time {killed_at:.2f} s, held the plan to {before_restart:.2f} s "
          f"(safety ok), switched at tick {switched.tick} to plan time {switched.plan_time:.2f} s; "
          f"{len(after)} ticks after, safety states {sorted(states)}, max |tau| {np.abs(tau).max():.2f} N m, "
          f"{checked} checked, {clamped} joint torques clamped")
    record_row("planner SIGKILL + restart mid-walk", 1, 1, 0,
               f"plan held {before_restart - killed_at:.2f} s, replan picked up; after it: {sorted(states)}")
