"""Recorder faults on a real sim + controller loop: SIGKILL, and a full disk.

Three recorders watch one loop: a reference that is stopped cleanly, one killed with
SIGKILL, and one whose file may not grow past ``FILE_LIMIT`` bytes (RLIMIT_FSIZE: the
kernel refuses the write with EFBIG, exactly as a full disk refuses with ENOSPC; no
privileges needed, so it runs in CI). The damaged bags must hold an unbroken run of ticks
(from the first one the recorder matched up to the cut), the full-disk recorder must stop
by itself with exit code 1 and a message, and ``ldog_replay`` must read both and say they
were cut short. "Lost" counts states the recorder had taken but that are not on disk (the
chunk open at the kill or at the failed write), against the reference bag.

Discovery of the sim's publishers by a recorder can take a few seconds here (a lost
announcement waits for the next periodic one), while the controller's topics match at once.
So the kill waits until the killed bag holds robot states, and the full-disk recorder leaves
the controller's streams out, so that its file fills with the sim's streams only after it has
matched them.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import ros_util
from ldog_msgs.msg import SimStatus
from rclpy.serialization import deserialize_message

from ldog_tools.faults.fault_report import record_row
from ldog_tools.recording.bag import BagReader
from msg_defs import contract

pytestmark = [pytest.mark.ros, pytest.mark.reliability, pytest.mark.slow]
STARTUP_TIMEOUT = 90.0
FILE_LIMIT = 600_000
"""Bytes the full-disk recorder's bag file may reach (~400 ticks of the sim's streams)."""
FLUSH_PERIOD = 0.2
KILL_AT_TICK = 400
KILL_AT_BYTES = 50_000
"""The killed recorder has flushed at least this much before the SIGKILL ..."""
KILL_AT_STATES = 50
"""... and at least this many robot states."""
PLAN_MARKERS = "^/ldog/plan_markers$"
CONTROLLER_STREAMS = "^/ldog/(torque_command|controller_diagnostics)$"
END_TICK = 1800
LIMITED = ("import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
           "resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1]))); "
           "os.execv(sys.argv[2], sys.argv[2:])")
"""Run a program with a file-size limit; SIGXFSZ ignored so the write fails with EFBIG instead."""


class StatusProbe(ros_util.GraphProbe):
    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "recorder_fault_probe")
        self.tick = -1
        self.subscribe(SimStatus, contract.TOPICS.sim_status, contract.sensor_qos(),
                       lambda m: setattr(self, "tick", m.tick))


def _recorder_argv(out: Path, exclude: str = PLAN_MARKERS) -> list[str]:
    return ["--out", str(out), "--flush-period", str(FLUSH_PERIOD), "--exclude", exclude,
            "--expect", f"{contract.TOPICS.robot_state}=ldog_msgs/msg/RobotState"]  # subscribed from the start


def _ticks(bag: Path) -> tuple[list[int], BagReader]:
    from ldog_msgs.msg import RobotState

    reader = BagReader(bag, require_metadata=False)
    ticks = [deserialize_message(m.data, RobotState).tick for m in reader.messages([contract.TOPICS.robot_state])]
    return ticks, reader


def _has_flushed_states(bag_file: Path) -> bool:
    """The live bag file has ``KILL_AT_BYTES`` on disk, ``KILL_AT_STATES`` robot states among them."""
    return ros_util.flushed_count(bag_file, contract.TOPICS.robot_state, KILL_AT_BYTES) >= KILL_AT_STATES


def _replay(bag: Path, domain: int) -> subprocess.CompletedProcess:
    return subprocess.run([str(ros_util.VENV_BIN / "ldog_replay"), str(bag), "--rate", "50"],
                          env=ros_util.ros_env(domain), capture_output=True, text=True, timeout=120)


def test_killed_and_full_disk_recorders_keep_an_unbroken_prefix(tmp_path, monkeypatch):
    # A SIGKILLed Fast DDS participant can disturb the others' shared-memory transport
    # (eProsima/Fast-DDS#5469; seen once in CI: the full-disk recorder's bag had no robot state at all).
    ros_util.use_udp_localhost(monkeypatch)
    domain = ros_util.fresh_domain_id()
    bags = {name: tmp_path / name for name in ("reference", "killed", "full")}
    rec_ref = ros_util.start(["ldog_record", *_recorder_argv(bags["reference"])], domain, tmp_path, "rec_ref")
    rec_kill = ros_util.start(["ldog_record", *_recorder_argv(bags["killed"])], domain, tmp_path, "rec_kill")
    rec_full = ros_util.start([sys.executable, "-c", LIMITED, str(FILE_LIMIT), str(ros_util.VENV_BIN / "ldog_record"),
                               *_recorder_argv(bags["full"], f"{PLAN_MARKERS}|{CONTROLLER_STREAMS}")],
                              domain, tmp_path, "rec_full")
    probe = StatusProbe(domain)
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    loop = (sim, ctrl, rec_ref)
    try:
        kill_bag = bags["killed"] / "killed_0.mcap"
        ros_util.wait_for(lambda: probe.tick >= KILL_AT_TICK and _has_flushed_states(kill_bag),
                          STARTUP_TIMEOUT, "the loop half-way", poll=probe.spin, procs=loop)
        rec_kill.kill()
        kill_tick = probe.tick
        ros_util.wait_for(lambda: rec_full.poll() is not None, STARTUP_TIMEOUT, "the full-disk recorder to stop",
                          poll=probe.spin, procs=loop)
        ros_util.wait_for(lambda: probe.tick >= END_TICK, STARTUP_TIMEOUT, "the loop's end", poll=probe.spin,
                          procs=loop)
        assert rec_ref.stop() == 0
    finally:
        probe.close()
        for p in (ctrl, sim, rec_ref, rec_kill, rec_full):
            p.stop()
    full_log = ros_util.log_text(rec_full)
    assert rec_full.returncode == 1, full_log[-2000:]
    assert "File too large" in full_log and "the bag holds what was flushed before" in full_log

    ref_ticks, ref = _ticks(bags["reference"])
    assert not ref.truncated and ref_ticks[-1] >= END_TICK
    stats = json.loads((bags["full"] / "record_stats.json").read_text())
    assert "File too large" in stats["error"]
    for name in ("killed", "full"):
        ticks, reader = _ticks(bags[name])
        assert reader.truncated or name == "full", reader.warnings
        unique = sorted(set(ticks))
        # DDS matching of a new recorder may take a moment on a loaded machine: from its first tick on, nothing
        # may be missing up to the cut
        assert unique == list(range(unique[0], unique[-1] + 1)), f"{name}: ticks not an unbroken run"
        assert unique[-1] > unique[0]
        replay = _replay(bags[name], ros_util.fresh_domain_id())
        assert replay.returncode == 0, replay.stdout + replay.stderr
        assert "TRUNCATED" in replay.stdout or "no metadata.yaml" in replay.stdout + replay.stderr, replay.stdout
        # lost: states the recorder had taken (seen before the kill / written before the failure) not on disk
        taken = (sum(1 for k in set(ref_ticks) if unique[0] <= k <= kill_tick) if name == "killed"
                 else stats["topics"][contract.TOPICS.robot_state]["written"])
        lost = max(taken - len(ticks), 0)
        print(f"{name}: {len(unique)} ticks kept, {lost} taken but not on disk; warnings {reader.warnings}")
        record_row(f"recorder {'SIGKILL' if name == 'killed' else 'disk full (RLIMIT_FSIZE, EFBIG)'}", 1, 1, lost,
                   f"{len(unique)} ticks kept as an unbroken run; replay says cut short")


PAUSE_TICKS = 150
"""Ticks the loop runs on while the recorder is paused: more than the subscription's history
(``contract.SENSOR_QOS_DEPTH``), fewer than the publishers' (``contract.STREAM_PUBLISHER_DEPTH``)."""
AFTER_PAUSE_TICKS = 200


