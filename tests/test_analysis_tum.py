"""TUM export: round trip, and the ATE an evo-style reader gets from the files equals the report's."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav.analysis import analyze_recording
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.synthetic import SyntheticRun, write_synthetic
from coopnav.analysis.tum import merge_times, read_tum, write_tum
from coopnav.geometry import euler_to_quat


def test_round_trip_keeps_times_positions_and_quaternions(tmp_path):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.5, 60.0, 20)) + 1234.000000001
    q = np.array([euler_to_quat(*rng.uniform(-1, 1, 3)) for _ in t])
    traj = Trajectory(t, rng.normal(0, 500, (20, 3)), q)
    write_tum(tmp_path / "x.tum", traj, header="two\nlines")
    text = (tmp_path / "x.tum").read_text().splitlines()
    assert text[0] == "# two" and len([ln for ln in text if not ln.startswith("#")]) == 20
    back = read_tum(tmp_path / "x.tum")
    assert back.t == pytest.approx(t, abs=1e-9)
    assert back.p == pytest.approx(traj.p, abs=1e-6)
    assert back.q == pytest.approx(q, abs=1e-9)  # w x y z restored from the file's qx qy qz qw order


def test_bad_tum_line_is_reported_with_its_number(tmp_path):
    (tmp_path / "bad.tum").write_text("# c\n1 2 3 4 0 0 0 1\n1 2 3\n")
    with pytest.raises(ValueError, match=r"bad.tum:3: expected 8 values"):
        read_tum(tmp_path / "bad.tum")


def test_merge_times_drops_near_duplicates():
    assert merge_times([np.array([0.0, 60.0]), np.array([60.0002, 120.0])]) == pytest.approx([0, 60, 120])


def _ape_rmse(gt: Trajectory, est: Trajectory, max_diff: float = 0.01) -> float:
    """What `evo_ape tum gt est` (no alignment) computes: associate stamps within max_diff, RMSE of translation."""
    errs = []
    for t, p in zip(est.t, est.p, strict=True):
        i = int(np.argmin(np.abs(gt.t - t)))
        if abs(gt.t[i] - t) <= max_diff:
            errs.append(np.linalg.norm(p - gt.p[i]))
    return float(np.sqrt(np.mean(np.square(errs))))


def test_exported_files_reproduce_the_report_ate(tmp_path):
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        write_synthetic(f, SyntheticRun(duration_s=240, truth_hz=7))  # keyframes fall between truth samples
    rep = analyze_recording(str(path), str(tmp_path), plots=False)
    gt = read_tum(tmp_path / "ground_truth.tum")
    for m in ("ins", "terrain", "coop"):
        est = read_tum(tmp_path / f"{m}.tum")
        assert len(est) == rep["methods"][m]["keyframes"]
        assert _ape_rmse(gt, est) == pytest.approx(rep["methods"][m]["ate_rmse_m"], abs=1e-5)
