"""rosbag2-compatible MCAP bags without rosbag2: message definitions, writer, tolerant reader.

A bag is a directory holding ``<name>_0.mcap`` and a ``metadata.yaml`` as rosbag2 Jazzy writes
them (metadata version 9, storage ``mcap``). The MCAP file uses profile ``ros2``, schema encoding
``ros2msg`` (the type's ``.msg`` text, then each dependency once after a line of 80 ``=`` and
``MSG: pkg/msg/Type``), message encoding ``cdr`` and zstd chunks. Each channel carries
``offered_qos_profiles`` (the YAML text rosbag2 stores) and ``topic_type_hash``.

Reading decodes each message into the installed message class (``BagReader.decode``). A channel
whose recorded schema lays the type out differently from the installed ``.msg`` (a bag recorded
before a message gained fields) is decoded by its own recorded schema (``mcap_ros2``) and copied
into the installed class by field name; fields the recorded layout lacks keep their defaults.

No rclpy node here: only ``rclpy.qos`` and ``rclpy.serialization`` (lazily, to build QoS profiles
and (de)serialize) and the message packages (lazily, to resolve types) are imported.
"""

from __future__ import annotations

import functools
import heapq
import importlib
import json
import os
import re
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from msg_defs.errors import LdogError

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
STORAGE_IDENTIFIER = "mcap"
METADATA_VERSION = 9
METADATA_FILE = "metadata.yaml"
ROS_DISTRO = "jazzy"
LIBRARY = "ldog_tools.recording.bag"
DEFINITION_SEPARATOR = "=" * 80
DEFAULT_CHUNK_SIZE = 1024 * 1024
"""Bytes of uncompressed messages per chunk (rosbag2's MCAP default is 768 KiB)."""
DEFAULT_FLUSH_PERIOD_S = 1.0
"""A chunk is closed and written out at least this often, so a kill loses at most this much."""
NS_PER_S = 1_000_000_000
MAX_DEFINITION_DEPTH = 50
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_ARRAY_SUFFIX = re.compile(r"\[[^\]]*\]$")
_BOUND_SUFFIX = re.compile(r"<=\d+$")
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")
_COMMENT = re.compile(r"#.*$")
_SEQUENCE_TYPE = re.compile(r"^sequence<([^,>]+)(?:,\s*\d+)?>$")
"""A rosidl field type ``sequence<T>`` or ``sequence<T, N>`` (bounded)."""
_FIXED_ARRAY_TYPE = re.compile(r"^(.+)\[\d+\]$")


class BagError(LdogError):
    """A bag cannot be written or read as asked; the message says which file and why."""


# --------------------------------------------------------------------------------------------
# Message types and definitions


