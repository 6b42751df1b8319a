"""rosbag2 bags in MCAP: writing (as rosbag2's mcap plugin does), reading (also truncated files),
reindexing a bag whose writer was killed, and a summary for `rswa bag info`.

A bag is a directory: `<name>_0.mcap`, `<name>_1.mcap`, ... (profile `ros2`, `cdr` messages,
`ros2msg` schemas with their dependencies, `offered_qos_profiles` channel metadata) and a
`metadata.yaml` in the rosbag2 format (version 5). No rclpy import: the nodes hand over raw bytes.
"""

from __future__ import annotations

import io
import os
import re
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import yaml

BAG_VERSION = 5
SEPARATOR = "=" * 80
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
              "uint32", "int64", "uint64", "string", "wstring"}


METADATA = "metadata.yaml"  # rosbag2's index of a bag directory


def is_bag(path: str | Path) -> bool:
    path = Path(path)
    return (path / METADATA).exists() or path.suffix == ".mcap"


class BagError(ValueError):
    """A bag that cannot be read as asked; the message is one line for the user."""


def _msg_file(msgtype: str) -> Path:
    """share/<pkg>/<kind>/<Name>.msg under the ament prefixes; a pip venv is its own prefix."""
    package, kind, name = msgtype.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        path = Path(prefix) / "share" / package / kind / f"{name}.msg"
        if path.with_suffix(".srv" if kind == "srv" else ".msg").exists():
            return path
    raise BagError(f"no definition of {msgtype} under {prefixes} (is {package} installed?)")


def _definition_text(msgtype: str) -> str:
    """A type's .msg text; a service's Request, Response and Event types are made from its .srv."""
    package, kind, name = msgtype.split("/")
    if kind != "srv":
        return _msg_file(msgtype).read_text()
    service, _, part = name.rpartition("_")
    if part == "Event":
        return (f"service_msgs/ServiceEventInfo info\n{package}/srv/{service}_Request[<=1] request\n"
                f"{package}/srv/{service}_Response[<=1] response\n")
    lines = _msg_file(f"{package}/srv/{service}").with_suffix(".srv").read_text().splitlines()
    split = [line.strip() for line in lines].index("---")
    return "\n".join(lines[:split] if part == "Request" else lines[split + 1:]) + "\n"


def message_definition(msgtype: str) -> str:
    """The full .msg text of `pkg/msg/Name` followed by every dependency, as rosbag2 stores it."""
    seen: dict[str, str] = {}

    def visit(t: str) -> None:
        if t in seen:
            return
        text = _definition_text(t)
        seen[t] = text
        package = t.split("/")[0]
        for line in text.splitlines():
            tokens = line.split("#", 1)[0].split()
            if not tokens:
                continue
            base = re.sub(r"\[.*?\]$", "", tokens[0]).split("<=")[0]  # drop array and string bounds
            if base in PRIMITIVES:  # constants are always primitives too
                continue
            if base == "Header":
                base = "std_msgs/Header"
            parts = base.split("/")
            visit(base if len(parts) == 3 else f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2
                  else f"{package}/msg/{base}")

    visit(msgtype)
    main, *deps = seen.items()
    parts = [main[1].rstrip("\n")]
    for name, text in deps:
        parts.append(f"{SEPARATOR}\nMSG: {name.replace('/msg/', '/')}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


def qos_yaml(reliable: bool, transient_local: bool, depth: int) -> str:
    """offered_qos_profiles as rosbag2 writes them (one publisher)."""
    infinite = {"sec": 9223372036, "nsec": 854775807}
    return yaml.safe_dump([{
        "history": "keep_last", "depth": depth, "reliability": "reliable" if reliable else "best_effort",
        "durability": "transient_local" if transient_local else "volatile", "deadline": infinite,
        "lifespan": infinite, "liveliness": "automatic", "liveliness_lease_duration": infinite,
        "avoid_ros_namespace_conventions": False}], sort_keys=False)


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    qos: str = ""
    count: int = 0


@dataclass
class FileInfo:
    path: str
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0


class BagWriter:
    """Append messages (serialised CDR bytes) to a rosbag2 MCAP bag; split by size or duration."""

    def __init__(self, directory: str | Path, compression: str = "zstd", chunk_size: int = 256 * 1024,
                 split_bytes: int = 0, split_seconds: float = 0.0):
        from mcap.writer import CompressionType

        self.dir = Path(directory)
        if self.dir.exists() and any(self.dir.iterdir()):
            raise BagError(f"{self.dir} exists and is not empty")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                            "none": CompressionType.NONE}[compression]
        self.chunk_size, self.split_bytes, self.split_seconds = chunk_size, split_bytes, split_seconds
        self.topics: dict[str, TopicInfo] = {}
        self.files: list[FileInfo] = []
        self._writer = None
        self._open_file()

    def _open_file(self) -> None:
        from mcap.writer import Writer

        info = FileInfo(path=f"{self.dir.name}_{len(self.files)}.mcap")
        self.files.append(info)
        # Flushed after every message: a chunk is on disk as soon as the writer closes it, so
        # a SIGKILL loses at most the chunk being filled.
        self._stream = open(self.dir / info.path, "wb")
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=self.compression)
        self._writer.start(profile="ros2", library="rswa")
        self._channels: dict[str, int] = {}
        self._opened_ns = time.time_ns()
        self.write_metadata()  # a bag from the start; `rswa bag reindex` fixes the counts after a kill

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            t = self.topics[topic]
            schema = self._writer.register_schema(t.msgtype, "ros2msg", message_definition(t.msgtype).encode())
            self._channels[topic] = self._writer.register_channel(topic, "cdr", schema,
                                                                  {"offered_qos_profiles": t.qos})
        return self._channels[topic]

    def add_topic(self, topic: str, msgtype: str, qos: str) -> None:
        self.topics.setdefault(topic, TopicInfo(topic, msgtype, qos))

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        info = self.files[-1]
        if info.count and ((self.split_bytes and self._stream.tell() >= self.split_bytes) or
                           (self.split_seconds and log_time_ns - info.start_ns >= self.split_seconds * 1e9)):
            self._close_file()
            self._open_file()
            info = self.files[-1]
        channel = self._channel(topic)
        self._writer.add_message(channel, log_time=log_time_ns, data=data, publish_time=log_time_ns,
                                 sequence=self.topics[topic].count)
        self._stream.flush()
        self.topics[topic].count += 1
        info.start_ns = info.start_ns or log_time_ns
        info.end_ns, info.count = log_time_ns, info.count + 1

    def _close_file(self) -> None:
        self._writer.finish()
        self._stream.close()

    def close(self) -> None:
        self._close_file()
        self.write_metadata()

    def write_metadata(self) -> None:
        write_metadata(self.dir, list(self.topics.values()), self.files)


