"""ldog_record and ldog_replay as real processes, each test on its own DDS domain."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import ros_util
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message

from ldog_tools.recording.bag import BagReader, BagWriter, message_class
from msg_defs.contract import TOPICS, latched_qos, sensor_qos
from msg_defs.errors import ConfigError

pytestmark = pytest.mark.ros

RATE_HZ = 200.0
FLUSH_PERIOD_S = 0.2
START_TIMEOUT_S = 30.0
STREAM_TOPICS = {TOPICS.robot_state: "ldog_msgs/msg/RobotState", TOPICS.joint_states: "sensor_msgs/msg/JointState",
                 "/chatter": "std_msgs/msg/String"}
PLAN_TYPE = "ldog_msgs/msg/WalkPlan"

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.context import Context
from ldog_msgs.msg import RobotState, WalkPlan
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from msg_defs.contract import TOPICS, latched_qos, sensor_qos
from msg_defs.errors import ConfigError

n, rate = int(sys.argv[1]), float(sys.argv[2])
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node("ldog_test_publisher", context=ctx)
plan = node.create_publisher(WalkPlan, TOPICS.plan, latched_qos())
plan.publish(WalkPlan(plan_id=7, planner="test"))  # before anyone listens: latched
pubs = [(node.create_publisher(RobotState, TOPICS.robot_state, sensor_qos()), lambda i: RobotState(tick=i)),
        (node.create_publisher(JointState, TOPICS.joint_states, sensor_qos()),
         lambda i: JointState(name=["a"], position=[float(i)])),
        (node.create_publisher(String, "/chatter", sensor_qos()), lambda i: String(data=f"m{i}"))]
deadline = time.monotonic() + 30.0
while any(p.get_subscription_count() < 1 for p, _ in pubs) and time.monotonic() < deadline:
    time.sleep(0.01)
print("MATCHED", flush=True)
t0 = time.monotonic()
for i in range(n):
    for p, make in pubs:
        p.publish(make(i))
    print(f"TICK {i + 1} {time.monotonic()}", flush=True)
    time.sleep(max(0.0, t0 + (i + 1) / rate - time.monotonic()))
for p, _ in pubs:
    p.wait_for_all_acked()
print("DONE", flush=True)
node.destroy_node()
rclpy.try_shutdown(context=ctx)
'''


def _start_publisher(n: int, domain: int, log_dir: Path) -> subprocess.Popen:
    return ros_util.start([sys.executable, "-c", PUBLISHER, str(n), str(RATE_HZ)], domain, log_dir, "publisher")


def _start_recorder(out: Path, domain: int, log_dir: Path) -> subprocess.Popen:
    return ros_util.start(["ldog_record", "--out", str(out), "--flush-period", str(FLUSH_PERIOD_S),
                           "--exclude", "^/ldog/plan_markers$"], domain, log_dir, "recorder")


def _ticks(proc: subprocess.Popen) -> list[tuple[int, float]]:
    """(messages sent per stream topic, monotonic time) for every tick the publisher logged."""
    out = []
    for line in ros_util.log_text(proc).splitlines():
        if line.startswith("TICK "):
            _, i, t = line.split()
            out.append((int(i), float(t)))
    return out


def _live_count(mcap_file: Path) -> int:
    try:
        return BagReader(mcap_file).message_count
    except Exception:  # the file may not even have its header yet
        return -1


@pytest.mark.slow
def test_record_every_message_then_sigint(tmp_path: Path) -> None:
    n = 200
    domain = ros_util.fresh_domain_id()
    out = tmp_path / "bag"
    recorder = _start_recorder(out, domain, tmp_path)
    publisher = _start_publisher(n, domain, tmp_path)
    try:
        ros_util.wait_for(lambda: "DONE" in ros_util.log_text(publisher), START_TIMEOUT_S, "publisher done",
                          procs=(recorder,))
        mcap_file = out / "bag_0.mcap"
        # The recorder flushes every FLUSH_PERIOD_S, so the live file fills up while it still runs.
        ros_util.wait_for(lambda: _live_count(mcap_file) == 3 * n + 1, 10.0, "all messages in the live file",
                          procs=(recorder,))
    finally:
        code = ros_util.stop(recorder)
        ros_util.stop(publisher)
    log = ros_util.log_text(recorder)
    assert code == 0, log
    assert "stats topics=4 received=601 written=601 dropped=0" in log, log
    stats = json.loads((out / "record_stats.json").read_text())
    assert (stats["received"], stats["written"], stats["dropped"], stats["lost"]) == (3 * n + 1, 3 * n + 1, 0, 0)
    assert stats["flushes"] >= 2

    reader = BagReader(out)
    assert not reader.truncated and reader.warnings == []
    assert {t: i.count for t, i in reader.topics.items()} == {**{t: n for t in STREAM_TOPICS}, TOPICS.plan: 1}
    assert reader.types == {**STREAM_TOPICS, TOPICS.plan: PLAN_TYPE}
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 3 * n + 1
    plan_meta = next(e["topic_metadata"] for e in info["topics_with_message_count"]
                     if e["topic_metadata"]["name"] == TOPICS.plan)
    assert plan_meta["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert yaml.safe_load(reader.topics[TOPICS.plan].offered_qos_profiles) == plan_meta["offered_qos_profiles"]

    with open(out / "bag_0.mcap", "rb") as f:  # the independent decoder reads every message
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 3 * n + 1
    ticks = sorted(m.tick for _, c, _, m in decoded if c.topic == TOPICS.robot_state)
    assert ticks == list(range(n))
    assert next(m for _, c, _, m in decoded if c.topic == TOPICS.plan).plan_id == 7


LATCHED_BURST = 20
"""Copies of a large latched message published back to back, as the sim re-sends its height map."""
LATCHED_CELLS = 250_000
"""Heights per map (1 MB): large enough that a copy is still on its way when the next replaces it."""
LATCHED_PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.context import Context
from ldog_msgs.msg import HeightMap
from msg_defs.contract import TOPICS, latched_qos

burst, cells = int(sys.argv[1]), int(sys.argv[2])
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node("ldog_test_latched_publisher", context=ctx)
pub = node.create_publisher(HeightMap, TOPICS.height_map, latched_qos())
deadline = time.monotonic() + 30.0
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.01)
heights = [0.0] * cells
for i in range(burst):
    msg = HeightMap(nx=cells, ny=1, resolution=0.01, heights=heights)
    msg.header.frame_id = f"copy{i}"
    pub.publish(msg)
pub.wait_for_all_acked()
print("DONE", flush=True)
node.destroy_node()
rclpy.try_shutdown(context=ctx)
"""


