"""Damaged bags (issue #7): a corrupted chunk is named, skipped, and everything else is read.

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

from ldog_tools.bag import BagReader, BagWriter
from ldog_tools.fault_report import record_row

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