def write_metadata(directory: Path, topics: list[TopicInfo], files: list[FileInfo]) -> None:
    counted = [f for f in files if f.count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    doc = {"rosbag2_bagfile_information": {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(t.count for t in topics),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": t.qos}, "message_count": t.count} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                   "duration": {"nanoseconds": f.end_ns - f.start_ns}, "message_count": f.count} for f in files],
    }}
    tmp = directory / f"{METADATA}.tmp"
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False))
    os.replace(tmp, directory / METADATA)


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    qos: str = ""  # the channel's offered_qos_profiles (rosbag2's YAML), "" when the bag has none


@dataclass
class ReadReport:
    files: int = 0
    messages: int = 0
    truncated: list[str] = field(default_factory=list)  # "file: what happened"


def _mcap_files(bag: Path) -> list[Path]:
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag (a rosbag2 directory or an .mcap file)")
    meta = bag / METADATA
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [bag / Path(p).name for p in info["relative_file_paths"]]
        except (yaml.YAMLError, KeyError, TypeError) as e:
            raise BagError(f"{meta}: not a rosbag2 metadata file ({e})") from None
        if info.get("storage_identifier") != "mcap":
            raise BagError(f"{bag}: storage {info.get('storage_identifier')!r} is not mcap")
        return [f for f in files if f.exists()] or sorted(bag.glob("*.mcap"))
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no {METADATA} and no .mcap files")
    return files