def normalize_type_name(type_name: str, package_context: str | None = None) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` (or ``Type`` inside ``package_context``) -> ``pkg/msg/Type``."""
    if "/" not in type_name and package_context:
        type_name = f"{package_context}/{type_name}"
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return f"{match.group(1)}/msg/{match.group(3)}"


def _share_dirs(package: str) -> list[Path]:
    """Candidate ``share/<package>`` folders: the ament index, then this interpreter's prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    seen: list[Path] = []
    for prefix in prefixes:
        candidate = Path(prefix) / "share" / package
        if candidate not in seen:
            seen.append(candidate)
    return seen


def _interface_file(type_name: str, suffix: str) -> Path | None:
    package, _, name = normalize_type_name(type_name).split("/")
    for share in _share_dirs(package):
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def _field_types(text: str, package: str) -> list[str]:
    """Complex field types of a .msg text, normalized, sorted and unique (as rosbag2 orders them)."""
    deps: set[str] = set()
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        base = _BOUND_SUFFIX.sub("", _ARRAY_SUFFIX.sub("", stripped.split()[0]))
        if base in PRIMITIVE_TYPES:
            continue
        if base == "Header" and _interface_file(f"{package}/{base}", ".msg") is None:
            base = "std_msgs/Header"  # the ROS 1 shorthand
        deps.add(normalize_type_name(base, package))
    return sorted(deps)


@functools.lru_cache(maxsize=256)
def _msg_text(type_name: str) -> str:
    path = _interface_file(type_name, ".msg")
    if path is None:
        package = type_name.split("/")[0]
        raise BagError(f"no definition of {type_name}: share/{package}/msg/{type_name.split('/')[-1]}.msg "
                       f"not found under {', '.join(str(p.parent) for p in _share_dirs(package))}")
    return path.read_text()


@functools.lru_cache(maxsize=256)
def message_definition_text(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` as rosbag2 builds it.

    The type's ``.msg`` text, then each (transitive) dependency once, depth first in sorted
    order, each after a newline, 80 ``=`` and ``MSG: pkg/msg/Type``.
    """
    root = normalize_type_name(type_name)
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"definition of {root} nests deeper than {MAX_DEFINITION_DEPTH} levels")
        text = _msg_text(name)
        for dep in _field_types(text, name.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n" + append(dep, depth - 1)
        return text

    return append(root, MAX_DEFINITION_DEPTH)


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """The ``RIHS01_…`` type description hash of ``type_name`` (from its ``.json``), or ""."""
    name = normalize_type_name(type_name)
    path = _interface_file(name, ".json")
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text()).get("type_hashes", [])
    except (OSError, ValueError):
        return ""
    return next((h.get("hash_string", "") for h in hashes if h.get("type_name") == name), "")


def _layout(schema_text: str) -> tuple[str, ...]:
    """A ``ros2msg`` schema text without comments, blank lines and spacing: what fixes its CDR layout."""
    lines = (" ".join(_COMMENT.sub("", line).split()) for line in schema_text.splitlines())
    return tuple(line for line in lines if line)


@functools.lru_cache(maxsize=256)
def schema_is_current(type_name: str, schema_text: str) -> bool:
    """True when ``schema_text`` (a recorded schema of ``type_name``) has the installed type's layout."""
    try:
        current = message_definition_text(type_name)
    except BagError:
        return False
    return _layout(current) == _layout(schema_text)


def _message_field_type(type_text: str) -> tuple[str | None, bool]:
    """(nested message type or None, is an array) of a rosidl field type text such as
    ``std_msgs/Header``, ``sequence<geometry_msgs/Point>``, ``double[4]``, ``sequence<double>``."""
    element, array = type_text, False
    for pattern in (_SEQUENCE_TYPE, _FIXED_ARRAY_TYPE):
        match = pattern.match(element)
        if match:
            element, array = match.group(1).strip(), True
    return (element if "/" in element else None), array


def fill_message(cls: type, value: Any) -> Any:
    """A ``cls`` message with the fields of ``value`` (any object with attributes, e.g. one decoded by
    a recorded schema) copied by name, nested messages recursively; fields ``value`` lacks keep
    their defaults. BagError names a field whose recorded value does not fit the installed type."""
    msg = cls()
    for name, type_text in cls.get_fields_and_field_types().items():
        if not hasattr(value, name):
            continue
        got = getattr(value, name)
        nested, array = _message_field_type(type_text)
        if nested is not None:
            sub = message_class(nested)
            got = [fill_message(sub, v) for v in got] if array else fill_message(sub, got)
        try:
            setattr(msg, name, got)
        except (TypeError, ValueError, AssertionError) as exc:
            raise BagError(f"{cls.__name__}.{name}: the recorded value {got!r:.80} does not fit the installed "
                           f"type {type_text} ({exc})") from exc
    return msg


class MessageDecoder:
    """CDR bytes of a bag -> installed message objects, by the recorded schema where its layout differs."""

    def __init__(self) -> None:
        self._dynamic: dict[tuple[str, str], Any] = {}

    def decode(self, type_name: str, data: bytes, schema_text: str = "") -> Any:
        """The message of ``type_name`` in ``data``, recorded with ``schema_text`` ("" = the installed layout)."""
        from rclpy.serialization import deserialize_message

        cls = message_class(type_name)
        if not schema_text or schema_is_current(type_name, schema_text):
            return deserialize_message(data, cls)
        key = (type_name, schema_text)
        decoder = self._dynamic.get(key)
        if decoder is None:
            from mcap_ros2._dynamic import generate_dynamic

            try:
                decoder = generate_dynamic(type_name, schema_text)[type_name]
            except Exception as exc:  # the parser's errors have no common base class
                raise BagError(f"the recorded schema of {type_name} cannot be parsed: {exc}") from exc
            self._dynamic[key] = decoder
        try:
            decoded = decoder(data)
        except Exception as exc:  # a CDR reader error: the bytes do not match their recorded schema
            raise BagError(f"a {type_name} message does not decode by its recorded schema: {exc}") from exc
        return fill_message(cls, decoded)


