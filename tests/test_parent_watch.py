"""coopnav/parent_watch.py: a child asks for SIGTERM at its starter's death, stops at once if the starter is already
gone, and ignores a variable inherited from a process that is not its parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from coopnav import parent_watch
from tests.conftest import ROOT

CHILD = """
import os, sys, time
from coopnav import parent_watch
print(parent_watch.stop_with_parent(), os.environ.get(parent_watch.ENV), flush=True)
time.sleep(float(sys.argv[1]))
"""


def run_child(env_pid: str | None, sleep_s: float = 0.0) -> str:
    env = {k: v for k, v in os.environ.items() if k != parent_watch.ENV}
    if env_pid is not None:
        env[parent_watch.ENV] = env_pid
    r = subprocess.run([sys.executable, "-c", CHILD, str(sleep_s)], capture_output=True, text=True, timeout=60,
                       env=env, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_child_watches_its_named_parent_and_does_not_pass_the_name_on():
    assert run_child(str(os.getpid())) == "watching None"
    assert parent_watch.child_environment({"A": "1"}) == {"A": "1", parent_watch.ENV: str(os.getpid())}


def test_no_parent_named_a_live_stranger_named_and_a_dead_parent_named():
    assert run_child(None) == "none None"
    assert run_child("1") == "stale None"  # alive, but not our parent: an inherited variable
    assert run_child(str(dead_pid())) == "gone None"
    assert run_child("not a pid") == "none None"


def test_the_child_gets_sigterm_when_its_parent_is_killed(tmp_path):
    """A middle process starts the child naming itself, then is SIGKILLed: the child dies of SIGTERM (it has no
    handler here), long before its 60 s sleep ends."""
    pid_file = tmp_path / "child.pid"
    middle = subprocess.Popen([sys.executable, "-c", (
        "import os, subprocess, sys, time\n"
        "from coopnav import parent_watch\n"
        f"c = subprocess.Popen([sys.executable, '-c', {CHILD!r}, '60'], env=parent_watch.child_environment(dict(os.environ)),"
        " start_new_session=True, stdout=subprocess.PIPE)\n"
        "assert c.stdout.readline().split()[0] == b'watching'\n"  # it has asked the kernel
        f"open({str(pid_file)!r}, 'w').write(str(c.pid))\n"
        "time.sleep(60)\n")], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.05)
        child = int(pid_file.read_text())
        middle.send_signal(signal.SIGKILL)
        middle.wait()
        deadline = time.monotonic() + 10
        while os.path.exists(f"/proc/{child}") and b"zombie" not in _state(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{child}") or b"zombie" in _state(child)
    finally:
        middle.kill()


def _state(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/status", "rb") as f:
            return f.read().lower()
    except OSError:
        return b"zombie"
