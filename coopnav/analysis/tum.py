"""TUM trajectory files (`t x y z qx qy qz qw`, seconds), as read by the evo tool.

`evo_ape tum ground_truth.tum coop.tum` (no alignment) gives the same ATE RMSE as
the report: ground truth is written at exactly the keyframe times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coopnav.analysis.metrics import Trajectory


def write_tum(path: str | Path, traj: Trajectory, header: str = "") -> None:
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines.append("# timestamp x y z qx qy qz qw  (s; m, map frame = local NED; quaternion body FRD -> map)")
    for t, p, q in zip(traj.t, traj.p, traj.q, strict=True):
        w, x, y, z = q
        lines.append(f"{t:.9f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_tum(path: str | Path) -> Trajectory:
    rows = []
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        vals = line.replace(",", " ").split()
        if len(vals) != 8:
            raise ValueError(f"{path}:{n}: expected 8 values (t x y z qx qy qz qw), got {len(vals)}")
        rows.append([float(v) for v in vals])
    if not rows:
        return Trajectory.empty()
    a = np.array(rows)
    return Trajectory(a[:, 0], a[:, 1:4], a[:, [7, 4, 5, 6]])


def merge_times(times: list[np.ndarray], tol_s: float = 1e-3) -> np.ndarray:
    """Union of several methods' keyframe times, near-duplicates (< tol) merged."""
    t = np.sort(np.concatenate([np.asarray(x, float) for x in times])) if times else np.zeros(0)
    if len(t) == 0:
        return t
    keep = np.concatenate([[True], np.diff(t) > tol_s])
    return t[keep]
