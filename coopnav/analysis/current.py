"""The ocean current a navigation method estimated (ekf.water_track: NavPose v2 carries it) against the
simulator's truth at the vehicle (GroundTruthSeries.current_map_mps)."""

from __future__ import annotations

import numpy as np

from coopnav.analysis.run_data import MethodData, RunData


def current_series(m: MethodData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, estimate (n, 2) north/east m/s, its 1-sigmas (n, 2)) of the poses the reader kept."""
    if not m.current:
        return np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2))
    a = np.array(m.current, dtype=float)
    return a[:, 0], a[:, 1:3], a[:, 3:5]


def true_current(run: RunData, t: np.ndarray) -> np.ndarray | None:
    """The true current (n, 2) at times t (linear between truth samples; NaN outside them), None without."""
    if len(run.truth_current) < 2:
        return None
    a = np.array(run.truth_current, dtype=float)
    return np.column_stack([np.interp(t, a[:, 0], a[:, k], left=np.nan, right=np.nan) for k in (1, 2)])


def current_stats(m: MethodData, run: RunData) -> dict:
    """current_rmse_mps (horizontal error over the run), current_final_error_mps and current_final_std_mps
    (1-sigma of the horizontal error, from the last covariance), current_samples; {} without an estimate."""
    t, c, s = current_series(m)
    truth = true_current(run, t)
    if not len(t) or truth is None:
        return {}
    err = np.hypot(*(c - truth).T)
    ok = np.isfinite(err)
    if not ok.any():
        return {}
    return {"current_rmse_mps": float(np.sqrt(np.mean(err[ok] ** 2))), "current_final_error_mps": float(err[ok][-1]),
            "current_final_std_mps": float(np.hypot(*s[ok][-1])), "current_samples": int(ok.sum())}
