"""`coopnav analyze`: recording -> report.json, report.md, plots, TUM trajectories."""

from __future__ import annotations

import json
from pathlib import Path

from coopnav.analysis.metrics import Trajectory, interp_positions, slerp_quats
from coopnav.analysis.reader import load_run
from coopnav.analysis.report import build_report
from coopnav.analysis.run_data import RunData
from coopnav.analysis.tables import markdown
from coopnav.analysis.tum import merge_times, write_tum


def write_tum_files(run: RunData, out: Path) -> list[str]:
    """<method>.tum (final keyframes) and ground_truth.tum at the same times."""
    files = []
    times = []
    for name, m in run.methods.items():
        if len(m.keyframes):
            write_tum(out / f"{name}.tum", m.keyframes, f"coopnav {name}: final optimised keyframes")
            files.append(f"{name}.tum")
            times.append(m.keyframes.t)
    if times and len(run.truth) >= 2:
        t = merge_times(times)
        t = t[(t >= run.truth.t[0]) & (t <= run.truth.t[-1])]
        gt = Trajectory(t, interp_positions(run.truth, t), slerp_quats(run.truth, t))
        write_tum(out / "ground_truth.tum", gt, "coopnav ground truth (sim/truth/uuv) at the keyframe times")
        files.insert(0, "ground_truth.tum")
    return files


def analyze_recording(path: str, out_dir: str | None = None, plots: bool = True) -> dict:
    """Analyse one recording and write every output into out_dir (default: beside the file)."""
    run = load_run(path)
    out = Path(out_dir) if out_dir else Path(run.path).parent
    out.mkdir(parents=True, exist_ok=True)
    report, series = build_report(run)
    files = {"tum": write_tum_files(run, out), "plots": []}
    if plots:
        from coopnav.analysis.plots import write_all

        files["plots"] = write_all(run, series, out)
    report["files"] = files
    (out / "report.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(markdown(report))
    return report
