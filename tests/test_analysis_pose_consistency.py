"""The analysis judges the covariance each method publishes: horizontal NEES against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav.analysis import analyze_recording
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.pose_consistency import pose_consistency
from coopnav.analysis.synthetic import SyntheticRun, write_synthetic
from coopnav.analysis.tables import markdown

TRUTH = Trajectory(np.arange(0.0, 11.0), np.column_stack([np.arange(0.0, 11.0), np.zeros(11), np.zeros(11)]),
                   np.tile([1.0, 0, 0, 0], (11, 1)))


def test_nees_and_its_companions_against_hand_computed_values():
    t = np.array([1.5, 2.0, 3.0, 4.0])
    truth_xy = np.column_stack([t, np.zeros(4)])  # interpolated along the line north = t
    e = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 0.0], [1.0, 1.0]])
    S = np.array([np.diag([1.0, 4.0]), np.diag([1.0, 4.0]), np.eye(2), [[2.0, 1.0], [1.0, 2.0]]])
    p = np.column_stack([truth_xy + e, np.full(4, 7.0)])  # depth errors do not count
    got = pose_consistency(t, p, S, TRUTH)
    nees = [1.0, 1.0, 9.0, 2.0 / 3.0]  # e^T S^-1 e; the last: (1, 1) [[2, -1], [-1, 2]] / 3 (1, 1)
    assert got["samples"] == 4 and got["left_out"] == 0
    assert got["nees_xy_mean"] == pytest.approx(np.mean(nees))
    assert got["within_95_pct"] == pytest.approx(75.0)  # 9 > 5.991
    assert got["error_xy_rms_m"] == pytest.approx(np.sqrt(np.mean([1, 4, 9, 2])))
    assert got["std_xy_rms_m"] == pytest.approx(np.sqrt(np.mean([5, 5, 2, 4])))


def test_poses_it_cannot_judge_are_left_out_and_counted():
    t = np.array([-1.0, 2.0, 3.0, 4.0, 5.0])  # the first before the truth starts
    S = np.array([np.eye(2), [[np.nan, 0], [0, 1]], [[1.0, 2.0], [2.0, 1.0]], np.zeros((2, 2)), np.eye(2) * 4])
    p = np.column_stack([t, np.full(5, 2.0), np.zeros(5)])
    got = pose_consistency(t, p, S, TRUTH)
    assert got["samples"] == 1 and got["left_out"] == 4  # NaN, indefinite, zero
    assert got["nees_xy_mean"] == pytest.approx(1.0)  # the last: 2 m east at a 2 m sigma
    assert pose_consistency(t[:0], p[:0], S[:0], TRUTH) == {}
    assert pose_consistency(t[1:3], p[1:3], S[1:3], TRUTH) == {"samples": 0, "left_out": 2}


def test_the_report_judges_each_methods_published_covariance(tmp_path):
    path = tmp_path / "run.mcap"
    run = SyntheticRun(duration_s=300, pose_std_m=0.5)
    with open(path, "wb") as f:
        write_synthetic(f, run)
    rep = analyze_recording(str(path), str(tmp_path / "out"), plots=False)
    for name, m in rep["methods"].items():
        c = m["pose_consistency"]
        assert c["samples"] == m["pose_samples"] == 6 and c["std_xy_rms_m"] == pytest.approx(0.5 * np.sqrt(2))
        # isotropic sigma: NEES = |e_xy|^2 / sigma^2, so its mean is the horizontal mean square error / sigma^2
        assert c["nees_xy_mean"] == pytest.approx(c["error_xy_rms_m"] ** 2 / 0.25), name
        assert (m["pose_nees_xy_mean"], m["pose_within_95_pct"]) == (c["nees_xy_mean"], c["within_95_pct"])
    assert rep["methods"]["ins"]["pose_consistency"]["nees_xy_mean"] > rep["methods"]["coop"]["pose_consistency"][
        "nees_xy_mean"]  # the drifting INS claims the same 0.5 m
    text = markdown(rep)
    assert "## Is the published covariance believable?" in text and "| poses | mean NEES (2) |" in text
    # a recording whose poses carry no covariance (older, or synthetic): nothing judged, no section
    with open(tmp_path / "bare.mcap", "wb") as f:
        write_synthetic(f, SyntheticRun(duration_s=300))
    bare = analyze_recording(str(tmp_path / "bare.mcap"), str(tmp_path / "bare"), plots=False)
    assert bare["methods"]["coop"]["pose_consistency"]["samples"] == 0
    assert "covariance believable" not in markdown(bare)
