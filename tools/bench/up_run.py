"""`coopnav up` as the whole-system benchmarks run it: the scenario's own speed (max for the
paper scenarios), no progress bar, no analysis, a router port and an output folder of its own."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from coopnav.bus import free_port  # noqa: E402 - after the path insert (run as a script)


def up_argv(scenario: str, duration_s: float, out: Path, sets: Sequence[str] = ()) -> list[str]:
    """The command line: `python -m coopnav.cli up ...`, run it with cwd = the checkout to measure."""
    argv = [sys.executable, "-m", "coopnav.cli", "up", "--scenario", scenario, "--duration", str(duration_s),
            "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze"]
    for s in sets:
        argv += ["--set", s]
    return argv


def run_up(scenario: str, duration_s: float, tree: Path = ROOT, sets: Sequence[str] = (),
           env: dict[str, str] | None = None) -> tuple[Path, dict]:
    """Run it in `tree` (a checkout), with `env` added to the environment; (output folder, its cpu.json).
    Exits with the tail of stderr on failure."""
    out = Path(tempfile.mkdtemp(prefix="coopnav-bench-"))
    r = subprocess.run(up_argv(scenario, duration_s, out, sets), cwd=tree, capture_output=True, text=True,
                       env={**os.environ, **(env or {})})
    if r.returncode != 0:
        sys.exit(f"coopnav up failed in {tree}: {r.stderr[-2000:]}")
    return out, json.loads((out / "cpu.json").read_text())