@pytest.mark.slow
def test_superseded_latched_samples_are_not_lost(tmp_path: Path) -> None:
    """A latched topic republished faster than it is delivered: the copies the middleware drops are
    counted as superseded, none as lost, and the bag holds the latest one."""
    domain = ros_util.fresh_domain_id()
    out = tmp_path / "bag"
    recorder = _start_recorder(out, domain, tmp_path)
    publisher = ros_util.start([sys.executable, "-c", LATCHED_PUBLISHER, str(LATCHED_BURST), str(LATCHED_CELLS)],
                               domain, tmp_path, "latched")
    try:
        ros_util.wait_for(lambda: "DONE" in ros_util.log_text(publisher), START_TIMEOUT_S, "publisher done",
                          procs=(recorder,))
    finally:
        code = ros_util.stop(recorder)
        ros_util.stop(publisher)
    assert code == 0, ros_util.log_text(recorder)
    stats = json.loads((out / "record_stats.json").read_text())["topics"][TOPICS.height_map]
    print(f"latched burst of {LATCHED_BURST}: {stats}")
    assert stats["lost"] == 0 and stats["dropped"] == 0, stats
    # the middleware does not report every replaced copy (0-2 of 20 went unreported in 8 runs here)
    assert 1 <= stats["received"] and stats["received"] + stats["superseded"] <= LATCHED_BURST, stats
    maps = [deserialize_message(m.data, message_class(m.type)) for m in BagReader(out).messages()
            if m.topic == TOPICS.height_map]
    assert len(maps) == stats["received"]
    assert maps[-1].header.frame_id == f"copy{LATCHED_BURST - 1}"


