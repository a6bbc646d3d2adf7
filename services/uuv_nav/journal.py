"""The pose graph's journal on disk, from which a restarted terrain or coop process rebuilds its graph.

The checkpoint (checkpoint.py) carries the filter; the graph is too large to rewrite every few
seconds (a full mission: ~50 keyframes with their submaps' points, thousands of USBL nodes), and
the factors it holds are made in Python (the AHRS heading factors), which GTSAM cannot serialise.
So the core notes each change it makes to the graph as it makes it, with the odometry the graph
asked for (NavCore.journal: ("start", ...), ("keyframe", ...), then PoseGraph calls), and the
shell appends those entries here, `<run dir>/state/<node id>.journal`. Each checkpoint records how
many bytes of journal it goes with; a restarted process replays that much (resume.replay): the
same calls with the same odometry give the same graph, every keyframe, submap, loop closure and
fix of the old process in it, so the registration finds the submaps from before the restart again.
What came after the checkpoint (at most checkpoint.period_s of fixes) is cut off with it.

File: a magic line, one line of JSON (the run key), then records, each an 8-byte little-endian
length and a pickle of one entry. A record cut short by the crash ends the journal there.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

from coopnav import runstate

MAGIC = b"coopnav-journal 1\n"


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "journal")


class Journal:
    """Append-only writer; `size` is the byte count written so far (what a checkpoint records)."""

    def __init__(self, path: Path, run_key: str, keep_bytes: int = 0):
        """keep_bytes > 0: carry on after that much of an existing journal (the part replayed); else start anew."""
        path.parent.mkdir(parents=True, exist_ok=True)
        if keep_bytes > 0:
            self._file = open(path, "r+b")  # noqa: SIM115 - open for the process's life, closed by close()
            self._file.truncate(keep_bytes)
            self._file.seek(keep_bytes)
        else:
            self._file = open(path, "wb")  # noqa: SIM115
            self._file.write(MAGIC + json.dumps({"run_key": run_key}).encode() + b"\n")
        self._file.flush()
        self.size = self._file.tell()

    def append(self, entries: list) -> None:
        """Write entries; flushed to the OS (a killed process loses nothing written, only a power cut would)."""
        data = b"".join(len(b).to_bytes(8, "little") + b for b in (pickle.dumps(e, protocol=5) for e in entries))
        self._file.write(data)
        self._file.flush()
        self.size += len(data)

    def close(self) -> None:
        self._file.close()


def open_records(path: Path, magic: bytes, what: str, other, limit: int) -> tuple[dict, bytes, int]:
    """A state file of records behind a magic line and a JSON header line (this journal, ping_log.py):
    (header, bytes, offset of the first record); ValueError if it is no coopnav `what`, other(header)
    says whose it is instead ("" if ours) or it is shorter than limit (the checkpoint that named limit
    goes with another file)."""
    data = path.read_bytes()
    if not data.startswith(magic):
        raise ValueError(f"{path} is not a coopnav {what}")
    head, _, _ = data[len(magic):].partition(b"\n")
    header = json.loads(head)
    if why := other(header):
        raise ValueError(f"{path} is {why}")
    if len(data) < limit:
        raise ValueError(f"{path} has {len(data)} bytes, its checkpoint names {limit}")
    return header, data, len(magic) + len(head) + 1


def read(path: Path, run_key: str, limit: int) -> list:
    """The entries in the first `limit` bytes of the journal at path; ValueError if it is not run_key's journal
    or is shorter than limit (the checkpoint that named limit goes with another journal)."""
    _, data, offset = open_records(path, MAGIC, "journal",
                                   lambda h: "" if h.get("run_key") == run_key else "another run's journal", limit)
    entries = []
    while offset + 8 <= limit:
        n = int.from_bytes(data[offset : offset + 8], "little")
        if offset + 8 + n > limit:
            break
        try:
            entries.append(pickle.loads(data[offset + 8 : offset + 8 + n]))  # noqa: S301 - the node's own file
        except Exception as e:  # noqa: BLE001 - whatever a damaged pickle raises
            raise ValueError(f"{path}: damaged record at byte {offset} ({type(e).__name__})") from e
        offset += 8 + n
    return entries
