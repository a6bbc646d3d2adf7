"""The navigation filter's checkpoint on disk, from which a restarted uuv_nav process resumes.

A vehicle's navigation computer keeps its state in non-volatile memory, so a restarted process
does not align again at the origin: without GNSS under water that meant tens of metres of
error, and an autopilot steering by it off its mission. Here the shell writes
`<run dir>/state/<node id>.npz` (the run directory is COOPNAV_RUN_DIR, set by `coopnav up` and
the systemd units; unset: no checkpoints) every `checkpoint.period_s` of sim time, atomically
(a temporary file renamed over the old one). A restarted process reads it at its start and the
front end resumes from it at the first AHRS sample, if that sample is at most
`checkpoint.max_gap_s` later (InsFrontEnd._resume); the clock waits for a departed lock-step
node meanwhile (coopnav.lockstep), so the gap is about one checkpoint period.

What resumes: the EKF (state, covariance, time). What starts again: the pose graph, at the resumed
pose with the filter's covariance; the keyframes and submaps before the restart are not in it.
A file written for another scenario or seed is not used; `coopnav up` clears state/ at its start.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

RUN_DIR_ENV = "COOPNAV_RUN_DIR"


def path_for(node_id: str) -> Path | None:
    """Where node_id's checkpoint lives; None without a run directory."""
    run_dir = os.environ.get(RUN_DIR_ENV)
    return Path(run_dir) / "state" / f"{node_id}.npz" if run_dir else None


def write(path: Path, state: dict[str, np.ndarray], run_key: str) -> None:
    """Replace the checkpoint at path with state (InsEkf.state()); run_key names the scenario and seed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, run_key=np.array(run_key), **state)
    os.replace(tmp, path)  # a reader never sees half a file


def read(path: Path, run_key: str) -> tuple[dict[str, np.ndarray] | None, str]:
    """(the state, "") from a checkpoint written for run_key; (None, why not) otherwise."""
    if not path.exists():
        return None, "no checkpoint"
    try:
        with np.load(path) as z:
            state = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        return None, f"unreadable checkpoint {path} ({e})"
    if str(state.pop("run_key", "")) != run_key:
        return None, f"checkpoint {path} is another run's"
    return state, ""
