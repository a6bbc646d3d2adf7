"""`coopnav replay RUN.mcap [--method ...] [--out NEW.mcap]` (registered by coopnav/cli.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer()


@app.command()
def replay(
    run: Annotated[Path, typer.Argument(help="recording of a run (MCAP with uuv/sensors/** and sim/clock)")],
    method: Annotated[list[str] | None, typer.Option(help="navigation method(s): ins, terrain, coop (repeatable; default all)")] = None,
    out: Annotated[Path | None, typer.Option(help="output MCAP (default RUN.replay.mcap)")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override for every uuv_nav, e.g. registration.backend=kiss_icp")] = None,
    router: Annotated[str | None, typer.Option(help="existing router endpoint (default: start a private one)")] = None,
    stall_timeout: Annotated[float, typer.Option(min=0.5, help="wall seconds without progress before the replay "
                                                  "fails, naming the nav process it waits for")] = 120.0,
) -> None:
    """Feed a recording's sensor streams through uuv_nav processes (over the bus, on recorded sim time) and record the new estimates."""
    from coopnav.mcaptools import NotMcap
    from coopnav.replay import METHODS
    from coopnav.replay import replay as run_replay

    if not run.exists():
        typer.echo(f"error: {run}: no such recording", err=True)
        raise typer.Exit(2)
    methods = method or list(METHODS)
    target = out or run.with_suffix(".replay.mcap")
    try:
        summary = run_replay(str(run), str(target), methods, router_endpoint=router, overrides=set_ or [],
                                 stall_timeout_s=stall_timeout)
    except NotMcap as e:  # not a recording, or one that needs `coopnav mcap recover` first
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    except (ValueError, RuntimeError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(1) from None
    typer.echo(f"{target}: {summary['outputs']} estimates from {summary['inputs']} samples in {summary['wall_s']:.1f} s")


if __name__ == "__main__":
    app()
