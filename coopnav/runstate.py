"""A service's state on disk, kept across a restart of its process: `<run dir>/state/<node id>.<ext>`.

What a vehicle keeps in non-volatile memory: the navigation filter (services/uuv_nav/checkpoint.py),
the autopilot's mission and progress (services/uuv_autopilot/storage.py). The run directory is
COOPNAV_RUN_DIR, set by `coopnav up` (which clears state/ at its start) and by the systemd units;
unset, nothing is kept. Files are replaced atomically, so a reader never sees half of one. Each
file carries a run key (scenario name and seed): a file written by another run is not used.
"""

from __future__ import annotations

import os
from pathlib import Path

RUN_DIR_ENV = "COOPNAV_RUN_DIR"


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
