"""A service's state on disk, kept across a restart of its process: `<run dir>/state/<node id>.<ext>`.

What a vehicle keeps in non-volatile memory: the navigation filter (services/uuv_nav/checkpoint.py),
the autopilot's mission and progress (services/uuv_autopilot/storage.py). The run directory is
COOPNAV_RUN_DIR, set by `coopnav up` (which clears state/ at its start) and by the systemd units;
unset, nothing is kept. Files are replaced atomically, so a reader never sees half of one. Each
file carries a run key (scenario name and seed): a file written by another run is not used. A file
that cannot be written is counted and warned about once; the service goes on (a full or read-only
disk costs a restart its resume, not the run).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

RUN_DIR_ENV = "COOPNAV_RUN_DIR"
NONE_KEPT = "nothing kept"


def path_for(node_id: str, ext: str) -> Path | None:
    """Where node_id's state lives; None without a run directory."""
    run_dir = os.environ.get(RUN_DIR_ENV)
    return Path(run_dir) / "state" / f"{node_id}.{ext}" if run_dir else None


def run_key(scenario) -> str:
    """What identifies a run's state: its scenario's name and seed (coopnav.config.Scenario)."""
    return f"{scenario.scenario.name}/seed {scenario.scenario.seed}"


def write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def read(path: Path, key: str, decode: Callable[[bytes], dict]) -> tuple[dict | None, str]:
    """(the state decode() makes of the file, "") if it was written for run key `key`; (None, why not)."""
    if not path.exists():
        return None, NONE_KEPT
    try:
        state = decode(path.read_bytes())
    except (OSError, ValueError, KeyError) as e:
        return None, f"unreadable state {path} ({e})"
    if str(state.pop("run_key", "")) != key:
        return None, f"state {path} is another run's"
    return state, ""


def take_up(node, path: Path, decode: Callable[[bytes], dict], resume: Callable[[dict], None]) -> None:
    """At a process's start: hand what a previous process of this node kept to resume(state)."""
    state, why_not = read(path, run_key(node.scenario), decode)
    if state is not None:
        resume(state)
        node.log.info("state kept by a previous process found (%s): taking it up", path)
    elif why_not != NONE_KEPT:
        node.log.warning("%s: starting afresh", why_not)


def keep(node, path: Path, encode: Callable[[str], bytes]) -> None:
    """Replace the node's state file with encode(run key); a failure is counted and warned once."""
    try:
        write_atomic(path, encode(run_key(node.scenario)))
    except OSError as e:
        node.count("state_write_failed")
        node.warn_once("state_write_failed", f"cannot write the state {path}: {e}")
