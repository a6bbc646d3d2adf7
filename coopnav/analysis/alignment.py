"""Aligned ATE: the keyframe error left after the best rigid motion of the estimate onto the truth (pure numpy).

The headline ATE (metrics.py) takes the estimate where it is: estimate and truth share the map frame, and how far
the whole trajectory sits off (a heading error early in a dead-reckoned mission turns every later leg) is part of
the error. The aligned forms say how much of it is only that placement, and how much is the shape:

- SE(3) (`ate_se3_aligned_rmse_m`): the rotation and translation minimising sum_i |t_i^GT - (R t_i^KF + t)|^2
  (Umeyama 1991, no scale), as `evo_ape tum ground_truth.tum <method>.tum -a` aligns. Needs three keyframes not
  on one line.
- Heading (`ate_yaw_aligned_rmse_m`): a rotation about the vertical and a translation only, the placement dead
  reckoning cannot observe (depth, roll and pitch it measures), as visual-inertial evaluations align in 4 DoF.

An aligned ATE far below the plain one says the map is right but misplaced; the two near each other, that the
error is in the shape (what loop closures correct).
"""

from __future__ import annotations

import numpy as np

MIN_SE3_KEYFRAMES = 3
MIN_YAW_KEYFRAMES = 2


def umeyama_se3(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t) minimising sum |truth_i - (R estimate_i + t)|^2 over (N,3) positions; None if the points are
    (nearly) on one line, where the rotation about it is not determined."""
    if len(estimate) < MIN_SE3_KEYFRAMES:
        return None
    mean_est, mean_gt = estimate.mean(axis=0), truth.mean(axis=0)
    cross = (truth - mean_gt).T @ (estimate - mean_est) / len(estimate)
    U, singular, Vt = np.linalg.svd(cross)
    if singular[1] <= 1e-9 * max(singular[0], 1e-300):
        return None
    W = np.diag([1.0, 1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0])  # a rotation, not a reflection
    R = U @ W @ Vt
    return R, mean_gt - R @ mean_est


def yaw_alignment(estimate: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t), R a rotation about the map's vertical (z, down), minimising the same sum; None for fewer than two
    keyframes or all at one horizontal place."""
    if len(estimate) < MIN_YAW_KEYFRAMES:
        return None
    mean_est, mean_gt = estimate.mean(axis=0), truth.mean(axis=0)
    e, g = (estimate - mean_est)[:, :2], (truth - mean_gt)[:, :2]
    dot, cross = float(np.sum(e * g)), float(np.sum(e[:, 0] * g[:, 1] - e[:, 1] * g[:, 0]))
    if abs(dot) + abs(cross) <= 1e-12:
        return None
    c, s = np.cos(np.arctan2(cross, dot)), np.sin(np.arctan2(cross, dot))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R, mean_gt - R @ mean_est


def aligned_rmse(estimate: np.ndarray, truth: np.ndarray, alignment) -> float:
    """RMSE of |truth_i - (R estimate_i + t)| under `alignment` (umeyama_se3 or yaw_alignment); nan if it has
    none for these points."""
    found = alignment(estimate, truth)
    if found is None:
        return float("nan")
    R, t = found
    return float(np.sqrt(np.mean(np.sum((truth - (estimate @ R.T + t)) ** 2, axis=1))))


def aligned_ates(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Both aligned ATEs of keyframe positions against the truth at the same times (report.json keys)."""
    return {
        "ate_se3_aligned_rmse_m": aligned_rmse(estimate, truth, umeyama_se3),
        "ate_yaw_aligned_rmse_m": aligned_rmse(estimate, truth, yaw_alignment),
    }