def bag_topics(bag: str | Path) -> dict[str, str]:
    """Topic -> type of every channel, from each file's summary. A file without one (its writer was
    killed) is refused: `rswa bag reindex` writes it complete."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    topics: dict[str, str] = {}
    for path in _mcap_files(Path(bag)):
        with open(path, "rb") as f:
            try:
                summary = make_reader(f).get_summary()
            except (McapError, struct.error, EOFError, ValueError) as e:
                summary, why = None, type(e).__name__
            else:
                why = "no summary"
        if summary is None:
            raise BagError(f"{path}: truncated ({why}: its writer did not finish); `rswa bag reindex {bag}` "
                           "keeps what is readable")
        schemas = {sid: s.name for sid, s in summary.schemas.items()}
        for channel in summary.channels.values():
            topics[channel.topic] = schemas.get(channel.schema_id, "")
    return topics


def read_messages(bag: str | Path, topics: set[str] | None = None, report: ReadReport | None = None
                  ) -> Iterator[BagMessage]:
    """Every readable message in log-time order per file. A truncated file (writer killed) yields
    what its complete chunks hold and is noted in `report.truncated`."""
    from mcap import records
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader

    report = report if report is not None else ReadReport()
    for path in _mcap_files(Path(bag)):
        report.files += 1
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str, str]] = {}  # id -> (topic, type, offered QoS)

        def take(record) -> None:
            if isinstance(record, records.Schema):
                schemas[record.id] = record.name
            elif isinstance(record, records.Channel):
                if record.message_encoding != "cdr":
                    raise BagError(f"{path}: topic {record.topic} is {record.message_encoding}, not cdr")
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ""),
                                       record.metadata.get("offered_qos_profiles", ""))

        with open(path, "rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise BagError(f"{path}: not an MCAP file")
            f.seek(0)
            try:
                for record in StreamReader(f, emit_chunks=True).records:
                    if isinstance(record, records.Chunk):
                        for channel_id, log_time, data in _chunk_messages(record, take):
                            topic, msgtype, qos = channels[channel_id]
                            if topics is None or topic in topics:
                                report.messages += 1
                                yield BagMessage(topic, msgtype, log_time, data, qos)
                    elif isinstance(record, records.Message):
                        topic, msgtype, qos = channels[record.channel_id]
                        if topics is None or topic in topics:
                            report.messages += 1
                            yield BagMessage(topic, msgtype, record.log_time, bytes(record.data), qos)
                    elif isinstance(record, records.Footer):
                        break
                    else:
                        take(record)
            except BagError:
                raise
            except (McapError, struct.error, EOFError, ValueError, KeyError) as e:
                report.truncated.append(f"{path.name}: stopped at byte {f.tell()} ({type(e).__name__})")


_MESSAGE_HEAD = struct.Struct("<HIQQ")  # an MCAP Message record: channel id, sequence, log time, publish time


def _chunk_messages(chunk, take) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, data) of each message in a chunk, parsed here: mcap's record objects
    cost several times the bytes' own handling. Schemas and channels go to take()."""
    from mcap import records
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.stream_reader import get_chunk_data_stream

    stream, length = get_chunk_data_stream(chunk)
    data = stream.read(length)
    pos, unpack = 0, _MESSAGE_HEAD.unpack_from
    while pos < length:
        opcode, (size,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        body, pos = pos + 9, pos + 9 + size
        if opcode == Opcode.MESSAGE:
            channel_id, _, log_time, _ = unpack(data, body)
            yield channel_id, log_time, data[body + 22:pos]
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            cls = records.Schema if opcode == Opcode.SCHEMA else records.Channel
            take(cls.read(ReadDataStream(io.BytesIO(data[body:pos]))))


def reindex(bag: str | Path) -> ReadReport:
    """Rebuild a bag whose writer died: rewrite each truncated MCAP file complete (its readable
    messages), and write metadata.yaml from what is there."""
    from mcap.writer import Writer

    bag = Path(bag)
    report = ReadReport()
    topics: dict[str, TopicInfo] = {}
    files: list[FileInfo] = []
    old_qos = _qos_from_metadata(bag)
    for path in _mcap_files(bag):
        file_report = ReadReport()
        messages = list(read_messages(path, report=file_report))
        info = FileInfo(path=path.name)
        for m in messages:
            t = topics.setdefault(m.topic, TopicInfo(m.topic, m.msgtype, old_qos.get(m.topic, "")))
            t.count += 1
            info.count += 1
            info.start_ns = min(info.start_ns or m.log_time_ns, m.log_time_ns)
            info.end_ns = max(info.end_ns, m.log_time_ns)
        if file_report.truncated:
            tmp = path.with_suffix(".mcap.tmp")
            with open(tmp, "wb") as out:
                w = Writer(out)
                w.start(profile="ros2", library="rswa reindex")
                channels: dict[str, int] = {}
                for m in messages:
                    if m.topic not in channels:
                        sid = w.register_schema(m.msgtype, "ros2msg", message_definition(m.msgtype).encode())
                        channels[m.topic] = w.register_channel(
                            m.topic, "cdr", sid, {"offered_qos_profiles": topics[m.topic].qos})
                    w.add_message(channels[m.topic], log_time=m.log_time_ns, data=m.data,
                                  publish_time=m.log_time_ns)
                w.finish()
            os.replace(tmp, path)
        files.append(info)
        report.files += 1
        report.messages += len(messages)
        report.truncated += file_report.truncated
    write_metadata(bag, list(topics.values()), files)
    return report


def _qos_from_metadata(bag: Path) -> dict[str, str]:
    try:
        info = yaml.safe_load((bag / METADATA).read_text())["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"]: t["topic_metadata"].get("offered_qos_profiles", "")
                for t in info["topics_with_message_count"]}
    except Exception:  # no or broken metadata: reindex is what rebuilds it
        return {}
