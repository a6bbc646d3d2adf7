"""The navigation filter's checkpoint on disk, from which a restarted uuv_nav process resumes.

A vehicle's navigation computer keeps its state in non-volatile memory, so a restarted process
does not align again at the origin: without GNSS under water that meant tens of metres of
error, and an autopilot steering by it off its mission. The shell writes
`<run dir>/state/<node id>.npz` (coopnav.runstate) every `checkpoint.period_s` of sim time and
after each keyframe. A restarted process reads it at its start and the front end resumes from it
at the first AHRS sample, if that sample is at most `checkpoint.max_gap_s` later
(InsFrontEnd._resume); the clock waits for a departed lock-step node meanwhile
(coopnav.lockstep), so the gap is about one checkpoint period.

What resumes: the EKF (state, covariance, time) and the keyframe numbering. What starts again: the
pose graph, at the resumed pose with the filter's covariance; the keyframes and submaps before
the restart are not in it (`coopnav analyze` joins the two graphs' trajectories).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from coopnav import runstate


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "npz")


def encode(state: dict[str, np.ndarray], run_key: str) -> bytes:
    """A checkpoint file of state (NavCore.checkpoint()), for the run run_key (runstate.run_key)."""
    buf = io.BytesIO()
    np.savez(buf, run_key=np.array(run_key), **state)
    return buf.getvalue()


def decode(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data)) as z:
        return {k: z[k] for k in z.files}
