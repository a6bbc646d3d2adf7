"""MCAP recordings: one channel per Zenoh key, self-describing protobuf schemas.

Format (what every reader of a coopnav recording may rely on):
  channel topic = Zenoh key, message_encoding = "protobuf",
  schema name = full type name (coopnav.v1.* or foxglove.*), schema data = FileDescriptorSet,
  log_time = publish_time = sim time (ns) of the message (Header.stamp_ns),
  metadata "scenario" {"name", "toml"} and "config/<node>" {"json"}.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from coopnav import schemas

CHUNK_SIZE = 64 * 1024  # small chunks: a killed writer loses at most one chunk


class RecordingWriter:
    def __init__(self, stream: BinaryIO, chunk_size: int = CHUNK_SIZE, compression: str = "zstd"):
        self.stream = stream
        self.writer = Writer(
            stream,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
        )
        self.writer.start(profile="", library="coopnav")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.count = 0

    def channel(self, key: str, type_name: str) -> int:
        cid = self._channels.get(key)
        if cid is None:
            sid = self._schemas.get(type_name)
            if sid is None:
                sid = self.writer.register_schema(
                    name=type_name, encoding="protobuf", data=schemas.file_descriptor_set_for(type_name)
                )
                self._schemas[type_name] = sid
            cid = self.writer.register_channel(topic=key, message_encoding="protobuf", schema_id=sid)
            self._channels[key] = cid
        return cid

    def write(self, key: str, type_name: str, payload: bytes, log_time_ns: int) -> None:
        cid = self.channel(key, type_name)
        self.writer.add_message(channel_id=cid, log_time=log_time_ns, publish_time=log_time_ns, data=payload)
        self.count += 1

    def write_msg(self, key: str, msg, log_time_ns: int | None = None) -> None:
        """Write a coopnav.v1 message (tests, tools)."""
        t = msg.header.stamp_ns if log_time_ns is None else log_time_ns
        self.write(key, msg.DESCRIPTOR.full_name, msg.SerializeToString(), t)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self.writer.add_metadata(name, data)

    def flush(self) -> None:
        """Close the open chunk and flush it to the OS: a later SIGKILL loses nothing before this."""
        self.writer.flush()

    def finish(self) -> None:
        self.writer.finish()


@dataclass
class Record:
    key: str
    type_name: str
    log_time_ns: int
    data: bytes

    def decode(self) -> Any:
        return schemas.decode(self.type_name, self.data)


def iter_records(path: str, keys: set[str] | None = None) -> Iterator[Record]:
    """Records in log-time order (needs a finished file; see coopnav mcap recover)."""
    from coopnav.recording_reader import ordered_messages

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes:  # mcap reads such a file record by record
            for schema, channel, message in reader.iter_messages(topics=list(keys) if keys else None):
                yield Record(channel.topic, schema.name if schema else "", message.log_time, message.data)
            return
        for topic, schema_name, log_time, data in ordered_messages(f, keys or None, summary):
            yield Record(topic, schema_name, log_time, data)


def recorded_config(metadata: dict[str, dict[str, str]], node_id: str) -> dict:
    """A node's effective config as a recording holds it (its `config/<node>` metadata, written by the
    recorder); {} when absent or unreadable."""
    text = metadata.get(f"config/{node_id}", {}).get("json", "")
    try:
        return json.loads(text) if text else {}
    except json.JSONDecodeError:
        return {}


def read_metadata(path: str) -> dict[str, dict[str, str]]:
    """The recording's metadata records by name. Raises mcaptools.NotMcap (one readable line) for a
    file that is not an MCAP, or one without its footer (its summary is where metadata is indexed)."""
    from coopnav import mcaptools

    mcaptools.check_magic(Path(path))
    if not mcaptools.finished(Path(path)):
        raise mcaptools.NotMcap(
            f"{path}: unfinished recording (no footer: its writer was killed); "
            f"salvage it first: coopnav mcap recover {path}"
        )
    with open(path, "rb") as f:
        reader = make_reader(f)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
