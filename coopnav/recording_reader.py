"""A finished recording's messages in log-time order, as mcap's `iter_messages(log_time_order=True)` gives them,
in a fraction of its time.

mcap's reader keeps its merge of overlapping chunks in a heap of Python objects compared by a Python `__lt__`,
and builds a Message object of every record: over a full paper mission (566 000 messages) about two thirds of
the analysis's time. Here the heap holds tuples, which compare in C, and a chunk's records are read with
struct. The order is mcap's exactly: by log time, ties by the chunk's offset in the file, then by the record's
place in its chunk; a chunk enters the merge at its first message's time (ChunkIndex.message_start_time).
The chunk layout is the MCAP specification's (https://mcap.dev/spec): a record is opcode (u8), length (u64),
body; a Chunk's body: message start time, end time, uncompressed size (u64 each), CRC (u32), compression
(u32-prefixed string), records (u64-prefixed bytes); a Message's: channel id (u16), sequence (u32), log time,
publish time (u64 each), data.
"""

from __future__ import annotations

import heapq
import struct
from collections.abc import Iterable, Iterator
from typing import BinaryIO

from mcap.reader import make_reader

OP_CHUNK, OP_MESSAGE = 0x06, 0x05
_RECORD = struct.Struct("<BQ")
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression's length
_MESSAGE = struct.Struct("<HIQQ")


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unknown MCAP chunk compression {compression!r}")


def _chunk_records(f: BinaryIO, offset: int) -> bytes:
    f.seek(offset)
    opcode, length = _RECORD.unpack(f.read(_RECORD.size))
    if opcode != OP_CHUNK:
        raise ValueError(f"no MCAP chunk at offset {offset}")
    body = f.read(length)
    _, _, size, _, n = _CHUNK.unpack_from(body)
    compression = body[_CHUNK.size : _CHUNK.size + n].decode()
    at = _CHUNK.size + n
    (records_length,) = struct.unpack_from("<Q", body, at)
    return _decompress(compression, body[at + 8 : at + 8 + records_length], size)


def ordered_messages(f: BinaryIO, topics: Iterable[str] | None = None, summary=None) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, schema name, log time ns, data) of every message on `topics` (None: all), in log-time order;
    summary: the file's, if read already. ValueError without a summary with chunk indexes (an unfinished file:
    read it record by record instead)."""
    if summary is None:
        try:
            summary = make_reader(f).get_summary()
        except Exception as e:  # mcap's own errors on a file cut short (a record length past its end, ...)
            raise ValueError(f"no readable summary ({type(e).__name__})") from e
    if summary is None or not summary.chunk_indexes:
        raise ValueError("no summary with chunk indexes")
    names = {cid: (c.topic, summary.schemas[c.schema_id].name if c.schema_id else "")
             for cid, c in summary.channels.items()}  # fmt: skip
    wanted = set(names) if topics is None else {cid for cid, (t, _) in names.items() if t in set(topics)}
    heap: list[tuple] = [(ci.message_start_time, ci.chunk_start_offset, -1, b"")
                         for ci in summary.chunk_indexes
                         if topics is None or not ci.message_index_offsets or wanted & ci.message_index_offsets.keys()]  # fmt: skip
    heapq.heapify(heap)
    while heap:
        log_time, chunk_offset, at, item = heapq.heappop(heap)
        if at >= 0:
            yield item
            continue
        data = _chunk_records(f, chunk_offset)
        i, end = 0, len(data)
        while i < end:
            opcode, length = _RECORD.unpack_from(data, i)
            body = i + _RECORD.size
            if opcode == OP_MESSAGE:
                channel, _, t, _ = _MESSAGE.unpack_from(data, body)
                if channel in wanted:
                    topic, schema = names[channel]
                    heapq.heappush(heap, (t, chunk_offset, i, (topic, schema, t, data[body + _MESSAGE.size : body + length])))
            i = body + length
