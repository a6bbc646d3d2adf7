"""Benchmark: `coopnav analyze` on a paper-length synthetic recording.

Writes a synthetic 1-hour run in the recording format (ground truth at 50 Hz,
three methods with 60 s keyframes re-published after every update, submap clouds,
1 Hz link fates), then times reading, the report and the figures.

    python tools/bench/bench_analysis.py [--duration 3600] [--truth-hz 50]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from coopnav.analysis.plots import write_all
from coopnav.analysis.reader import load_run
from coopnav.analysis.report import build_report
from coopnav.analysis.synthetic import SyntheticRun, write_synthetic


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--truth-hz", type=float, default=50.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        t0 = time.perf_counter()
        with open(path, "wb") as f:
            write_synthetic(f, SyntheticRun(duration_s=a.duration, truth_hz=a.truth_hz, leg_m=600.0))
        t1 = time.perf_counter()
        run = load_run(path)
        t2 = time.perf_counter()
        report, series = build_report(run)
        t3 = time.perf_counter()
        write_all(run, series, Path(tmp))
        t4 = time.perf_counter()
        size = path.stat().st_size / 1e6
    print(
        f"recording: {a.duration:.0f} s simulated, {run.messages} messages, {size:.1f} MB (written in {t1 - t0:.1f} s)"
    )
    print(f"read:      {t2 - t1:.2f} s ({run.messages / (t2 - t1):,.0f} msg/s)")
    print(
        f"report:    {t3 - t2:.2f} s (metrics, events, map consistency of {report['methods']['coop'].get('submaps', 0)} submaps x 3)"
    )
    print(f"figures:   {t4 - t3:.2f} s")
    print(f"total analyze: {t4 - t1:.2f} s")


if __name__ == "__main__":
    main()