@pytest.mark.slow
def test_sigkill_leaves_bag_readable_up_to_last_flush(tmp_path: Path) -> None:
    n = 1000  # 5 s at RATE_HZ; the recorder is killed in the middle
    kill_after = 300
    domain = ros_util.fresh_domain_id()
    out = tmp_path / "bag"
    recorder = _start_recorder(out, domain, tmp_path)
    publisher = _start_publisher(n, domain, tmp_path)
    try:
        ros_util.wait_for(lambda: len(_ticks(publisher)) >= kill_after, START_TIMEOUT_S, "publisher half-way",
                          procs=(recorder, publisher))
        killed_at = time.monotonic()
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.wait(timeout=ros_util.GRACE_SECONDS)
    finally:
        ros_util.stop(recorder)
        ros_util.stop(publisher)
    assert not (out / "metadata.yaml").exists()
    # Everything sent more than one flush period (plus delivery slack) before the kill is on disk.
    safe_before = killed_at - 2 * FLUSH_PERIOD_S
    sent_safely = max((i for i, t in _ticks(publisher) if t <= safe_before), default=0)
    assert sent_safely >= kill_after // 2

    reader = BagReader(out / "bag_0.mcap")
    assert reader.truncated
    counts = {t: i.count for t, i in reader.topics.items()}
    for topic in STREAM_TOPICS:
        assert counts[topic] >= sent_safely, (topic, counts, sent_safely)
        assert counts[topic] < n
    seen: dict[str, list] = {t: [] for t in STREAM_TOPICS}
    for message in reader.messages():
        msg = deserialize_message(message.data, message_class(message.type))
        if message.topic in seen:
            seen[message.topic].append(msg)
    assert [m.tick for m in seen[TOPICS.robot_state]] == list(range(counts[TOPICS.robot_state]))
    lenient = BagReader(out, require_metadata=False)
    assert lenient.message_count == reader.message_count and lenient.warnings
    print(f"sigkill: safely sent {sent_safely} per topic, recorded {counts}")
    # The replayer warns about the cut bag and replays what it holds.
    replay = subprocess.run([str(ros_util.VENV_BIN / "ldog_replay"), str(out), "--rate", "20"],
                            env=ros_util.ros_env(domain), capture_output=True, text=True, timeout=60)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert "TRUNCATED" in replay.stdout and "no metadata.yaml" in replay.stdout + replay.stderr
    assert f"published {reader.message_count} messages" in replay.stdout


def _make_bag(path: Path, per_topic: int, period_ns: int) -> tuple[dict[str, list[bytes]], int, int]:
    from ldog_msgs.msg import RobotState, WalkPlan
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    t0 = 1_700_000_000_000_000_000
    sent: dict[str, list[bytes]] = {t: [] for t in (*STREAM_TOPICS, TOPICS.plan)}
    with BagWriter(path) as writer:
        for topic, type_name in STREAM_TOPICS.items():
            writer.add_topic(topic, type_name, [sensor_qos()])
        writer.add_topic(TOPICS.plan, PLAN_TYPE, [latched_qos()])
        plan = serialize_message(WalkPlan(plan_id=1))
        writer.write(TOPICS.plan, plan, t0)
        sent[TOPICS.plan].append(plan)
        for i in range(per_topic):
            for topic, msg in ((TOPICS.robot_state, RobotState(tick=i)),
                               (TOPICS.joint_states, JointState(position=[float(i)])),
                               ("/chatter", String(data=f"r{i}"))):
                data = serialize_message(msg)
                writer.write(topic, data, t0 + (i + 1) * period_ns)
                sent[topic].append(data)
    return sent, t0, t0 + per_topic * period_ns


@pytest.mark.slow
def test_replay_publishes_every_message_with_clock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    per_topic, period_ns = 60, int(1e9 / RATE_HZ)
    sent, t_first, t_last = _make_bag(tmp_path / "bag", per_topic, period_ns)
    domain = ros_util.fresh_domain_id()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("ldog_test_replay_listener", context=context)
    got: dict[str, list[tuple[float, bytes]]] = {t: [] for t in sent}
    clocks: list[int] = []
    for topic, type_name in (*STREAM_TOPICS.items(), (TOPICS.plan, PLAN_TYPE)):
        qos = latched_qos() if topic == TOPICS.plan else QoSProfile(depth=1000)
        node.create_subscription(message_class(type_name), topic,
                                 lambda data, t=topic: got[t].append((time.monotonic(), data)), qos, raw=True)
    node.create_subscription(Clock, TOPICS.clock, lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             QoSProfile(depth=1000))
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    replay = ros_util.start(["ldog_replay", str(tmp_path / "bag"), "--clock", "--wait-for-subscribers", "20"],
                            domain, tmp_path, "replay")
    try:
        ros_util.wait_for(lambda: all(len(got[t]) == len(sent[t]) for t in sent), START_TIMEOUT_S,
                          "every replayed message", poll=lambda: executor.spin_once(timeout_sec=0.05))
        code = replay.wait(timeout=START_TIMEOUT_S)
    finally:
        ros_util.stop(replay)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert code == 0, ros_util.log_text(replay)
    for topic, type_name in (*STREAM_TOPICS.items(), (TOPICS.plan, PLAN_TYPE)):
        # Compare decoded: the wire payload may carry CDR padding serialize_message does not add.
        cls = message_class(type_name)
        assert [deserialize_message(d, cls) for _, d in got[topic]] == \
            [deserialize_message(d, cls) for d in sent[topic]], topic
    stamps = [t for t, _ in got[TOPICS.robot_state]]
    bag_span_s = (t_last - t_first - period_ns) / 1e9
    assert stamps[-1] - stamps[0] >= 0.8 * bag_span_s  # original timing, not a burst
    assert clocks and all(t_first <= c <= t_last for c in clocks)
    assert clocks == sorted(clocks)
    assert "published 181 messages on 4 topics" in ros_util.log_text(replay)


