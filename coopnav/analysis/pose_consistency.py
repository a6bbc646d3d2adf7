"""Is the covariance each method publishes with its pose believable? Its horizontal NEES against the truth.

A navigation's covariance is what a planner or a fusion step downstream trusts. For each online
pose kept (NavPose, every 0.5 s: run_data.POSE_DECIMATION_S) the horizontal error e (map north, east)
against the interpolated truth is weighed by the pose's own 2x2 position covariance S:

    NEES = e^T S^-1 e,   chi-square with 2 degrees of freedom if the covariance is right:

  nees_xy_mean        its mean: 2 for a consistent estimate, above 2 overconfident, below pessimistic;
  within_95_pct       % of poses with NEES <= 5.991 (the chi-square 95 % bound): 95 if consistent;
  error_xy_rms_m      RMS of |e|, beside
  std_xy_rms_m        RMS of the reported horizontal 1-sigma radius sqrt(trace S): equal if consistent.
One run is one noise realisation whose errors are correlated in time, so these are indications;
tests/test_nav_water_track.py does the Monte Carlo check of the filter.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.metrics import Trajectory, interp_positions

CHI2_2DOF_95 = 5.991464547107979


def pose_consistency(t_s: np.ndarray, p: np.ndarray, cov_xy: np.ndarray, truth: Trajectory) -> dict:
    """t_s (N,), p (N,3) map positions, cov_xy (N,2,2) their north-east covariance; {} if nothing to judge.
    Poses outside the truth's span, or whose covariance is not finite and positive definite, are left out
    (counted in `left_out`)."""
    t_s, p, cov_xy = np.asarray(t_s, float), np.asarray(p, float).reshape(-1, 3), np.asarray(cov_xy, float)
    if len(t_s) == 0 or len(truth) < 2:
        return {}
    inside = (t_s >= truth.t[0]) & (t_s <= truth.t[-1]) & np.all(np.isfinite(cov_xy.reshape(len(t_s), -1)), axis=1)
    det = cov_xy[:, 0, 0] * cov_xy[:, 1, 1] - cov_xy[:, 0, 1] * cov_xy[:, 1, 0]
    ok = inside & (cov_xy[:, 0, 0] > 0) & (det > 0)
    if not ok.any():
        return {"samples": 0, "left_out": int(len(t_s))}
    e = p[ok, :2] - interp_positions(truth, t_s[ok])[:, :2]
    S = cov_xy[ok]
    d = det[ok]
    # e^T S^-1 e with the 2x2 inverse written out
    nees = (S[:, 1, 1] * e[:, 0] ** 2 - (S[:, 0, 1] + S[:, 1, 0]) * e[:, 0] * e[:, 1] + S[:, 0, 0] * e[:, 1] ** 2) / d
    return {
        "samples": int(ok.sum()),
        "left_out": int((~ok).sum()),
        "nees_xy_mean": float(np.mean(nees)),
        "within_95_pct": float(100.0 * np.mean(nees <= CHI2_2DOF_95)),
        "error_xy_rms_m": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
        "std_xy_rms_m": float(np.sqrt(np.mean(S[:, 0, 0] + S[:, 1, 1]))),
    }
