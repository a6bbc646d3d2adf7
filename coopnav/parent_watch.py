"""A run's processes stop when the process that started them dies, even by SIGKILL.

Every node, the router and the fork server run in sessions of their own (the supervisor stops them in
waves, and a Ctrl-C in the terminal must reach only the supervisor), so nothing else ends them: a
SIGKILLed `coopnav up` (an out-of-memory kill, a test harness's `Popen.kill()`) left its dozen processes
running, on the same port, recording into the same directory (found: the orphans of two killed runs).
A sweep's `coopnav up` runs had the same problem when the sweep was killed.

The starter names itself in the child's environment (COOPNAV_PARENT_PID, `child_environment`); the child,
as it installs its stop handlers, asks the kernel for a SIGTERM when its parent dies (Linux's
prctl(PR_SET_PDEATHSIG)), which its handlers turn into an ordinary stop (exit 0, a finished recording).
The kernel sends it when the parent *thread* ends: the supervisor and a sweep start their children from
the thread that waits for them. A forked node's first parent is the fork server's middle process, which
exits at once; the node waits to be adopted by the supervisor (`await_adoption`) before it asks.
Under systemd nothing sets the variable and units stop as systemd has them.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time

ENV = "COOPNAV_PARENT_PID"
PR_SET_PDEATHSIG = 1


def child_environment(env: dict[str, str]) -> dict[str, str]:
    """`env` for a child that is to stop when this process dies."""
    return {**env, ENV: str(os.getpid())}


def _named_parent() -> int | None:
    try:
        return int(os.environ.get(ENV, ""))
    except ValueError:
        return None


def await_adoption(timeout_s: float = 2.0) -> None:
    """In a process forked through an intermediate one that exits at once: wait until the named parent
    (a child subreaper) has adopted it, so that `stop_with_parent` watches the right process."""
    parent, end = _named_parent(), time.monotonic() + timeout_s
    while parent is not None and os.getppid() != parent and time.monotonic() < end:
        time.sleep(0.001)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_with_parent(sig: int = signal.SIGTERM) -> str:
    """Ask for `sig` when the named parent dies. Returns "watching"; "gone" if it died before we asked (the
    caller stops now); "none" with no parent named; "stale" if the named process lives but is not our parent
    (the variable inherited through a process that did not set it: ignored); "unsupported" off Linux.
    The variable is removed, so that our own children do not inherit it."""
    parent = _named_parent()
    os.environ.pop(ENV, None)
    if parent is None:
        return "none"
    if not sys.platform.startswith("linux"):
        return "unsupported"
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return "unsupported"
    except (OSError, AttributeError):
        return "unsupported"
    if os.getppid() == parent:  # asked first, checked after: a death in between is seen here
        return "watching"
    libc.prctl(PR_SET_PDEATHSIG, 0, 0, 0, 0)
    return "stale" if _alive(parent) else "gone"
