"""ldog_tools.recording.bag without a ROS graph: definitions, writer, metadata.yaml, tolerant reader."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from ldog_tools.recording import bag
from ldog_tools.recording.bag import BagError, BagReader, BagWriter, message_definition_text
from msg_defs.contract import JOINT_NAMES, TOPICS, latched_qos, sensor_qos

T0 = 1_700_000_000_000_000_000
STEP_NS = 5_000_000
N_STREAM = 20
SEPARATOR = "=" * 80
WALK_PLAN_DEPS = {"std_msgs/msg/Header", "builtin_interfaces/msg/Time", "geometry_msgs/msg/Point",
                  "ldog_msgs/msg/Footstep", "ldog_msgs/msg/PolynomialSegment", "geometry_msgs/msg/Vector3"}


def _robot_state(i: int):
    from ldog_msgs.msg import RobotState

    msg = RobotState()
    msg.header.stamp.sec, msg.header.frame_id = i, "world"
    msg.tick = i
    msg.joint_names = list(JOINT_NAMES)
    msg.q = [0.1 * i] * 19
    msg.v = [0.01 * i] * 18
    msg.imu_linear_acceleration = [0.0, 0.0, 9.81]
    msg.foot_names = ["lf", "lh", "rf", "rh"]
    msg.contact = [True, False, True, False]
    return msg


def _joint_state(i: int):
    from sensor_msgs.msg import JointState

    return JointState(name=list(JOINT_NAMES), position=[float(i)] * 12)


def _string(i: int):
    from std_msgs.msg import String

    return String(data=f"message {i}")


def _plan():
    from geometry_msgs.msg import Point
    from ldog_msgs.msg import Footstep, PolynomialSegment, WalkPlan

    seg = PolynomialSegment()
    return WalkPlan(plan_id=3, planner="line", foot_names=["lf"], initial_footholds=[Point(x=1.0)],
                    steps=[Footstep(leg="lf", t_liftoff=0.5, t_touchdown=1.0, swing=[seg])], duration=4.5)


STREAMS = {  # topic: (type, factory)
    TOPICS.robot_state: ("ldog_msgs/msg/RobotState", _robot_state),
    TOPICS.joint_states: ("sensor_msgs/msg/JointState", _joint_state),
    "/chatter": ("std_msgs/msg/String", _string),
}


@pytest.fixture
def written(tmp_path: Path) -> tuple[Path, dict[str, list[tuple[int, object, bytes]]]]:
    """A closed bag: three streams (one message out of time order) and one latched plan.

    ``sent`` keeps each message with the very bytes written: rclpy leaves CDR padding bytes
    uninitialised, so serialising the same message again may give different bytes.
    """
    sent: dict[str, list[tuple[int, object, bytes]]] = {t: [] for t in STREAMS}
    sent[TOPICS.plan] = []
    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic(TOPICS.plan, "ldog_msgs/WalkPlan", [latched_qos()])
        for topic, (type_name, _) in STREAMS.items():
            writer.add_topic(topic, type_name, [sensor_qos()])
        plan = _plan()
        data = serialize_message(plan)
        writer.write(TOPICS.plan, data, T0 + STEP_NS // 2)
        sent[TOPICS.plan].append((T0 + STEP_NS // 2, plan, data))
        for i in range(N_STREAM):
            for k, (topic, (_, factory)) in enumerate(STREAMS.items()):
                t = T0 + i * STEP_NS + k * 1000
                if topic == "/chatter" and i == 1:
                    t = T0 - STEP_NS  # out of order: must come first when read back
                msg = factory(i)
                data = serialize_message(msg)
                writer.write(topic, data, t)
                sent[topic].append((t, msg, data))
    return tmp_path / "bag", sent


def test_definition_of_nested_type_lists_each_dependency_once() -> None:
    text = message_definition_text("ldog_msgs/msg/WalkPlan")
    own = (Path(bag.sys.prefix) / "share/ldog_msgs/msg/WalkPlan.msg").read_text()
    assert text.startswith(own)
    names = [line[len("MSG: "):] for line in text.splitlines() if line.startswith("MSG: ")]
    assert sorted(names) == sorted(WALK_PLAN_DEPS)  # every dependency (also nested ones), each once
    assert text.count(SEPARATOR) == len(WALK_PLAN_DEPS)
    for name in WALK_PLAN_DEPS:
        assert f"\n{SEPARATOR}\nMSG: {name}\n" in text
    assert message_definition_text("ldog_msgs/WalkPlan") == text


def test_relative_names_arrays_bounds_and_header_shorthand() -> None:
    text = "Header h\nfoo_msgs/Bar[3] a\nBaz[<=5] b  # comment\nstring<=8 s\nint32[] i\nuint8 C=1\n# X y\n"
    assert bag._field_types(text, "pkg") == ["foo_msgs/msg/Bar", "pkg/msg/Baz", "std_msgs/msg/Header"]
    plan = message_definition_text("ldog_msgs/msg/WalkPlan")
    assert "MSG: ldog_msgs/msg/Footstep\n" in plan and "MSG: ldog_msgs/msg/PolynomialSegment\n" in plan
    assert plan.count("MSG: geometry_msgs/msg/Point\n") == 1


def test_unknown_types_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no definition of nope_msgs/msg/Thing"):
        message_definition_text("nope_msgs/msg/Thing")
    with pytest.raises(BagError, match="unknown message type"):
        bag.message_class("nope_msgs/msg/Thing")
    with pytest.raises(BagError, match="pkg/msg/Type"):
        bag.normalize_type_name("not a type")
    with BagWriter(tmp_path / "b") as writer, pytest.raises(BagError, match="not added"):
        writer.write("/nope", b"", T0)


def test_qos_text_is_yaml_cpp_block_style_and_round_trips() -> None:
    text = bag.qos_yaml([sensor_qos()])
    assert text.splitlines()[:4] == ["- history: keep_last", "  depth: 10", "  reliability: reliable",
                                     "  durability: volatile"]
    assert "  deadline:\n    sec: 0\n    nsec: 0\n" in text and not text.endswith("\n")
    assert bag.qos_from_dict(bag.parse_qos_yaml(text)[0]) == sensor_qos()
    assert bag.parse_qos_yaml("") == [] and bag.qos_yaml([]) == "[]"


def test_independent_reader_decodes_every_message(written) -> None:
    path, sent = written
    mcap_file = path / "bag_0.mcap"
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        got: dict[str, list] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert schema.data.decode() == message_definition_text(schema.name)
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
        summary = reader.get_summary()
    assert {c.metadata["topic_type_hash"] for c in summary.channels.values()} == \
        {bag.type_hash(t) for t in (*[s[0] for s in STREAMS.values()], "ldog_msgs/msg/WalkPlan")}
    assert all(c.metadata["topic_type_hash"].startswith("RIHS01_") for c in summary.channels.values())
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in sent.items()}
    for topic, items in sent.items():
        for (t_sent, msg, _), (t_got, decoded) in zip(sorted(items, key=lambda x: x[0]), got[topic], strict=True):
            assert t_got == t_sent
            if topic == TOPICS.robot_state:
                assert (decoded.tick, list(decoded.q), decoded.imu_linear_acceleration[2]) == \
                    (msg.tick, list(msg.q), 9.81)
                assert list(decoded.contact) == [True, False, True, False]
            elif topic == TOPICS.joint_states:
                assert list(decoded.position) == list(msg.position) and decoded.name == list(JOINT_NAMES)
            elif topic == TOPICS.plan:
                assert (decoded.plan_id, decoded.steps[0].leg, decoded.duration) == (3, "lf", 4.5)
            else:
                assert decoded.data == msg.data


def test_metadata_yaml_agrees_with_the_file(written) -> None:
    path, sent = written
    text = (path / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time", "message_count",
                          "topics_with_message_count", "compression_format", "compression_mode",
                          "relative_file_paths", "files", "custom_data", "ros_distro"]
    times = [t for items in sent.values() for t, _, _ in items]
    total = sum(len(v) for v in sent.values())
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == "" and info["custom_data"] is None
    assert info["starting_time"] == {"nanoseconds_since_epoch": min(times)}
    assert info["duration"] == {"nanoseconds": max(times) - min(times)}
    assert info["message_count"] == total
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["files"] == [{"path": "bag_0.mcap", "starting_time": info["starting_time"],
                              "duration": info["duration"], "message_count": total}]
    with open(path / "bag_0.mcap", "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        channel = channels[meta["name"]]
        assert entry["message_count"] == len(sent[meta["name"]])
        assert meta["serialization_format"] == "cdr"
        assert meta["offered_qos_profiles"] == yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert meta["type_description_hash"] == channel.metadata["topic_type_hash"]
    plan_entry = next(e for e in info["topics_with_message_count"] if e["topic_metadata"]["name"] == TOPICS.plan)
    assert plan_entry["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert "\n    - topic_metadata:\n        name: " in text  # rosbag2's indentation


def test_bag_reader_reads_dir_and_bare_file_in_time_order(written) -> None:
    path, sent = written
    for source in (path, path / "bag_0.mcap"):
        reader = BagReader(source)
        assert not reader.truncated and reader.warnings == []
        assert {t: i.count for t, i in reader.topics.items()} == {t: len(v) for t, v in sent.items()}
        assert reader.types[TOPICS.robot_state] == "ldog_msgs/msg/RobotState"
        messages = list(reader.messages())
        assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
        first = messages[0]
        assert (first.topic, first.data) == ("/chatter", sent["/chatter"][1][2])
    tuples = list(bag.iter_messages(path, topics=[TOPICS.plan]))
    plan_time, _, plan_data = sent[TOPICS.plan][0]
    assert tuples == [(TOPICS.plan, "ldog_msgs/msg/WalkPlan", plan_data, plan_time)]


def _write_flushed(directory: Path, batches: int, per_batch: int) -> tuple[BagWriter, list[bytes]]:
    """A live writer after ``batches`` flushes, and the bytes flushed (see ``written`` on padding)."""
    writer = BagWriter(directory, flush_period_s=3600.0)
    writer.add_topic("/chatter", "std_msgs/msg/String", [sensor_qos()])
    flushed: list[bytes] = []
    for _ in range(batches):
        for _ in range(per_batch):
            flushed.append(serialize_message(_string(len(flushed))))
            writer.write("/chatter", flushed[-1], T0 + (len(flushed) - 1) * STEP_NS)
        writer.flush()
    return writer, flushed


def test_killed_writer_leaves_a_readable_prefix(tmp_path: Path) -> None:
    writer, flushed = _write_flushed(tmp_path / "live", batches=3, per_batch=7)
    writer.write("/chatter", serialize_message(_string(999)), T0 + 999 * STEP_NS)  # not flushed
    snapshot = tmp_path / "snapshot.mcap"
    shutil.copyfile(writer.path, snapshot)  # what a SIGKILL now would leave
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        BagReader(tmp_path / "live")
    reader = BagReader(snapshot)
    assert reader.truncated and reader.warnings
    assert reader.topics["/chatter"].count == len(flushed)
    assert [m.data for m in reader.messages()] == flushed
    writer.close()
    assert BagReader(tmp_path / "live").topics["/chatter"].count == len(flushed) + 1


def test_cut_file_reads_complete_chunks_and_says_truncated(tmp_path: Path) -> None:
    writer, flushed = _write_flushed(tmp_path / "b", batches=4, per_batch=5)
    n = len(flushed)
    writer.close()
    data = writer.path.read_bytes()
    with open(writer.path, "rb") as f:
        last_chunk = max(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)
    for cut in (len(data) - 10, last_chunk + 20):
        cut_file = tmp_path / f"cut_{cut}.mcap"
        cut_file.write_bytes(data[:cut])
        reader = BagReader(cut_file)
        assert reader.truncated, cut
        assert any("cut short" in w for w in reader.warnings)
        got = list(reader.messages())
        expected = n if cut > last_chunk + 100 else n - 5
        assert len(got) == reader.message_count == expected, cut


def test_wrong_profile_and_bad_encoding_are_clear_errors(tmp_path: Path) -> None:
    path = tmp_path / "ros1.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros1", library="test")
        w.finish()
    with pytest.raises(BagError, match="profile 'ros1'"):
        BagReader(path)
    path = tmp_path / "json.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        schema = w.register_schema("x/msg/Y", "jsonschema", b"{}")
        w.register_channel("/j", "json", schema)
        w.finish()
    with pytest.raises(BagError, match="needs 'ros2msg' / 'cdr'"):
        BagReader(path)
    (tmp_path / "text.mcap").write_text("not an mcap file")
    with pytest.raises(BagError, match="not an MCAP file"):
        BagReader(tmp_path / "text.mcap")


def test_missing_or_malformed_metadata(written, tmp_path: Path) -> None:
    path, _ = written
    meta = path / "metadata.yaml"
    original = meta.read_text()
    meta.write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(BagError, match="not valid YAML"):
        BagReader(path)
    meta.write_text(original.replace("storage_identifier: mcap", "storage_identifier: sqlite3"))
    with pytest.raises(BagError, match="sqlite3"):
        BagReader(path)
    meta.write_text(original.replace("    - bag_0.mcap", "    - other.mcap"))
    with pytest.raises(BagError, match="do not exist"):
        BagReader(path)
    meta.write_text(original.replace("message_count: 20\n", "message_count: 21\n", 1))
    assert any("metadata.yaml says" in w for w in BagReader(path).warnings)
    meta.unlink()
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        BagReader(path)
    lenient = BagReader(path, require_metadata=False)
    assert lenient.message_count == 3 * N_STREAM + 1 and lenient.warnings
    with pytest.raises(BagError, match="does not exist"):
        BagReader(tmp_path / "nowhere")


def test_writer_refuses_non_empty_dir(tmp_path: Path) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "full")
    with pytest.raises(BagError, match="cannot be written"):
        BagWriter(tmp_path / "full" / "x" / "sub")