def test_paused_recorder_loses_no_state(tmp_path, monkeypatch):
    """A recorder the host deschedules (SIGSTOP) for PAUSE_TICKS still gets every robot state
    (a CI run lost 70 states in a row while the publishers kept only 10)."""
    ros_util.use_udp_localhost(monkeypatch)
    assert contract.SENSOR_QOS_DEPTH < PAUSE_TICKS < contract.STREAM_PUBLISHER_DEPTH
    domain = ros_util.fresh_domain_id()
    bag_dir = tmp_path / "paused"
    rec = ros_util.start(["ldog_record", *_recorder_argv(bag_dir)], domain, tmp_path, "rec")
    probe = StatusProbe(domain)
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    loop = (sim, ctrl, rec)
    try:
        live = bag_dir / "paused_0.mcap"
        ros_util.wait_for(lambda: probe.tick > 0 and _has_flushed_states(live), STARTUP_TIMEOUT,
                          "the recorder to record states and the probe to see ticks", poll=probe.spin, procs=loop)
        rec.popen.send_signal(signal.SIGSTOP)
        paused_at = probe.tick
        try:
            ros_util.wait_for(lambda: probe.tick >= paused_at + PAUSE_TICKS, STARTUP_TIMEOUT, "the loop to run on",
                              poll=probe.spin, procs=(sim, ctrl))
        finally:
            rec.popen.send_signal(signal.SIGCONT)
        resumed_at = probe.tick
        ros_util.wait_for(lambda: probe.tick >= resumed_at + AFTER_PAUSE_TICKS, STARTUP_TIMEOUT,
                          "the loop after the pause", poll=probe.spin, procs=loop)
        assert rec.stop() == 0
    finally:
        probe.close()
        for p in (ctrl, sim, rec):
            p.stop()
    ticks, reader = _ticks(bag_dir)
    unique = sorted(set(ticks))
    assert not reader.truncated
    assert unique[0] < paused_at and unique[-1] > resumed_at, (unique[0], paused_at, resumed_at, unique[-1])
    missing = sorted(set(range(unique[0], unique[-1] + 1)) - set(unique))
    stats = json.loads((bag_dir / "record_stats.json").read_text())["topics"][contract.TOPICS.robot_state]
    print(f"paused for ticks {paused_at}..{resumed_at}: {len(unique)} states kept, {len(missing)} missing, "
          f"middleware lost {stats['lost']}")
    assert missing == [] and stats["lost"] == 0, (missing[:5], stats)
