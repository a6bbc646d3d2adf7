"""Recorder core: writes every bus sample into one MCAP, crash-safe.

Log time is the message's own sim-time stamp (Header.stamp_ns, read without a
full decode); foxglove.* messages carry their own timestamp type, so they get
the recorder's current sim time. A flush closes the open chunk and hands it to
the OS, every `flush_every` messages and every second of sim time, so a SIGKILL
loses only what arrived since the last flush.
"""

from __future__ import annotations

import json
from typing import BinaryIO

from coopnav.recording import RecordingWriter
from coopnav.schemas import header_stamp_ns


class RecorderCore:
    def __init__(self, stream: BinaryIO, flush_every: int = 200, chunk_size: int = 64 * 1024):
        self.stream = stream
        self.writer = RecordingWriter(stream, chunk_size=chunk_size)
        self.flush_every = flush_every
        self.messages = 0
        self.unknown_type = 0
        self._since_flush = 0
        self._configs_seen: set[str] = set()

    def record_scenario(self, name: str, toml_text: str) -> None:
        self.writer.metadata("scenario", {"name": name, "toml": toml_text})

    def handle(self, key: str, type_name: str, payload: bytes, now_ns: int) -> None:
        if not type_name:
            self.unknown_type += 1
            return
        stamp = None if type_name.startswith("foxglove.") else header_stamp_ns(payload)
        self.writer.write(key, type_name, payload, stamp if stamp else now_ns)
        self.messages += 1
        if key.startswith("sys/config/") and key not in self._configs_seen:
            self._configs_seen.add(key)
            self._record_config(key, type_name, payload)
        self._since_flush += 1
        if self._since_flush >= self.flush_every:
            self.flush()

    def _record_config(self, key: str, type_name: str, payload: bytes) -> None:
        from coopnav.schemas import decode

        cfg = decode(type_name, payload)
        node = key.rsplit("/", 1)[-1]
        try:
            pretty = json.dumps(json.loads(cfg.config_json), indent=1)
        except ValueError:
            pretty = cfg.config_json
        self.writer.metadata(f"config/{node}", {"json": pretty, "scenario": cfg.scenario})

    def flush(self) -> None:
        self._since_flush = 0
        self.writer.flush()

    def finish(self) -> None:
        self.writer.finish()
        self.stream.flush()
