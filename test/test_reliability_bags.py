"""Damaged bags: a corrupted chunk is named, skipped, and everything else is read.

Reference: the messages written (known payloads); after flipping bytes inside one chunk
(found through the file's own chunk index), the reader must return exactly the messages
of every other chunk, say which chunk was damaged, and mark the bag truncated.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from ldog_tools.faults.fault_report import record_row
from ldog_tools.recording.bag import BagReader, BagWriter

pytestmark = pytest.mark.reliability
N = 400
FLUSH_EVERY = 40
CORRUPT_BYTES = 8


def _write(directory: Path, compress: bool) -> Path:
    w = BagWriter(directory, chunk_size=2000, compress=compress)
    w.add_topic("/a", "std_msgs/msg/String")
    for i in range(N):
        w.write("/a", serialize_message(String(data=f"m{i:04d}" * 8)), (i + 1) * 1000)
        if i % FLUSH_EVERY == 0:
            w.flush()
    w.close()
    return w.path


@pytest.mark.parametrize("compress", [True, False], ids=["zstd", "uncompressed-crc"])
def test_corrupted_chunk_is_skipped_and_named(tmp_path, compress):
    path = _write(tmp_path / "bag", compress)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    middle = bad.chunk_start_offset + bad.chunk_length // 2
    for i in range(middle, middle + CORRUPT_BYTES):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    expected = {f"m{i:04d}" * 8 for i in range(N) if not bad.message_start_time <= (i + 1) * 1000
                <= bad.message_end_time}
    reader = BagReader(tmp_path / "bag")
    got = [deserialize_message(m.data, String).data for m in reader.messages()]
    assert set(got) == expected and len(got) == len(expected)
    assert reader.truncated
    assert any("damaged chunk" in w and f"{bad.message_start_time}..{bad.message_end_time}" in w
               for w in reader.warnings), reader.warnings
    record_row("bag: corrupted chunk", 1, 1, N - len(got), f"{'zstd' if compress else 'CRC'}: chunk named, rest read")


FOREIGN_TYPE = "foo_msgs/msg/Bar"
FOREIGN_N = 5
KNOWN_N = 7


def _foreign_bag(path: Path) -> Path:
    """A bare ros2-profile MCAP written with the mcap library: one topic of a type nobody here has."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        foreign = w.register_schema(FOREIGN_TYPE, "ros2msg", b"int32 x\n")
        known = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        ch_foreign = w.register_channel("/foreign", "cdr", foreign)
        ch_known = w.register_channel("/known", "cdr", known)
        for i in range(FOREIGN_N):
            w.add_message(ch_foreign, log_time=(i + 1) * 1000, data=b"\x00\x01\x00\x00" + bytes(4),
                          publish_time=(i + 1) * 1000)
        for i in range(KNOWN_N):
            w.add_message(ch_known, log_time=(i + 1) * 1000 + 500, data=serialize_message(String(data=f"k{i}")),
                          publish_time=(i + 1) * 1000 + 500)
        w.finish()
    return path


def test_foreign_type_is_named_and_the_rest_replays(tmp_path):
    """A bag with a message type this install cannot import: the reader lists it, ``ldog_replay``
    says which topic it skips and why, and replays the others (counted in its summary line)."""
    import subprocess

    import ros_util

    bag = _foreign_bag(tmp_path / "foreign.mcap")
    reader = BagReader(bag)
    assert reader.topics["/foreign"].type == FOREIGN_TYPE and reader.topics["/foreign"].count == FOREIGN_N
    result = subprocess.run([str(ros_util.VENV_BIN / "ldog_replay"), str(bag)],
                            env=ros_util.ros_env(ros_util.fresh_domain_id()), capture_output=True, text=True,
                            timeout=120)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert "/foreign skipped" in text and FOREIGN_TYPE in text, text
    assert "Traceback" not in text
    assert f"published {KNOWN_N} messages on 1 topics" in result.stdout, result.stdout
    record_row("bag: foreign message type", 1, 1, FOREIGN_N, "topic named and skipped, the rest replayed")
