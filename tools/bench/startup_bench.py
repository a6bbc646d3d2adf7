"""Start-up and stop of `coopnav up`: wall time from the command to the clock's start, and of the stop.

    python tools/bench/startup_bench.py [--scenario paper-high] [--duration 5] [--runs 3]

Each run is a real `coopnav up --no-analyze` in a child process with the supervisor's log on
stderr (the events it logs with wall-clock stamps: every node's start, ready and stop); printed
per run: when the recorder was ready, when the last node before the clock was ready, when the
clock could start (the mission uploaded and the simulator ready), the stop's length, and the
whole command's wall time. Short runs, sweeps and the test suite pay these seconds on every run.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from coopnav.bus import free_port  # noqa: E402 - after the path insert (run as a script)

CHILD = """
import logging, sys
from pathlib import Path
logging.basicConfig(level=logging.INFO, format="%(asctime)s.%(msecs)03d %(name)s %(message)s", datefmt="%H:%M:%S")
from coopnav.up import up
up(sys.argv[1], Path(sys.argv[2]), float(sys.argv[3]), None, int(sys.argv[4]), True, [])
"""
LINE = re.compile(r"^(\d\d:\d\d:\d\d\.\d{3}) supervisor (.*)$")


def one_run(scenario: str, duration_s: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.time()
        r = subprocess.run([sys.executable, "-c", CHILD, scenario, out, str(duration_s), str(free_port())],
                           capture_output=True, text=True, cwd=ROOT, timeout=300)
        total = time.time() - t0
    if r.returncode != 0:
        raise SystemExit(f"coopnav up failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
    day = datetime.fromtimestamp(t0).date()
    events = []
    for line in r.stderr.splitlines():
        m = LINE.match(line)
        if m:
            stamp = datetime.combine(day, datetime.strptime(m.group(1), "%H:%M:%S.%f").time()).timestamp()
            events.append((stamp - t0, m.group(2)))

    def at(text: str) -> float:
        return next(t for t, e in events if e.startswith(text))

    readies = [t for t, e in events if e.endswith(" ready ") or e.endswith(" ready")]
    mission = next((t for t, e in events if e.startswith("mission of")), None)
    clock = max(filter(None, (mission, at("sim ready"))))
    first_stop = next(t for t, e in events if " stop " in e and e.endswith(" s") and not e.startswith("sim stop scenario"))
    last_stop = max(t for t, e in events if " stop " in e and e.endswith(" s"))
    return {"recorder ready": at("recorder ready"), "all ready": max(readies), "clock start": clock,
            "stop": last_stop - first_stop, "total": total}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper-high")
    ap.add_argument("--duration", type=float, default=5.0, help="sim seconds of each run")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args(argv)
    rows = [one_run(a.scenario, a.duration) for _ in range(a.runs)]
    keys = list(rows[0])
    print(f"`coopnav up --scenario {a.scenario} --duration {a.duration:g}`, wall seconds from the command:")
    print("| run | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for i, row in enumerate(rows, 1):
        print(f"| {i} | " + " | ".join(f"{row[k]:.2f}" for k in keys) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
