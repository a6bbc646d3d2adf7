"""MCAP inspection and recovery that work on unfinished files (no footer)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

MAGIC = b"\x89MCAP0\r\n"


class NotMcap(Exception):
    pass


@dataclass
class Info:
    path: str
    complete: bool = True
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    channels: dict[str, tuple[str, int]] = field(default_factory=dict)  # topic -> (schema, count)
    metadata: list[str] = field(default_factory=list)
    error: str = ""


def check_magic(path: Path) -> None:
    """Raises NotMcap (one readable line) unless path exists and starts with the MCAP magic."""
    if not path.exists():
        raise NotMcap(f"{path}: no such file")
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise NotMcap(f"{path}: not an MCAP file (bad magic)")


def finished(path: Path) -> bool:
    """Whether the file ends with the closing magic a writer's finish() writes last (O(1); `info`
    reads every record)."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            return False
        f.seek(0, 2)
        if f.tell() < 2 * len(MAGIC):
            return False
        f.seek(-len(MAGIC), 2)
        return f.read() == MAGIC


def set_aside_unfinished(path: Path) -> Path | None:
    """Move an unfinished recording at `path` to <name>.<k>.partial (the first k free), so nothing
    overwrites it; a missing, empty or finished file stays. Returns where it went."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0 or finished(path):
        return None
    k = 1
    while (kept := path.with_name(f"{path.name}.{k}.partial")).exists():
        k += 1
    path.replace(kept)
    return kept


def scan(path: Path):
    """Yield (schema, channel, message | metadata) records until the data ends or breaks."""
    check_magic(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    yield schemas.get(ch.schema_id) if ch else None, ch, rec
                elif isinstance(rec, Metadata):
                    yield None, None, rec
        except (McapError, EOFError, ValueError, OSError) as e:
            yield None, None, e
        except Exception as e:  # a truncated chunk can surface as anything from the decompressor
            yield None, None, e


def info(path: Path) -> Info:
    path = Path(path)
    out = Info(str(path))
    counts: Counter = Counter()
    types: dict[str, str] = {}
    for schema, channel, rec in scan(path):
        if isinstance(rec, Exception):
            out.complete = False
            out.error = f"{type(rec).__name__}: {rec}"
        elif isinstance(rec, Metadata):
            out.metadata.append(rec.name)
        elif channel is not None:
            counts[channel.topic] += 1
            types[channel.topic] = schema.name if schema else ""
            out.messages += 1
            out.start_ns = rec.log_time if out.start_ns is None else min(out.start_ns, rec.log_time)
            out.end_ns = rec.log_time if out.end_ns is None else max(out.end_ns, rec.log_time)
    out.complete = out.complete and finished(path)
    out.channels = {t: (types[t], counts[t]) for t in sorted(counts)}
    return out


def info_text(i: Info) -> str:
    span = 0.0 if i.start_ns is None else (i.end_ns - i.start_ns) / 1e9
    lines = [
        f"file:      {i.path}",
        f"complete:  {'yes' if i.complete else 'NO (no footer: run `coopnav mcap recover`)'}{'  ' + i.error if i.error else ''}",
        f"messages:  {i.messages}",
        f"sim time:  {0 if i.start_ns is None else i.start_ns / 1e9:.3f} .. {0 if i.end_ns is None else i.end_ns / 1e9:.3f} s ({span:.1f} s)",
        f"metadata:  {', '.join(i.metadata) or '(none)'}",
        "channels:",
    ]
    for topic, (schema, n) in i.channels.items():
        rate = f"{n / span:8.2f} msg/s" if span > 0 else ""
        lines.append(f"  {topic:40s} {schema:32s} {n:8d} {rate}")
    return "\n".join(lines)


def recover(src: Path, dst: Path) -> int:
    """Rewrite every complete record of `src` (possibly footer-less) into a finished `dst`."""
    src, dst = Path(src), Path(dst)
    n = 0
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="coopnav-recover")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, rec in scan(src):
            if isinstance(rec, Exception):
                break
            if isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
                continue
            if channel is None:
                continue
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channel_ids:
                channel_ids[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0), dict(channel.metadata)
                )
            w.add_message(channel_ids[channel.id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
            n += 1
        w.add_metadata("recovery", {"source": str(src), "messages": str(n)})
        w.finish()
    return n
