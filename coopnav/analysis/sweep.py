"""`coopnav sweep`: a grid of scenario variations as independent parallel runs.

Every run gets its own directory (runs/<run_id>/ with scenario.toml, params.json,
up.log, run.mcap, report.json) and its own router port, so runs never cross-talk.
Resumable: a run whose report.json exists is not run again (unless it was stopped mid-way). At the end (and after
an interruption) sweep.csv, sweep.md and the plots are written from every report.
"""

from __future__ import annotations

import json
import os
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from coopnav import tomlw
from coopnav.analysis import sweep_out
from coopnav.analysis.sweep_def import (
    RunSpec,
    SweepError,
    SweepSpec,
    expand,
    load_definition,
    scenario_for,
    validate_scenario,
)
from coopnav.analysis.sweep_run import (
    Outcome,
    PortPool,
    finished_report,
    launch_with_retries,
    skipped_outcome,
)

__all__ = ["SweepError", "SweepResult", "load_definition", "run_sweep"]


@dataclass
class SweepResult:
    out: Path
    runs: list[RunSpec]
    outcomes: dict[str, Outcome] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes.values() if o.status not in ("ok", "skipped", "cancelled")]

    @property
    def cancelled(self) -> list[Outcome]:
        """Runs stopped or never started because the sweep was asked to stop (run again to resume)."""
        return [o for o in self.outcomes.values() if o.status == "cancelled"]

    def summary(self) -> str:
        counts: dict[str, int] = {}
        for o in self.outcomes.values():
            counts[o.status] = counts.get(o.status, 0) + 1
        lines = [
            f"sweep: {len(self.runs)} runs ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}) in {self.out}"
        ]
        failed = self.failed
        lines += [f"  {o.run_id}: {o.status} (exit {o.returncode}) {o.message}" for o in failed]
        lines += [
            f"  {o.run_id}: {o.status} at attempt {o.attempts}; before: {' / '.join(o.earlier)}"
            for o in self.outcomes.values()
            if o.earlier and o not in failed
        ]
        lines += [f"  wrote {f}" for f in self.files]
        return "\n".join(lines)


def cpu_jobs(requested: int) -> int:
    """Parallel runs, bounded by the cores (each run is itself a dozen processes)."""
    cores = os.cpu_count() or 1
    return max(1, min(requested, cores)) if requested else max(1, cores // 2)


def prepare(spec: SweepSpec, out: Path) -> list[tuple[RunSpec, Path]]:
    """Write and validate every run's scenario before anything starts (a bad key fails the whole sweep)."""
    prepared = []
    for run in expand(spec):
        rundir = out / "runs" / run.run_id
        rundir.mkdir(parents=True, exist_ok=True)
        scenario = rundir / "scenario.toml"
        scenario.write_text(tomlw.dumps(scenario_for(run)))
        validate_scenario(scenario, run)
        (rundir / "params.json").write_text(
            json.dumps(
                {
                    "run_id": run.run_id,
                    "base": run.base,
                    "seed": run.seed,
                    "params": run.params,
                    "overrides": run.overrides,
                },
                indent=2,
            )
            + "\n"
        )
        prepared.append((run, rundir))
    return prepared


def run_sweep(
    spec: SweepSpec,
    out: Path | None = None,
    jobs: int = 0,
    dry_run: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
    cancel: threading.Event | None = None,
) -> SweepResult:
    """cancel: set it (e.g. from a SIGTERM handler) to stop the runs under way, start no more, and
    return with the outputs written from what finished; those runs are skipped on the next start."""
    out = Path(out) if out else Path("runs") / "sweeps" / spec.name
    prepared = prepare(spec, out)
    result = SweepResult(out, [r for r, _ in prepared])
    if dry_run:
        return result
    pending = []
    for run, rundir in prepared:
        report = finished_report(rundir)
        if report is not None:
            result.outcomes[run.run_id] = skipped_outcome(run.run_id, rundir, report)
        else:
            pending.append((run, rundir))
    template = command or spec.command or None
    cancel = cancel or threading.Event()
    ports = PortPool()
    with _Progress(len(prepared), len(prepared) - len(pending), progress) as bar:
        pool = ThreadPoolExecutor(max_workers=cpu_jobs(jobs or spec.jobs))
        futures = [
            pool.submit(_launch_one, run, rundir, ports, template, spec.timeout_s, spec.retries, cancel)
            for run, rundir in pending
        ]
        try:
            for fut in as_completed(futures):
                o = fut.result()
                result.outcomes[o.run_id] = o
                bar.done(o)
        except KeyboardInterrupt:
            cancel.set()  # each launcher stops its own run; finished reports are kept for resuming
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            result.files = write_outputs(spec, out, prepared, result.outcomes)
    return result


def _launch_one(run: RunSpec, rundir: Path, ports: PortPool, template, timeout_s, retries, cancel) -> Outcome:
    if cancel.is_set():
        return Outcome(run.run_id, "cancelled", None, 0.0, None)
    return launch_with_retries(run.run_id, rundir, ports, retries, template, timeout_s, cancel)


def write_outputs(spec: SweepSpec, out: Path, prepared, outcomes: dict[str, Outcome]) -> list[str]:
    rows = [sweep_out.row_for(run, outcomes[run.run_id]) for run, _ in prepared if run.run_id in outcomes]
    return sweep_out.write_all(spec, out, rows)


class _Progress:
    """A rich progress bar over runs (or nothing with progress=False)."""

    def __init__(self, total: int, skipped: int, enabled: bool):
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.counts = {"ok": 0, "failed": 0}
        self.bar = None

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(
                TextColumn("[bold]sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.description}"),
            )
            self.bar.start()
            self.task = self.bar.add_task(self._text(), total=self.total, completed=self.skipped)
        return self

    def _text(self) -> str:
        return f"ok {self.counts['ok']} · failed {self.counts['failed']} · skipped {self.skipped}"

    def done(self, o: Outcome) -> None:
        self.counts["ok" if o.status == "ok" else "failed"] += 1
        if self.bar is not None:
            self.bar.update(self.task, advance=1, description=self._text())

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.stop()
        return False
