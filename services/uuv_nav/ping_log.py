"""The submap being assembled, on disk: a restarted terrain or coop process takes up its pings.

The journal (journal.py) holds each submap once it is closed at its keyframe; the MBES pings since
the latest keyframe (up to submap.assemble_duration_s of them) would die with the process, and the
next keyframe's submap would hold only what came after the restart (one started just before a
keyframe: a few pings, nothing to register). So the shell appends each ping's points (map frame,
as SubmapBuilder keeps them) to `<run dir>/state/<node id>.submap`, which starts anew with each
submap; each checkpoint names its length and the submap's start, and a restarted process whose
graph came back from the journal at that keyframe puts those points back (NavCore._start_graph).
The pings after the checkpoint (at most checkpoint.period_s of them) are cut off with it.

File: a magic line, one line of JSON (run key, the submap's start ns), then records, each an 8-byte
little-endian length and the float64 bytes of one ping's N x 3 points (N may be 0).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coopnav import runstate

from . import journal

MAGIC = b"coopnav-submap 1\n"


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "submap")


class PingLog:
    """The writer: start(t) begins a submap (the file rewritten), append(points) adds a ping; `size` is
    the byte count so far (what a checkpoint records)."""

    def __init__(self, path: Path, run_key: str):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.run_key = path, run_key
        self._file = None
        self.size = 0
        self.t_start_ns: int | None = None

    def start(self, t_start_ns: int) -> None:
        self.close()
        self._file = open(self.path, "wb")  # noqa: SIM115 - open until the next submap, closed by close()
        self._file.write(MAGIC + json.dumps({"run_key": self.run_key, "t_start_ns": t_start_ns}).encode() + b"\n")
        self._file.flush()
        self.size, self.t_start_ns = self._file.tell(), t_start_ns

    def append(self, points: np.ndarray) -> None:
        """Flushed to the OS: a killed process loses nothing written."""
        if self._file is None:
            return
        data = np.ascontiguousarray(points, dtype=np.float64).tobytes()
        self._file.write(len(data).to_bytes(8, "little") + data)
        self._file.flush()
        self.size += 8 + len(data)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def read(path: Path, run_key: str, t_start_ns: int, limit: int) -> list[np.ndarray]:
    """The pings' points in the first `limit` bytes; ValueError if the file is another run's, another
    submap's (not the one started at t_start_ns), or shorter than limit."""
    def other(h: dict) -> str:
        if h.get("run_key") != run_key:
            return "another run's submap file"
        return "" if h.get("t_start_ns") == t_start_ns else "another submap than its checkpoint's"

    _, data, offset = journal.open_records(path, MAGIC, "submap file", other, limit)
    pings = []
    while offset + 8 <= limit:
        n = int.from_bytes(data[offset : offset + 8], "little")
        if offset + 8 + n > limit or n % 24:
            break
        pings.append(np.frombuffer(data, np.float64, n // 8, offset + 8).reshape(-1, 3).copy())
        offset += 8 + n
    return pings
