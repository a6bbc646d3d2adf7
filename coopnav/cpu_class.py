"""A node's `cpu_class`: "background" children run SCHED_IDLE (the recorder, the estimators nobody steers by), so
the command path's processes get the cores first."""

from __future__ import annotations

import logging
import os

log = logging.getLogger("supervisor")


def set_background(pid: int) -> bool:
    """SCHED_IDLE for a just-started child (cpu_class "background"). Set before the child has
    started any thread (it is still starting Python), so every thread it makes inherits it.
    Lowering one's own class needs no privilege; where there is no SCHED_IDLE it is a no-op."""
    if not hasattr(os, "SCHED_IDLE"):
        return False
    try:
        os.sched_setscheduler(pid, os.SCHED_IDLE, os.sched_param(0))
    except OSError as e:  # e.g. the child already exited
        log.warning("could not make pid %d background: %s", pid, e)
        return False
    return True


def set_normal(pid: int) -> None:
    """Every thread of a background child back to SCHED_OTHER (best effort: leaving SCHED_IDLE needs
    CAP_SYS_NICE or a permissive RLIMIT_NICE; without it the child stays background)."""
    if not hasattr(os, "SCHED_IDLE"):
        return
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        tids = [pid]
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError as e:
            log.debug("pid %d thread %d stays background: %s", pid, tid, e)
