"""The analysis of the ocean current a method estimated (NavPose v2) against the truth's current at the
vehicle: hand-computed errors, the figure, and nothing for poses without an estimate (v1)."""

from __future__ import annotations

import json
import math

import pytest

from coopnav.analysis.analyze import analyze_recording
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs

NS = 1_000_000_000
TRUE_CURRENT = (0.05, 0.02)  # m/s, map north and east
ERROR = (0.003, -0.004)  # the estimate minus the truth: 5 mm/s


def _recording(path) -> None:
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        for second in range(101):  # truth at 10 Hz in one series per second, the UUV going north at 1 m/s
            s = msgs.GroundTruthSeries(vehicle="uuv")
            for k in range(10):
                t = second + k / 10
                s.sample_ns.append(int(t * NS))
                s.position_m.extend([t, 0.0, 20.0])
                s.orientation_wxyz.extend([1.0, 0.0, 0.0, 0.0])
                s.velocity_map_mps.extend([1.0, 0.0, 0.0])
                s.current_map_mps.extend([*TRUE_CURRENT, 0.0])
            w.write_msg("sim/truth/uuv", s, int((second + 0.9) * NS))
            for method, with_current in (("ins", True), ("terrain", False)):
                p = msgs.NavPose(method=method)
                p.header.sample_ns = second * NS
                p.pose.position.x, p.pose.position.z = float(second), 20.0
                p.pose.orientation.w = 1.0
                if with_current:
                    p.current.x, p.current.y = TRUE_CURRENT[0] + ERROR[0], TRUE_CURRENT[1] + ERROR[1]
                    p.current_covariance.extend([1e-6, 0.0, 0.0, 4e-6])
                w.write_msg(f"uuv/nav/{method}/pose", p, second * NS)
        w.finish()


def test_the_current_estimate_is_scored_against_the_truth_and_drawn(tmp_path):
    _recording(tmp_path / "run.mcap")
    report = analyze_recording(str(tmp_path / "run.mcap"), str(tmp_path / "out"))
    ins, terrain = report["methods"]["ins"], report["methods"]["terrain"]
    assert ins["current_rmse_mps"] == pytest.approx(0.005, abs=1e-9)
    assert ins["current_final_error_mps"] == pytest.approx(0.005, abs=1e-9)
    assert ins["current_final_std_mps"] == pytest.approx(math.hypot(1e-3, 2e-3), abs=1e-9)
    assert ins["current_samples"] == 101  # every pose (0 .. 100 s) lies within the truth (0 .. 100.9 s)
    assert not any(k.startswith("current") for k in terrain)  # a v1-like pose: no estimate, no score
    assert (tmp_path / "out" / "current.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "out" / "report.json").read_text())
    assert saved["methods"]["ins"]["current_rmse_mps"] == pytest.approx(0.005, abs=1e-9)
    assert "Ocean current (DVL water track)" in (tmp_path / "out" / "report.md").read_text()
