"""Stand-in for `coopnav up` in sweep tests: same options, no services.

Writes <out>/report.json whose coop ATE is a known function of the run's link
settings and seed, so the sweep's CSV and aggregation can be checked exactly.
With --mcap it writes a short synthetic run.mcap instead and leaves the analysis
to the sweep. latency_s = 99 makes it fail (exit 3); latency_s = 77 makes it a long run (it
writes its pid to <out>/pid and sleeps a minute); latency_s = 55 writes its report, then lingers
until SIGTERM and exits 0 (a run that completed as the stop reached it); latency_s = 44 fails (exit 4) the
first time it runs in a run directory (a marker beside it says so) and succeeds the next time; latency_s = 66
installs `coopnav up`'s stop handlers (coopnav/stopsignal.py: they stop it when its starter dies too), writes its pid
to <out>/pid and waits up to a minute for a stop (then writes <out>/stopped and exits 0).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
import tomllib
from pathlib import Path


def coop_ate(latency_s: float, p_max: float, seed: int) -> float:
    return 0.1 + 0.05 * latency_s + 0.4 * (1.0 - p_max) + 0.001 * seed


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("cmd")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--mcap", action="store_true")
    a = ap.parse_args()
    sc = tomllib.loads(Path(a.scenario).read_text())
    link = sc["nodes"]["acoustic_link"]["config"]
    lat, p_max, seed = (
        float(link.get("latency_s", 0.0)),
        float(link.get("p_max", 1.0)),
        sc["scenario"]["seed"],
    )
    out = Path(a.out)
    (out / "port").write_text(str(a.port))
    if lat == 99:
        print("fake up: simulated crash", file=sys.stderr)
        return 3
    once = out.parent / f"{out.name}.failed-once"
    if lat == 44 and not once.exists():
        once.write_text("")
        print("fake up: failed once", file=sys.stderr)
        return 4
    if lat == 77:
        (out / "pid").write_text(str(os.getpid()))
        time.sleep(60)
    if lat == 66:
        import threading

        from coopnav.stopsignal import install_stop_handlers

        stop = threading.Event()
        install_stop_handlers(stop, dump_after_s=None)
        (out / "pid").write_text(str(os.getpid()))
        if stop.wait(60):
            (out / "stopped").write_text("")
        return 0
    if a.mcap:
        from coopnav.analysis.synthetic import SyntheticRun, write_synthetic

        with open(out / "run.mcap", "wb") as f:
            write_synthetic(f, SyntheticRun(duration_s=120, seed=seed, coop_noise_m=0.1 + lat))
        return 0
    report = {
        "scenario": sc["scenario"]["name"],
        "sensor_grade": sc["scenario"]["sensor_profile"],
        "distance_m": 100.0,
        "methods": {
            "ins": {"ate_rmse_m": 5.0, "mean_pe_pct": 1.0},
            "coop": {
                "ate_rmse_m": coop_ate(lat, p_max, seed),
                "pose_rmse_m": 2 * coop_ate(lat, p_max, seed),
                "mean_pe_pct": 0.1,
                "usbl_fixes_used": 10,
            },
        },
        "link": {"transmissions": 100, "delivered": int(100 * p_max), "delivery_ratio": p_max,
                 "fates": {"delivered": int(100 * p_max), "queue_drop": 100 - int(100 * p_max)}},
    }
    (out / "report.json").write_text(json.dumps(report))
    if lat == 55:
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        time.sleep(60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
