"""`coopnav analyze` and `coopnav sweep` (typer commands; coopnav/cli.py registers them)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Annotated

import typer

from coopnav.cli_fail import fail
from coopnav.stopsignal import install_stop_handlers


def analyze(
    recording: Annotated[
        Path,
        typer.Argument(help="run.mcap (finished, recovered or truncated), or a run directory holding one"),
    ],
    out: Annotated[Path | None, typer.Option(help="output directory (default: beside the recording)")] = None,
    plots: Annotated[bool, typer.Option(help="write the PNG figures")] = True,
) -> None:
    """Table 5 from a recording alone: report.json, report.md, figures, TUM trajectories."""
    from coopnav.analysis import RecordingError, analyze_recording, summary_table

    try:
        report = analyze_recording(str(recording), str(out) if out else None, plots=plots)
    except RecordingError as e:
        fail(str(e))
    typer.echo(summary_table(report))
    typer.echo(f"report: {Path(out or Path(report['recording']).parent) / 'report.md'}")


def sweep(
    definition: Annotated[
        Path, typer.Argument(help="sweep definition TOML (e.g. deploy/sweeps/acoustic-delay.toml)")
    ],
    out: Annotated[Path | None, typer.Option(help="sweep directory (default: runs/sweeps/<name>)")] = None,
    jobs: Annotated[int, typer.Option(help="runs in parallel (0 = from the definition, else by cores)")] = 0,
    duration: Annotated[
        float | None, typer.Option(help="simulated seconds of every run (a shorter sweep)")
    ] = None,
    seeds: Annotated[
        str | None, typer.Option(help="comma-separated seeds, overriding the definition's")
    ] = None,
    dry_run: Annotated[bool, typer.Option(help="list the runs and exit")] = False,
    quiet: Annotated[bool, typer.Option(help="no progress bar")] = False,
    merge: Annotated[
        list[Path] | None,
        typer.Option(
            metavar="<csv>",
            help="run nothing: write sweep.csv, sweep.md and the plots from these sweep.csv files "
            "(repeat it; default --out runs/sweeps/<name>-merged; --seeds filters)"
        ),
    ] = None,
) -> None:
    """Run a grid of scenario variations in parallel (resumable) and write sweep.csv and plots."""
    from coopnav.analysis.sweep import SweepError, load_definition, run_sweep

    if merge:
        _merge(definition, merge, out, _seeds(seeds), duration=duration, jobs=jobs, dry_run=dry_run)
        return

    stop = threading.Event()  # SIGTERM/SIGINT: stop the runs under way (each stops its services), keep the rest
    install_stop_handlers(stop, dump_after_s=None)
    try:
        sdef = load_definition(definition, duration=duration, seeds=_seeds(seeds))
        result = run_sweep(sdef, out, jobs=jobs, dry_run=dry_run, progress=not quiet, cancel=stop)
    except SweepError as e:
        fail(str(e))
    if dry_run:
        for run in result.runs:
            typer.echo(f"{run.run_id}: {run.params}")
        return
    typer.echo(result.summary())
    if stop.is_set():
        fail(f"sweep interrupted: {len(result.cancelled)} of {len(result.runs)} runs not finished; "
              "the same command resumes it", 1)
    if result.failed:
        raise typer.Exit(1)


def _merge(definition: Path, csvs: list[Path], out: Path | None, seeds, **not_for_merge) -> None:
    from coopnav.analysis.sweep import SweepError, load_definition
    from coopnav.analysis.sweep_merge import merge_sweeps

    given = [f"--{k.replace('_', '-')}" for k, v in not_for_merge.items() if v]
    if given:
        fail(f"--merge runs nothing, so {', '.join(given)} does not apply")
    try:
        sdef = load_definition(definition)
        result = merge_sweeps(sdef, csvs, out or Path("runs") / "sweeps" / f"{sdef.name}-merged", seeds)
    except SweepError as e:
        fail(str(e))
    typer.echo(result.summary())


def _seeds(text: str | None) -> list[int] | None:
    if not text:
        return None
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        fail(f"--seeds {text!r}: expected comma-separated integers")


def register(app: typer.Typer) -> None:
    """Add `analyze` and `sweep` to the coopnav CLI."""
    app.command("analyze")(analyze)
    app.command("sweep")(sweep)