def test_bad_output_dir_exits_2_before_recording(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "old").write_text("x")
    env = ros_util.ros_env(ros_util.fresh_domain_id())
    exe = str(ros_util.VENV_BIN / "ldog_record")
    for out, reason in ((tmp_path / "file" / "bag", "cannot be written"), (tmp_path / "full", "not empty"),
                        (Path("/proc/ldog_no_such_dir/bag"), "cannot be written")):
        result = subprocess.run([exe, "--out", str(out)], env=env, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2, result
        assert reason in result.stderr and str(out) in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    bad = subprocess.run([exe, "--out", str(tmp_path / "new"), "--flush-period", "0"], env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "flush_period_s" in bad.stderr
    assert not (tmp_path / "new").exists()


def test_replay_of_missing_bag_is_a_clear_error(tmp_path: Path) -> None:
    result = subprocess.run([str(ros_util.VENV_BIN / "ldog_replay"), str(tmp_path / "nothing")],
                            env=ros_util.ros_env(ros_util.fresh_domain_id()), capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 1 and "does not exist" in result.stderr and "Traceback" not in result.stderr


def _own_context(monkeypatch: pytest.MonkeyPatch):
    import rclpy
    from rclpy.context import Context

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=ros_util.fresh_domain_id())
    return context


def test_recorder_composed_in_one_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import String

    from ldog_tools.recording.record import Recorder, RecordOptions

    n = 50
    context = _own_context(monkeypatch)
    try:
        talker = rclpy.create_node("ldog_test_talker", context=context)
        pub = talker.create_publisher(String, "/chatter", sensor_qos())
        talker.create_publisher(String, "/ignored", sensor_qos())
        recorder = Recorder(context, RecordOptions(out=tmp_path / "bag", topics=("/chatter",),
                                                   flush_period_s=FLUSH_PERIOD_S))
        executor = EventsExecutor(context=context)
        for node in (talker, recorder.node):
            executor.add_node(node)
        spin = lambda: executor.spin_once(timeout_sec=0.01)  # noqa: E731
        ros_util.wait_for(lambda: pub.get_subscription_count() > 0, START_TIMEOUT_S, "recorder subscribed", spin)
        for i in range(n):
            pub.publish(String(data=f"c{i}"))
        ros_util.wait_for(lambda: recorder.stats.written["/chatter"] == n, 10.0, "all recorded", spin)
        stats = recorder.close()
        executor.shutdown()
        talker.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert recorder.topics == ["/chatter"] and sum(stats.dropped.values()) == 0
    assert [deserialize_message(m.data, String).data for m in BagReader(tmp_path / "bag").messages()] == \
        [f"c{i}" for i in range(n)]


def test_player_window_topics_and_rate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy

    from ldog_tools.recording.replay import Player, ReplayOptions
    from msg_defs.runner import StopFlag

    per_topic, period_ns = 40, int(1e9 / RATE_HZ)  # 0.2 s of bag
    _make_bag(tmp_path / "bag", per_topic, period_ns)
    context = _own_context(monkeypatch)
    try:
        node = rclpy.create_node("ldog_test_player", context=context)
        options = ReplayOptions(path=tmp_path / "bag", rate=0.5, start_s=0.05, end_s=0.15,
                                topics=(TOPICS.robot_state, "/absent"))
        player = Player(node, BagReader(options.path), options)
        started = time.monotonic()
        stats = player.play(StopFlag())
        elapsed = time.monotonic() - started
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert list(player.publishers) == [TOPICS.robot_state]
    assert any("/absent is not in the bag" in w for w in player.warnings)
    assert stats.published[TOPICS.robot_state] == 21  # messages at 50, 55, ..., 150 ms
    assert elapsed >= 0.9 * 0.1 / 0.5  # 0.1 s of bag at half speed
    with pytest.raises(ConfigError):
        ReplayOptions(path=tmp_path, rate=0.0)
    with pytest.raises(ConfigError):
        ReplayOptions(path=tmp_path, start_s=2.0, end_s=1.0)


def test_max_duration_stops_and_closes_the_bag(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    result = subprocess.run([str(ros_util.VENV_BIN / "ldog_record"), "--out", str(out), "--max-duration", "0.5"],
                            env=ros_util.ros_env(ros_util.fresh_domain_id()), capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "stats topics=0 received=0 written=0 dropped=0" in result.stdout
    reader = BagReader(out)
    assert reader.message_count == 0 and not reader.truncated
    assert json.loads((out / "record_stats.json").read_text())["duration_s"] >= 0.5
