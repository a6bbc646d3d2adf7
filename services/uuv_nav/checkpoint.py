"""The navigation filter's checkpoint on disk, from which a restarted uuv_nav process resumes.

A vehicle's navigation computer keeps its state in non-volatile memory, so a restarted process
does not align again at the origin: without GNSS under water that meant tens of metres of
error, and an autopilot steering by it off its mission. The shell writes
`<run dir>/state/<node id>.ckpt` (coopnav.runstate) every `checkpoint.period_s` of sim time and
after each keyframe. A restarted process reads it at its start and the front end resumes from it
at the first AHRS sample, if that sample is at most `checkpoint.max_gap_s` later
(InsFrontEnd._resume); the clock waits for a departed lock-step node meanwhile
(coopnav.lockstep), so the gap is about one checkpoint period.

What resumes: the EKF (state, covariance, time) and the keyframe numbering. For terrain and coop the
checkpoint also holds the graph's estimate now and the INS motion from its latest node, and names
how many bytes of the graph's journal it goes with (journal.py, resume.py): the graph is replayed
from it; without a usable journal it starts again at that estimate (`coopnav analyze` joins the two
graphs' trajectories). The ins method's graph starts again at the resumed filter.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from coopnav import runstate

MAGIC = b"coopnav-checkpoint 1\n"  # then one line of JSON (run key; each array's name, dtype, shape), then the arrays


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "ckpt")


def encode(state: dict[str, np.ndarray], run_key: str) -> bytes:
    """A checkpoint file of state (NavCore.checkpoint()), for the run run_key (runstate.run_key): raw
    arrays behind a JSON header, ~30 us (np.savez's zip container took ~0.5 ms, 1 % of a run's CPU)."""
    arrays = {k: np.asarray(v) for k, v in state.items()}  # tobytes() writes C order
    header = {"run_key": run_key, "arrays": [[k, a.dtype.str, list(a.shape)] for k, a in arrays.items()]}
    return MAGIC + json.dumps(header).encode() + b"\n" + b"".join(a.tobytes() for a in arrays.values())


def decode(data: bytes) -> dict:
    if not data.startswith(MAGIC):
        raise ValueError("not a coopnav checkpoint")
    head, _, body = data[len(MAGIC):].partition(b"\n")
    header = json.loads(head)
    out, offset = {"run_key": header["run_key"]}, 0
    for name, dtype, shape in header["arrays"]:
        count = math.prod(shape)
        if offset + count * np.dtype(dtype).itemsize > len(body):
            raise ValueError("truncated checkpoint")
        out[name] = np.frombuffer(body, dtype, count, offset).reshape(shape).copy()
        offset += count * np.dtype(dtype).itemsize
    return out
