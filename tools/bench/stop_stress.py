"""A router and three services SIGTERMed together, over and over: how long the router takes to exit, and how often
it does not (a stop that hangs, as one did in a CI run).

    python tools/bench/stop_stress.py [--trials 40] [--burners 2] [--grace 15]

Each trial starts `services.router` and the UUV autopilot, USV follower and MAVLink gateway (paper-high) against
it, waits --settle seconds, SIGTERMs all four at once (the router last) and waits up to --grace seconds for the
router; a router still running then is killed and counted as hung, its output printed. --burners CPU-bound
processes run beside (a loaded CI host). 2026-12-17, two burners: the router before its os._exit hung in 3 of 59
trials; after it, 0 of 90, exiting 0.02-0.07 s after SIGTERM.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from coopnav.bus import free_port  # noqa: E402 - after the path insert (run as a script)

SERVICES = ("uuv_autopilot", "usv_follower", "mavlink_gateway")
BURN = "while True: pass"


def trial(settle_s: float, grace_s: float) -> tuple[float, int | None, str]:
    """(seconds from SIGTERM to the router's exit, its exit code or None if it hung, its output)."""
    router = f"tcp/127.0.0.1:{free_port()}"
    env = {**os.environ, "COOPNAV_ROUTER": router, "PYTHONPATH": str(ROOT)}

    def spawn(*args: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)  # fmt: skip

    procs = [spawn("-m", "services.router", "--listen", router)]
    time.sleep(0.5)
    procs += [spawn("-m", f"services.{s}", "--scenario", "paper-high") for s in SERVICES]
    time.sleep(settle_s)
    for p in reversed(procs):
        p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    try:
        code = procs[0].wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        procs[0].kill()
        procs[0].wait()
        code = None
    took = time.monotonic() - t0
    for p in procs[1:]:
        try:
            p.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return took, code, procs[0].stdout.read()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--burners", type=int, default=2, help="CPU-bound processes beside")
    ap.add_argument("--settle", type=float, default=3.0, help="s between the start and the SIGTERM")
    ap.add_argument("--grace", type=float, default=15.0, help="s the router has to exit")
    args = ap.parse_args()
    burners = [subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(args.burners)]
    times, hung = [], 0
    try:
        for k in range(args.trials):
            took, code, output = trial(args.settle, args.grace)
            if code is None:
                hung += 1
                print(f"trial {k}: the router hung ({args.grace:g} s), its output:\n{output.strip()[-3000:]}")
            else:
                times.append(took)
                print(f"trial {k}: exit {code} after {took:.2f} s", flush=True)
    finally:
        for b in burners:
            b.kill()
            b.wait()
    times.sort()
    spread = f"{times[0]:.2f}-{times[-1]:.2f} s, median {times[len(times) // 2]:.2f} s" if times else "-"
    print(f"{hung} of {args.trials} stops hung; the others exited {spread} after SIGTERM")


if __name__ == "__main__":
    main()
