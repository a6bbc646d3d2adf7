"""Trajectory error metrics of the paper's section 4 (pure numpy).

ATE: the paper's Eq. 5 is sqrt(sum_i |t_i^KF - t_i^GT|^2) over keyframes (no 1/N);
the usual form, and the headline one here, is the RMSE sqrt(mean_i |e_i|^2).
Both are reported, labelled. No alignment: estimates and truth share the map frame (the aligned forms, shape
without placement, beside them: alignment.py).
PE: percent error at distance traveled, |e_i| / d_i * 100, with d_i the length of
the ground-truth path from its start to keyframe i; "mean PE" averages it over
keyframes past a minimum distance (at the origin d -> 0 makes PE meaningless).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopnav.analysis.alignment import aligned_ates

MIN_PE_DISTANCE_M = 1.0  # keyframes closer than this to the start are left out of mean PE


@dataclass
class Trajectory:
    """Timed poses: t (N,) s, p (N,3) m in map, q (N,4) Hamilton w,x,y,z body->map."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray

    @classmethod
    def empty(cls) -> Trajectory:
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))

    def __len__(self) -> int:
        return len(self.t)

    def sorted_unique(self) -> Trajectory:
        """Sorted by time, one sample per time stamp (the last one written wins)."""
        if len(self) == 0:
            return self
        order = np.argsort(self.t, kind="stable")
        t = self.t[order]
        keep = np.append(t[1:] != t[:-1], True)
        return Trajectory(t[keep], self.p[order][keep], self.q[order][keep])


def path_length(p: np.ndarray) -> np.ndarray:
    """Cumulative length (m) along a polyline of positions (N,3); first entry 0."""
    if len(p) == 0:
        return np.zeros(0)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def interp_positions(truth: Trajectory, t: np.ndarray) -> np.ndarray:
    """Ground-truth positions linearly interpolated at times t (inside truth's span)."""
    return np.column_stack([np.interp(t, truth.t, truth.p[:, k]) for k in range(3)])


def slerp_quats(truth: Trajectory, t: np.ndarray) -> np.ndarray:
    """Ground-truth orientation at times t: slerp between the bracketing samples."""
    if len(truth) == 1:
        return np.repeat(truth.q[:1], len(t), axis=0)
    i = np.clip(np.searchsorted(truth.t, t, side="right") - 1, 0, len(truth) - 2)
    t0, t1 = truth.t[i], truth.t[i + 1]
    u = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    q0, q1 = truth.q[i], truth.q[i + 1].copy()
    dot = np.sum(q0 * q1, axis=1)
    q1[dot < 0] *= -1  # shortest arc
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1 - u, np.sin((1 - u) * theta) / s)
    w1 = np.where(small, u, np.sin(u * theta) / s)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def distance_traveled_at(truth: Trajectory, t: np.ndarray) -> np.ndarray:
    """Length of the true path from its start to each time t (m)."""
    return np.interp(t, truth.t, path_length(truth.p))


@dataclass
class ErrorSeries:
    """Per-keyframe errors of one estimate against ground truth."""

    t: np.ndarray  # s
    error_m: np.ndarray  # |t_KF - t_GT| per keyframe, m
    distance_m: np.ndarray  # true distance traveled at each keyframe, m
    excluded: int  # keyframes outside the ground-truth time span
    estimate_m: np.ndarray  # (N,3) the keyframe positions evaluated, map, m
    truth_m: np.ndarray  # (N,3) the true positions at their times, map, m

    @property
    def pe_pct(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(
                self.distance_m >= MIN_PE_DISTANCE_M, self.error_m / self.distance_m * 100.0, np.nan
            )

    def cumulative_ate_rmse(self) -> np.ndarray:
        """ATE (RMSE) over the keyframes so far, after each keyframe (paper Fig. 11)."""
        return np.sqrt(np.cumsum(self.error_m**2) / np.arange(1, len(self.error_m) + 1))


def error_series(estimate: Trajectory, truth: Trajectory) -> ErrorSeries:
    """Errors at the estimate's times; estimates outside truth's time span are excluded, not extrapolated."""
    inside = (
        (estimate.t >= truth.t[0]) & (estimate.t <= truth.t[-1])
        if len(truth)
        else np.zeros(len(estimate), bool)
    )
    t = estimate.t[inside]
    gt = interp_positions(truth, t) if len(t) else np.zeros((0, 3))
    err = np.linalg.norm(estimate.p[inside] - gt, axis=1)
    dist = distance_traveled_at(truth, t) if len(t) else np.zeros(0)
    return ErrorSeries(t, err, dist, int(np.count_nonzero(~inside)), estimate.p[inside], gt)


def ate_rmse(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2))) if len(err) else float("nan")


def ate_eq5_unnormalised(err: np.ndarray) -> float:
    """The paper's Eq. 5 as extracted: sqrt(sum e_i^2), no division by N."""
    return float(np.sqrt(np.sum(err**2))) if len(err) else float("nan")


def mean_pe_pct(series: ErrorSeries) -> float:
    pe = series.pe_pct
    pe = pe[np.isfinite(pe)]
    return float(np.mean(pe)) if len(pe) else float("nan")


def trajectory_metrics(estimate: Trajectory, truth: Trajectory) -> tuple[dict, ErrorSeries]:
    """The Table-5 numbers for one estimate (keyframes) against ground truth."""
    s = error_series(estimate, truth)
    n = len(s.error_m)
    out = {
        "ate_rmse_m": ate_rmse(s.error_m),
        "ate_eq5_unnormalised_m": ate_eq5_unnormalised(s.error_m),
        **aligned_ates(s.estimate_m, s.truth_m),
        "mean_pe_pct": mean_pe_pct(s),
        "final_error_m": float(s.error_m[-1]) if n else float("nan"),
        "final_pe_pct": float(s.pe_pct[-1]) if n else float("nan"),
        "max_error_m": float(np.max(s.error_m)) if n else float("nan"),
        "mean_error_m": float(np.mean(s.error_m)) if n else float("nan"),
        "distance_m": float(s.distance_m[-1]) if n else 0.0,
        "keyframes_evaluated": n,
        "keyframes_outside_truth": s.excluded,
    }
    return out, s
