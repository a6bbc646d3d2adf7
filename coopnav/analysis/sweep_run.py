"""Launch one sweep run as its own process tree, on its own router port.

The default command is the real thing, a full multi-process run:
    python -m coopnav.cli up --scenario <rundir>/scenario.toml --out <rundir> --port <port> --quiet
which writes <rundir>/run.mcap and <rundir>/report.json. Tests pass a stand-in
template with the same placeholders.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from coopnav import parent_watch

DEFAULT_COMMAND = [
    "{python}",
    "-m",
    "coopnav.cli",
    "up",
    "--scenario",
    "{scenario}",
    "--out",
    "{out}",
    "--port",
    "{port}",
    "--quiet",
]
STOP_GRACE_S = 10.0
OUTCOME_FILE = "outcome.json"  # status, exit code and wall time of a finished run, for resuming


@dataclass
class Outcome:
    run_id: str
    status: (
        str  # "ok" | "skipped" (report existed) | "incomplete" (report, non-zero exit) | "failed" | "timeout"
    )
    returncode: int | None
    wall_s: float
    report: dict | None
    message: str = ""
    attempts: int = 1  # runs of it this sweep made (the earlier ones failed or timed out)
    earlier: list[str] = field(default_factory=list)  # what each earlier attempt ended with


class PortPool:
    """Free loopback TCP ports, never the same one twice in a sweep (runs must not cross-talk)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._given: set[int] = set()

    def take(self) -> int:
        with self._lock:
            for _ in range(100):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                    s.bind(("127.0.0.1", 0))
                    port = s.getsockname()[1]
                if port not in self._given:
                    self._given.add(port)
                    return port
        raise RuntimeError("no free TCP port on 127.0.0.1")


def read_report(rundir: Path) -> dict | None:
    try:
        return json.loads((rundir / "report.json").read_text())
    except (OSError, ValueError):
        return None


def render_command(template: list[str], scenario: Path, out: Path, port: int) -> list[str]:
    values = {"python": sys.executable, "scenario": str(scenario), "out": str(out), "port": str(port)}
    return [part.format(**values) for part in template]


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM the run's own process group (the supervisor stops its services), then SIGKILL."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass


def launch(
    run_id: str,
    rundir: Path,
    scenario: Path,
    port: int,
    template: list[str] | None = None,
    timeout_s: float | None = None,
    cancel: threading.Event | None = None,
) -> Outcome:
    """Run one scenario to completion; its output goes to <rundir>/up.log (launch_with_retries records the outcome)."""
    cmd = render_command(template or DEFAULT_COMMAND, scenario, rundir, port)
    t0 = time.monotonic()
    with open(rundir / "up.log", "wb") as log:
        log.write(("$ " + " ".join(cmd) + "\n").encode())
        log.flush()
        proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
            env=parent_watch.child_environment(dict(os.environ)),  # the run stops if the sweep is killed
        )
        status = ""
        while proc.poll() is None:
            if cancel is not None and cancel.is_set():
                _stop(proc)
                status = "cancelled"
            elif timeout_s is not None and time.monotonic() - t0 > timeout_s:
                _stop(proc)
                status = "timeout"
            else:
                time.sleep(0.2)
    wall = time.monotonic() - t0
    rc = proc.returncode
    report = read_report(rundir)
    if report is None and (rundir / "run.mcap").exists():
        report = _analyze_here(rundir)  # the launcher did not analyse (crashed late, or a bare recorder)
    if status == "cancelled" and rc == 0 and report is not None:
        status = ""  # it completed before the stop reached it
    if not status:
        status = (
            "ok" if rc == 0 and report is not None else ("incomplete" if report is not None else "failed")
        )
    msg = "" if status == "ok" else _tail(rundir / "up.log")
    return Outcome(run_id, status, rc, wall, report, msg)


RETRIED = ("failed", "timeout")  # outcomes another attempt may mend (an infrastructure stall, a crash)


def launch_with_retries(
    run_id: str,
    rundir: Path,
    ports: PortPool,
    retries: int,
    template: list[str] | None = None,
    timeout_s: float | None = None,
    cancel: threading.Event | None = None,
) -> Outcome:
    """launch(), again up to `retries` times while it fails or times out; each failed attempt's files
    (logs, partial recording) move to <rundir>/attempt-<k>/, so the last attempt starts clean."""
    earlier: list[str] = []
    while True:
        o = launch(run_id, rundir, rundir / "scenario.toml", ports.take(), template, timeout_s, cancel)
        if o.status not in RETRIED or len(earlier) >= retries or (cancel is not None and cancel.is_set()):
            break
        earlier.append(f"{o.status} (exit {o.returncode}) {o.message}".strip())
        _set_aside(rundir)
    o.attempts, o.earlier = len(earlier) + 1, earlier
    _save_outcome(rundir, o)
    return o


def _set_aside(rundir: Path) -> None:
    k = 1
    while (rundir / f"attempt-{k}").exists():  # a resumed sweep's earlier attempts are kept too
        k += 1
    dest = rundir / f"attempt-{k}"
    dest.mkdir()
    for p in rundir.iterdir():
        if p.name != "scenario.toml" and not p.name.startswith("attempt-"):
            shutil.move(str(p), dest / p.name)


def _save_outcome(rundir: Path, o: Outcome) -> None:
    (rundir / OUTCOME_FILE).write_text(
        json.dumps({"status": o.status, "returncode": o.returncode, "wall_s": o.wall_s, "attempts": o.attempts})
    )


def finished_report(rundir: Path) -> dict | None:
    """On resuming: the report of a run that finished, or None to run it (again). A run stopped mid-way (its
    outcome "cancelled") may have left the report of the part it ran (`coopnav up` analyses what it recorded
    when stopped): its files are set aside as an attempt and it runs again."""
    report = read_report(rundir)
    try:
        cancelled = json.loads((rundir / OUTCOME_FILE).read_text()).get("status") == "cancelled"
    except (OSError, ValueError, AttributeError):
        cancelled = False
    if report is not None and cancelled:
        _set_aside(rundir)
        return None
    return report


def skipped_outcome(run_id: str, rundir: Path, report: dict) -> Outcome:
    """A finished run found on resuming: its wall time and exit code as recorded when it ran (0 / None if not)."""
    try:
        saved = json.loads((rundir / OUTCOME_FILE).read_text())
        wall, rc, attempts = float(saved["wall_s"]), saved.get("returncode"), int(saved.get("attempts", 1))
    except (OSError, ValueError, KeyError, TypeError):
        wall, rc, attempts = 0.0, None, 1
    return Outcome(run_id, "skipped", rc, wall, report, attempts=attempts)


def _analyze_here(rundir: Path) -> dict | None:
    from coopnav.analysis import RecordingError, analyze_recording

    try:
        return analyze_recording(str(rundir / "run.mcap"), str(rundir))
    except (RecordingError, OSError, ValueError):
        return None


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(text[-lines:])
