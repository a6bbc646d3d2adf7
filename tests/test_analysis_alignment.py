"""Aligned ATE (coopnav/analysis/alignment.py): the shape error left after the best rigid motion, hand-checked on
synthetic surveys whose misplacement is known."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav.analysis.alignment import aligned_ates, aligned_rmse, umeyama_se3, yaw_alignment
from coopnav.analysis.metrics import Trajectory, trajectory_metrics


def lawnmower(n: int = 60) -> np.ndarray:
    """A survey at varying depth (N,3), NED metres."""
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([200 * s, 40 * np.sign(np.sin(6 * np.pi * s)), 30 + 5 * np.cos(4 * np.pi * s)])


def rot(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return {"z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]),
            "x": np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])}[axis]  # fmt: skip


def test_a_rigidly_misplaced_estimate_aligns_to_zero_and_the_motion_is_recovered():
    truth = lawnmower()
    R, t = rot("z", 0.05) @ rot("x", 0.01), np.array([3.0, -2.0, 0.5])
    estimate = (truth - t) @ R  # truth = R estimate + t
    found = umeyama_se3(estimate, truth)
    assert found is not None
    assert found[0] == pytest.approx(R, abs=1e-12) and found[1] == pytest.approx(t, abs=1e-9)
    assert aligned_rmse(estimate, truth, umeyama_se3) == pytest.approx(0.0, abs=1e-9)
    # the heading alignment removes the turn about the vertical and the shift, not the roll
    assert aligned_rmse((truth - t) @ rot("z", 0.05), truth, yaw_alignment) == pytest.approx(0.0, abs=1e-9)
    assert aligned_rmse(estimate, truth, yaw_alignment) > 0.05


def test_the_aligned_error_is_the_shape_noise_and_never_more_than_the_plain_error():
    rng = np.random.default_rng(3)
    truth = lawnmower(200)
    noise = rng.normal(0.0, 0.1, truth.shape)
    estimate = (truth + noise) @ rot("z", 0.02).T + np.array([5.0, 1.0, 0.0])  # turned and shifted, plus noise
    plain = float(np.sqrt(np.mean(np.sum((estimate - truth) ** 2, axis=1))))
    ates = aligned_ates(estimate, truth)
    assert plain > 5.0
    # least squares over 6 (4) parameters of 600 residuals: the noise's RMS, a little less
    assert 0.97 * np.sqrt(3) * 0.1 < ates["ate_se3_aligned_rmse_m"] <= ates["ate_yaw_aligned_rmse_m"] < np.sqrt(3) * 0.1
    # by hand for two points: the heading alignment puts their centroids together and turns the segment on
    two_est, two_gt = np.array([[0.0, 0, 0], [10, 0, 0]]), np.array([[1.0, 1, 2], [1, 11, 3]])
    assert aligned_rmse(two_est, two_gt, yaw_alignment) == pytest.approx(0.5)  # the depth difference left: +-0.5 m


def test_alignments_that_are_not_determined_give_no_number():
    line = np.column_stack([np.linspace(0, 10, 5), np.zeros(5), np.zeros(5)])
    assert umeyama_se3(line, line + 1.0) is None  # the rotation about the line is free
    assert np.isnan(aligned_rmse(line[:2], line[:2], umeyama_se3))
    assert yaw_alignment(line[:1], line[:1]) is None
    assert np.isnan(aligned_ates(np.zeros((0, 3)), np.zeros((0, 3)))["ate_yaw_aligned_rmse_m"])


def test_trajectory_metrics_report_them_beside_the_plain_ate():
    truth_p = lawnmower(100)
    t = np.linspace(0.0, 990.0, 100)
    quats = np.tile([1.0, 0, 0, 0], (100, 1))
    truth = Trajectory(t, truth_p, quats)
    turned = Trajectory(t, truth_p @ rot("z", 0.01).T, quats)  # a heading error of 0.57 deg about the origin
    m, _ = trajectory_metrics(turned, truth)
    assert m["ate_rmse_m"] > 0.5
    assert m["ate_yaw_aligned_rmse_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["ate_se3_aligned_rmse_m"] == pytest.approx(0.0, abs=1e-9)
