"""Run a scenario and SIGKILL some of its processes at a sim time: what a crash costs the estimates.

    /work/venv/bin/python tools/kill_run.py [--scenario paper-high] [--duration 300] --at 200 \\
        --kill uuv_nav-coop --kill uuv_nav-terrain [--out DIR] [--port N] [--set KEY=VALUE ...]

`coopnav up --speed max --no-plots` runs the scenario; a subscriber to `sim/status` kills every
named node (its node id: `uuv_nav-ins`, `uuv_autopilot`, `router`, ...) at the first status at or
after --at seconds of sim time, all in the same moment. The supervisor restarts them (their restart
policy) while the clock waits. Prints each method's ATE and final error from the run's report and
the supervision events; the report is in DIR (default: a temporary directory). With --kill
omitted nothing is killed: the undisturbed run to compare with.
tests/test_restart_e2e.py uses run_killing.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from coopnav import bus  # noqa: E402
from coopnav.forkserver import command_line  # noqa: E402
from coopnav.schemas import msgs  # noqa: E402


def argv_of(node_id: str) -> tuple[str, ...]:
    """What a node's command line holds: its module, and the instance of a multi-instance service."""
    service, _, instance = node_id.partition("-")
    return (f"services.{service}", *([instance] if instance else []))


def pid_of(port: int, node_id: str) -> int | None:
    """The run's process of node_id (its command line names the service, the instance and the run's router)."""
    want = argv_of(node_id)
    for d in os.listdir("/proc"):
        try:
            argv = command_line(int(d))
        except (OSError, ValueError):
            continue
        if all(a in argv for a in want) and f"tcp/127.0.0.1:{port}" in argv:
            return int(d)
    return None


def _session(stack: contextlib.ExitStack, up: subprocess.Popen, port: int, timeout_s: float):
    """A session with the run's router once it listens; RuntimeError with coopnav up's error if it exits first (it
    refused the run: a bad --set, say)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return stack.enter_context(bus.open_session(f"tcp/127.0.0.1:{port}"))  # retries COOPNAV_CONNECT_TIMEOUT
        except zenoh.ZError:
            if up.poll() is not None:
                raise RuntimeError(f"coopnav up exited with {up.returncode}: {up.communicate()[1].strip()[-2000:]}") from None
            if time.monotonic() > deadline:
                raise


def run_killing(out: Path, kill: list[str], at_s: float, scenario: str = "paper-high", duration_s: float = 150.0,
                port: int | None = None, extra: list[str] = (), timeout_s: float = 600.0) -> tuple[dict, str, bool]:
    """`coopnav up` into out with every node in kill SIGKILLed at at_s of sim time: (report, stderr, killed)."""
    port = port or bus.free_port()
    up = subprocess.Popen([sys.executable, "-m", "coopnav.cli", "up", "--scenario", scenario, "--duration",
                           str(duration_s), "--out", str(out), "--port", str(port), "--quiet", "--no-plots", *extra],
                          cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    killed = threading.Event()
    try:
        with contextlib.ExitStack() as stack:
            session = _session(stack, up, port, timeout_s)
            def on_status(sample):
                st = msgs.SimStatus.FromString(sample.payload.to_bytes())
                if kill and st.header.stamp_ns >= at_s * 1e9 and not killed.is_set():
                    pids = [pid_of(port, n) for n in kill]
                    if None not in pids:  # all of them at once, or none yet
                        for pid in pids:
                            os.kill(pid, signal.SIGKILL)
                        killed.set()

            sub = session.declare_subscriber("sim/status", on_status)
            _, stderr = up.communicate(timeout=timeout_s)
            sub.undeclare()
    finally:
        if up.poll() is None:
            up.kill()
    if up.returncode != 0:
        raise RuntimeError(f"coopnav up exited with {up.returncode}: {stderr.strip()[-2000:]}")
    return json.loads((out / "report.json").read_text()), stderr, killed.is_set()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-high")
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--at", type=float, default=150.0, help="sim time of the kill, s")
    ap.add_argument("--kill", action="append", default=[], help="node id to SIGKILL (repeatable)")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--port", type=int)
    ap.add_argument("--set", action="append", default=[], help="passed to coopnav up")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="kill-run-")) / "run"
    extra = [a for s in args.set for a in ("--set", s)]
    report, _, killed = run_killing(out, args.kill, args.at, args.scenario, args.duration, args.port, extra)
    if args.kill and not killed:
        sys.exit(f"kill_run: {', '.join(args.kill)} not all found running at {args.at:g} s")
    print(f"{args.scenario}, {args.duration:g} s, killed {', '.join(args.kill) or 'nothing'} at {args.at:g} s ({out})")
    for name, m in report["methods"].items():
        print(f"  {name:8s} ATE {m['ate_rmse_m']:.3f} m   final error {m['final_error_m']:.3f} m   "
              f"pose RMSE {m.get('pose_rmse_m', float('nan')):.3f} m")
    for e in report.get("supervision", []):
        print(f"  {e['node']}: {e['event']} at {e['t_s']:.1f} s")


if __name__ == "__main__":
    main()
