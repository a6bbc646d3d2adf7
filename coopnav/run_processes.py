"""A run's child processes for the supervisor: their environment, their start with a log and a session of
their own, their stop, and the errors that fail a run."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from coopnav import ROOT, parent_watch
from coopnav.config import STOP_TIMEOUT_S
from coopnav.launch import NodePlan


class RunFailed(Exception):
    pass


def last_line(path: Path) -> str:
    """The last non-empty line of a child's log ("" if none): what a child that exited said last."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 4096))
            lines = [ln for ln in f.read().decode("utf-8", "replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


class ChildExited(RunFailed):
    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = code


@dataclass
class Child:
    plan: NodePlan
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None
    restarts: list[float] = field(default_factory=list)
    next_start: float = 0.0
    gave_up: bool = False
    on_bus: bool = False  # its liveliness token seen since it (re)started
    off_bus_since: float | None = None  # monotonic time its token was first missed while it runs
    lost: bool = False  # reported as having left the bus
    ready_by: float = 0.0  # monotonic time by which a starting node must be alive


def child_env(router: str, run_dir: Path) -> dict[str, str]:
    env = parent_watch.child_environment(dict(os.environ))  # each stops when the supervisor dies
    env["COOPNAV_ROUTER"] = router
    env["COOPNAV_RUN_DIR"] = str(run_dir)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    return env


def spawn(argv: list[str], log_path: Path, env: dict[str, str]) -> subprocess.Popen:
    logf = open(log_path, "ab")  # noqa: SIM115 - owned by the child
    try:
        return subprocess.Popen(
            argv, stdout=logf, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True
        )
    finally:
        logf.close()


def terminate(proc: subprocess.Popen | None, grace_s: float = STOP_TIMEOUT_S, signalled: bool = False) -> int | None:
    """SIGTERM (unless `signalled` already), then SIGKILL after grace_s; the exit code."""
    if proc is None or proc.poll() is not None:
        return None if proc is None else proc.returncode
    if not signalled:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def check_port_free(port: int) -> None:
    """Our router must be the one at the endpoint: with another listening there (another `coopnav up` on
    the same --port), ours fails to bind while every node joins the other run's bus (seen: two runs mixed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port with only closed connections is free
        try:
            s.bind(("127.0.0.1", port))
        except OSError as e:
            raise RunFailed(f"port {port} on 127.0.0.1 is in use ({e.strerror}): another coopnav up or "
                            "router? choose another with --port") from None