def message_class(type_name: str) -> type:
    """The Python message class of ``pkg/msg/Type``; BagError if it is not installed."""
    package, _, name = normalize_type_name(type_name).split("/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"unknown message type {type_name!r}: {package}.msg.{name} cannot be imported "
                       f"in this environment ({exc})") from exc


# --------------------------------------------------------------------------------------------
# QoS profiles as rosbag2 stores them

_DURATION_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")


def qos_to_dict(qos: Any) -> dict[str, Any]:
    """An ``rclpy.qos.QoSProfile`` as the mapping rosbag2 (metadata version 9) writes."""
    def duration(d: Any) -> dict[str, int]:
        ns = d.nanoseconds if hasattr(d, "nanoseconds") else int(d)
        return {"sec": ns // NS_PER_S, "nsec": ns % NS_PER_S}

    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": duration(qos.deadline),
        "lifespan": duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_from_dict(profile: dict[str, Any]) -> Any:
    """The ``rclpy.qos.QoSProfile`` of a mapping from :func:`qos_to_dict` (names or rosbag2 ints)."""
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    def policy(enum: Any, value: Any) -> Any:
        if isinstance(value, int):
            return enum(value)
        try:
            return enum[str(value).upper()]
        except KeyError as exc:
            raise BagError(f"QoS policy value {value!r} is not one of "
                           f"{', '.join(m.name.lower() for m in enum)}") from exc

    def duration(key: str) -> Any:
        d = profile.get(key) or {"sec": 0, "nsec": 0}
        return Duration(nanoseconds=int(d["sec"]) * NS_PER_S + int(d["nsec"]))

    return QoSProfile(
        history=policy(HistoryPolicy, profile.get("history", "keep_last")),
        depth=int(profile.get("depth", 0)),
        reliability=policy(ReliabilityPolicy, profile.get("reliability", "reliable")),
        durability=policy(DurabilityPolicy, profile.get("durability", "volatile")),
        deadline=duration("deadline"),
        lifespan=duration("lifespan"),
        liveliness=policy(LivelinessPolicy, profile.get("liveliness", "system_default")),
        liveliness_lease_duration=duration("liveliness_lease_duration"),
        avoid_ros_namespace_conventions=bool(profile.get("avoid_ros_namespace_conventions", False)),
    )


def qos_yaml(profiles: Sequence[Any]) -> str:
    """The ``offered_qos_profiles`` text rosbag2 stores in a channel (yaml-cpp block style)."""
    dicts = [p if isinstance(p, dict) else qos_to_dict(p) for p in profiles]
    return _yaml_text(dicts).rstrip("\n") if dicts else "[]"


class _RosbagDumper(yaml.SafeDumper):
    """PyYAML's safe dumper with sequences indented under their key, as rosbag2 (yaml-cpp) writes them."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        return super().increase_indent(flow, False)


def _yaml_text(value: Any) -> str:
    """Block-style YAML of plain data, keys in their order."""
    return yaml.dump(value, Dumper=_RosbagDumper, default_flow_style=False, sort_keys=False, allow_unicode=True)


def parse_qos_yaml(text: str) -> list[dict[str, Any]]:
    """The profiles of an ``offered_qos_profiles`` text ("" -> [])."""
    if not text or not text.strip():
        return []
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f"offered_qos_profiles is not YAML: {exc}") from exc
    if not isinstance(loaded, list) or not all(isinstance(p, dict) for p in loaded):
        raise BagError(f"offered_qos_profiles is not a list of QoS mappings: {text[:80]!r}")
    return loaded


# --------------------------------------------------------------------------------------------
# Writing


def prepare_bag_dir(directory: str | Path) -> Path:
    """Create ``directory`` for a new bag; BagError if it holds files or cannot be written."""
    path = Path(directory)
    if path.exists():
        if not path.is_dir():
            raise BagError(f"bag output {path} exists and is not a directory")
        if any(path.iterdir()):
            raise BagError(f"bag output {path} already exists and is not empty; choose a new folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".ldog_write_probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise BagError(f"bag output {path} cannot be written: {exc.strerror or exc}") from exc
    return path


@dataclass
class _TopicRecord:
    name: str
    type: str
    qos: str
    type_hash: str
    channel_id: int
    count: int = 0


class BagWriter:
    """Writes one rosbag2-compatible MCAP bag; ``close()`` writes ``metadata.yaml``.

    ``write`` closes the current chunk whenever ``flush_period_s`` has passed since the last
    flush (and callers with quiet topics should call :meth:`maybe_flush` periodically), so a
    killed process leaves a file readable up to its last flushed chunk.
    """

    def __init__(self, directory: str | Path, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S, compress: bool = True) -> None:
        if chunk_size <= 0 or flush_period_s <= 0:
            raise BagError(f"chunk_size={chunk_size} and flush_period_s={flush_period_s} must be > 0")
        self.directory = prepare_bag_dir(directory)
        self.file_name = f"{self.directory.resolve().name}_0.mcap"
        self.path = self.directory / self.file_name
        self.flush_period_s = flush_period_s
        self._stream: BinaryIO = open(self.path, "wb")  # closed in close()
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD if compress else CompressionType.NONE)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._stream.flush()  # the header on disk at once: a recorder killed before its first flush leaves a valid bag
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _TopicRecord] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._last_flush = time.monotonic()
        self._pending = 0
        self.flush_count = 0
        self.closed = False

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self._topics.items()}

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def add_topic(self, name: str, type_name: str, qos: str | Sequence[Any] = "", *,
                  definition: str | None = None, topic_type_hash: str | None = None) -> None:
        """Register ``name`` of ``pkg/msg/Type`` with its offered QoS (YAML text or profiles)."""
        self._check_open()
        if name in self._topics:
            raise BagError(f"topic {name} is already in the bag")
        type_name = normalize_type_name(type_name)
        qos_text = qos if isinstance(qos, str) else qos_yaml(qos)
        if type_name not in self._schemas:
            text = message_definition_text(type_name) if definition is None else definition
            self._schemas[type_name] = self._writer.register_schema(type_name, SCHEMA_ENCODING, text.encode())
        digest = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        metadata = {"offered_qos_profiles": qos_text}
        if digest:
            metadata["topic_type_hash"] = digest
        channel_id = self._writer.register_channel(name, MESSAGE_ENCODING, self._schemas[type_name], metadata)
        self._topics[name] = _TopicRecord(name, type_name, qos_text, digest, channel_id)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        self._check_open()
        record = self._topics.get(topic)
        if record is None:
            raise BagError(f"topic {topic} was not added to the bag before writing")
        self._writer.add_message(record.channel_id, log_time_ns, bytes(data),
                                 log_time_ns if publish_time_ns is None else publish_time_ns, record.count)
        record.count += 1
        self._pending += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)
        self.maybe_flush()

    def maybe_flush(self) -> bool:
        """Flush if ``flush_period_s`` has passed since the last flush; True if it did."""
        if self.closed or time.monotonic() - self._last_flush < self.flush_period_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the current chunk and hand everything written so far to the OS (if anything)."""
        self._check_open()
        self._last_flush = time.monotonic()
        if self._pending:
            self._writer.flush()
            self._pending = 0
            self.flush_count += 1

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping of the bag as written so far."""
        start = self._start_ns or 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        topics = [{"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": MESSAGE_ENCODING,
                                      "offered_qos_profiles": parse_qos_yaml(t.qos),
                                      "type_description_hash": t.type_hash},
                   "message_count": t.count} for t in self._topics.values()]
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``. Idempotent."""
        if self.closed:
            return
        self._writer.finish()
        self._stream.close()
        self.closed = True
        text = _yaml_text({"rosbag2_bagfile_information": self.metadata()})
        tmp = self.directory / f".{METADATA_FILE}.tmp"
        tmp.write_text(text)
        tmp.replace(self.directory / METADATA_FILE)

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"bag {self.directory} is already closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag, as the MCAP channel (and metadata.yaml) describe it."""

    name: str
    type: str
    count: int
    offered_qos_profiles: str = ""
    type_hash: str = ""
    serialization_format: str = MESSAGE_ENCODING


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    data: bytes
    log_time_ns: int
    schema: str = field(default="", repr=False)
    """The channel's recorded schema text ("" = the installed layout of ``type``)."""


@dataclass
class _FileScan:
    path: Path
    complete: bool
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    problem: str = ""


def _read_header(path: Path) -> Header:
    try:
        with open(path, "rb") as f:
            record = next(StreamReader(f, skip_magic=False).records)
    except (McapError, StopIteration, OSError, ValueError) as exc:
        raise BagError(f"{path} is not an MCAP file: {exc}") from exc
    if not isinstance(record, Header):
        raise BagError(f"{path} does not start with an MCAP header")
    return record


def _iter_records(path: Path, problems: list[str]) -> Iterator[Any]:
    """Records of ``path`` in file order, chunks broken up; stops quietly at a cut, noting it.

    A chunk whose CRC or compression is damaged is skipped (noted); the records after it are read.
    """
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    try:
                        records = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:  # a damaged chunk: skip it, keep the rest
                        problems.append(f"{path.name}: damaged chunk of {record.message_start_time}.."
                                        f"{record.message_end_time} ns before byte {f.tell()} skipped "
                                        f"({type(exc).__name__}: {exc})")
                        continue
                    yield from (r for r in records if not isinstance(r, Message))
                    yield from sorted((r for r in records if isinstance(r, Message)), key=lambda m: m.log_time)
                else:
                    yield record
        except Exception as exc:  # any decoding failure means "cut short here"
            problems.append(f"{path.name}: cut short at byte {f.tell()} ({type(exc).__name__}: {exc})")


def _scan_file(path: Path) -> _FileScan:
    """Schemas, channels and counts of ``path``: from its summary, or by reading it through."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # a cut or damaged file has no readable summary
        summary = None
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        return _FileScan(path, True, dict(summary.schemas), dict(summary.channels),
                         dict(stats.channel_message_counts),
                         stats.message_start_time if stats.message_count else None,
                         stats.message_end_time if stats.message_count else None)
    problems: list[str] = []
    scan = _FileScan(path, False)
    for record in _iter_records(path, problems):
        if isinstance(record, Schema):
            scan.schemas[record.id] = record
        elif isinstance(record, Channel):
            scan.channels[record.id] = record
        elif isinstance(record, Message):
            scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
            t = record.log_time
            scan.start_ns = t if scan.start_ns is None else min(scan.start_ns, t)
            scan.end_ns = t if scan.end_ns is None else max(scan.end_ns, t)
        elif isinstance(record, Footer):
            scan.complete = True
    scan.problem = problems[0] if problems else ("" if scan.complete else f"{path.name}: no footer")
    return scan


def _load_metadata(directory: Path) -> dict[str, Any]:
    path = directory / METADATA_FILE
    try:
        loaded = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise BagError(f"{path} is not valid YAML: {exc}") from exc
    info = loaded.get("rosbag2_bagfile_information") if isinstance(loaded, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path} has no rosbag2_bagfile_information mapping")
    missing = [k for k in ("version", "storage_identifier", "relative_file_paths", "topics_with_message_count")
               if k not in info]
    if missing:
        raise BagError(f"{path} lacks {', '.join(missing)}")
    if info["storage_identifier"] != STORAGE_IDENTIFIER:
        raise BagError(f"{path}: storage_identifier {info['storage_identifier']!r} is not supported; "
                       f"only {STORAGE_IDENTIFIER!r}")
    if not isinstance(info["relative_file_paths"], list) or not info["relative_file_paths"]:
        raise BagError(f"{path}: relative_file_paths must be a non-empty list")
    return info


class BagReader:
    """Reads a bag directory (with ``metadata.yaml``) or a bare ``.mcap`` file.

    A file cut short (a killed recorder) is read up to its last complete chunk; ``truncated``
    says so and ``warnings`` says where. ``require_metadata=False`` accepts a bag directory
    without ``metadata.yaml`` (reading its ``.mcap`` files) with a warning instead of BagError.
    """

    def __init__(self, path: str | Path, *, require_metadata: bool = True) -> None:
        self.path = Path(path)
        self.warnings: list[str] = []
        self.metadata: dict[str, Any] | None = None
        self.files = self._resolve_files(require_metadata)
        scans = []
        for file in self.files:
            header = _read_header(file)
            if header.profile != PROFILE:
                raise BagError(f"{file} has MCAP profile {header.profile!r}; a ROS 2 bag needs {PROFILE!r}")
            scans.append(_scan_file(file))
        self._complete = [s.complete for s in scans]
        self.truncated = not all(self._complete)
        self.warnings += [s.problem for s in scans if s.problem]
        self._channels: dict[tuple[int, int], tuple[str, str, str]] = {}
        """(file index, channel id) -> (topic, type, recorded schema text)."""
        self._decoder = MessageDecoder()
        self.topics = self._collect_topics(scans)
        starts = [s.start_ns for s in scans if s.start_ns is not None]
        ends = [s.end_ns for s in scans if s.end_ns is not None]
        self.start_ns = min(starts) if starts else 0
        self.end_ns = max(ends) if ends else 0
        self._check_metadata()

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def types(self) -> dict[str, str]:
        return {name: t.type for name, t in self.topics.items()}

    def _resolve_files(self, require_metadata: bool) -> list[Path]:
        if self.path.is_file():
            return [self.path]
        if not self.path.is_dir():
            raise BagError(f"bag {self.path} does not exist")
        if (self.path / METADATA_FILE).is_file():
            self.metadata = _load_metadata(self.path)
            files = [self.path / p for p in self.metadata["relative_file_paths"]]
            missing = [str(f) for f in files if not f.is_file()]
            if missing:
                raise BagError(f"{self.path / METADATA_FILE} names files that do not exist: {', '.join(missing)}")
            return files
        files = sorted(self.path.glob("*.mcap"))
        message = f"bag {self.path} has no {METADATA_FILE} (was the recorder killed?)"
        if require_metadata or not files:
            hint = f"; read {files[0]} directly" if files else "; it holds no .mcap file either"
            raise BagError(message + hint)
        self.warnings.append(message + f"; reading {', '.join(f.name for f in files)}")
        return files

    def _collect_topics(self, scans: list[_FileScan]) -> dict[str, TopicInfo]:
        topics: dict[str, TopicInfo] = {}
        for index, scan in enumerate(scans):
            for channel_id, channel in scan.channels.items():
                schema = scan.schemas.get(channel.schema_id)
                if schema is None:
                    raise BagError(f"{scan.path}: channel {channel.topic} has no schema, its type is unknown")
                if schema.encoding != SCHEMA_ENCODING or channel.message_encoding != MESSAGE_ENCODING:
                    raise BagError(f"{scan.path}: channel {channel.topic} uses schema encoding "
                                   f"{schema.encoding!r} / message encoding {channel.message_encoding!r}; "
                                   f"a ROS 2 bag needs {SCHEMA_ENCODING!r} / {MESSAGE_ENCODING!r}")
                self._channels[(index, channel_id)] = (channel.topic, schema.name,
                                                       schema.data.decode(errors="replace"))
                count = scan.counts.get(channel_id, 0)
                previous = topics.get(channel.topic)
                if previous is not None:
                    if previous.type != schema.name:
                        raise BagError(f"topic {channel.topic} has two types: {previous.type} and {schema.name}")
                    count += previous.count
                topics[channel.topic] = TopicInfo(channel.topic, schema.name, count,
                                                  channel.metadata.get("offered_qos_profiles", ""),
                                                  channel.metadata.get("topic_type_hash", ""))
        return topics

    def _check_metadata(self) -> None:
        if self.metadata is None:
            return
        listed = self.metadata.get("topics_with_message_count") or []
        for entry in listed:
            meta = (entry or {}).get("topic_metadata") or {}
            name = meta.get("name")
            topic = self.topics.get(name)
            if topic is None:
                self.warnings.append(f"metadata.yaml lists {name}, which has no channel in the bag")
                continue
            if entry.get("message_count") != topic.count:
                self.warnings.append(f"metadata.yaml says {name} has {entry.get('message_count')} messages; "
                                     f"the file has {topic.count}")
            offered = meta.get("offered_qos_profiles", "")
            offered_list = parse_qos_yaml(offered) if isinstance(offered, str) else offered
            if offered_list != parse_qos_yaml(topic.offered_qos_profiles):
                self.warnings.append(f"metadata.yaml offered_qos_profiles of {name} differ from the channel's")

    def current_layout(self, topic: str) -> bool:
        """True when every channel of ``topic`` was recorded with the installed type's layout."""
        return all(schema_is_current(type_name, schema) for name, type_name, schema in self._channels.values()
                   if name == topic)

    def decode(self, message: BagMessage) -> Any:
        """``message`` as an installed message object (see the module docstring); BagError if it
        cannot be decoded."""
        return self._decoder.decode(message.type, message.data, message.schema)

    def current_data(self, message: BagMessage) -> bytes:
        """``message``'s CDR bytes in the installed layout: the recorded ones, or re-serialized."""
        if not message.schema or schema_is_current(message.type, message.schema):
            return message.data
        from rclpy.serialization import serialize_message

        return serialize_message(self.decode(message))

    def definitions(self) -> dict[str, str]:
        """Schema text of each type in the bag (from the first file that has it)."""
        result: dict[str, str] = {}
        for file in self.files:
            for record in _iter_records(file, []):
                if isinstance(record, Schema):
                    result.setdefault(record.name, record.data.decode())
                elif isinstance(record, Message):
                    break
        return result

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (per file; files in order), optionally in [start_ns, end_ns]."""
        wanted = set(topics) if topics is not None else None
        for index, (file, complete) in enumerate(zip(self.files, self._complete, strict=True)):
            source = self._complete_messages(file) if complete else self._stream_messages(file)
            for channel_id, log_time, data in source:
                topic, type_name, schema = self._channels.get((index, channel_id), ("", "", ""))
                if not topic or (wanted is not None and topic not in wanted):
                    continue
                if (start_ns is not None and log_time < start_ns) or (end_ns is not None and log_time > end_ns):
                    continue
                yield BagMessage(topic, type_name, data, log_time, schema)

    def _complete_messages(self, file: Path) -> Iterator[tuple[int, int, bytes]]:
        last = None
        with open(file, "rb") as f:
            try:
                for _schema, channel, message in make_reader(f, validate_crcs=True).iter_messages(
                        log_time_order=True):
                    last = message.log_time
                    yield channel.id, message.log_time, message.data
                return
            except Exception as exc:  # a damaged chunk: read the rest chunk by chunk, skipping it
                self.truncated = True
                self.warnings.append(f"{file.name}: damaged after {f.tell()} bytes ({type(exc).__name__}: {exc}); "
                                     f"reading the readable chunks")
        problems: list[str] = []
        for channel_id, log_time, data in self._stream_messages(file, problems):
            if last is None or log_time > last:
                yield channel_id, log_time, data
        self.warnings += problems

    def _stream_messages(self, file: Path, problems: list[str] | None = None) -> Iterator[tuple[int, int, bytes]]:
        """Messages of a cut file, merged by time across chunks with a small look-ahead heap."""
        heap: list[tuple[int, int, int, bytes]] = []
        for seq, record in enumerate(_iter_records(file, [] if problems is None else problems)):
            if isinstance(record, Message):
                heapq.heappush(heap, (record.log_time, seq, record.channel_id, record.data))
                if len(heap) > _REORDER_WINDOW:
                    t, _, channel_id, data = heapq.heappop(heap)
                    yield channel_id, t, data
        while heap:
            t, _, channel_id, data = heapq.heappop(heap)
            yield channel_id, t, data

    def summary(self) -> str:
        """A short human-readable description (like ``ros2 bag info``)."""
        lines = [f"bag {self.path}: {self.message_count} messages, {self.duration_ns / NS_PER_S:.3f} s"
                 + (" (TRUNCATED)" if self.truncated else "")]
        lines += [f"  {t.name} [{t.type}] {t.count}" for t in self.topics.values()]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


_REORDER_WINDOW = 1024
"""Messages held back when merging a cut file by time (its chunks overlap only a little)."""


def iter_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, bytes, int]]:
    """``(topic, type, cdr_bytes, log_time_ns)`` of a bag dir or ``.mcap``, in time order."""
    reader = BagReader(path, require_metadata=False)
    for m in reader.messages(topics):
        yield m.topic, m.type, m.data, m.log_time_ns
