"""The `coopnav` command line."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from coopnav import cli_analysis, cli_mission, cli_replay, cli_terrain
from coopnav.cli_fail import fail
from coopnav.config import ConfigError

app = typer.Typer(help="coopnav: cooperative UUV/USV navigation as a distributed system.", no_args_is_help=True)
mcap_app = typer.Typer(help="Inspect and repair MCAP recordings.", no_args_is_help=True)
systemd_app = typer.Typer(help="systemd units generated from the launch manifest.", no_args_is_help=True)
app.add_typer(mcap_app, name="mcap")
app.add_typer(systemd_app, name="systemd")
app.add_typer(cli_mission.app, name="mission")
app.add_typer(cli_terrain.app, name="terrain")
app.command("replay")(cli_replay.replay)
cli_analysis.register(app)


@app.command()
def up(
    scenario: Annotated[str, typer.Option(help="scenario name in deploy/scenarios or a TOML file")] = "paper-high",
    out: Annotated[Path, typer.Option(help="run directory (logs/, run.mcap, report)")] = Path("runs/latest"),
    duration: Annotated[float | None, typer.Option(help="simulated seconds (overrides the scenario)")] = None,
    speed: Annotated[str | None, typer.Option(help='"max" or a real-time factor')] = None,
    port: Annotated[int, typer.Option(help="router TCP port on 127.0.0.1 (one per concurrent run)")] = 7447,
    quiet: Annotated[bool, typer.Option(help="no progress bar")] = False,
    analyze: Annotated[bool, typer.Option(help="analyse the recording at the end")] = True,
    plots: Annotated[bool, typer.Option(help="draw the report's figures (~2 s; the numbers and TUM files either way)")] = True,
    foxglove: Annotated[int | None, typer.Option(
        help="serve the run live to Foxglove on this WebSocket port (8765: its default; the foxglove_bridge node)",
        min=0, max=65535)] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="scenario.KEY=VALUE or NODE.KEY=VALUE (node config; SERVICE.KEY=VALUE: each instance)"),
    ] = None,
) -> None:
    """Run a scenario end to end: router, every service as a process, a recording, a report."""
    from coopnav.run_processes import RunFailed
    from coopnav.up import up as run_up

    try:
        completed, sc = run_up(scenario, out, duration, speed, port, quiet, set_ or [], foxglove)
    except ConfigError as e:
        fail(f"config: {e}")
    except RunFailed as e:
        fail(f"run failed: {e}", 1)
    if not completed:
        fail("run interrupted before the scenario completed", 1)
    typer.echo(f"recording: {out / 'run.mcap'}")
    if analyze:
        _analyze_run(out, plots)


def _analyze_run(out: Path, plots: bool = True) -> None:
    from coopnav.analysis import RecordingError, analyze_recording, summary_table

    try:
        report = analyze_recording(str(out / "run.mcap"), str(out), plots=plots)
    except RecordingError as e:
        fail(f"analysis: {e}", 1)
    typer.echo(summary_table(report))
    typer.echo(f"report: {out / 'report.md'}")


@app.command()
def node(
    node_id: Annotated[str, typer.Argument(help="node id in the scenario, e.g. uuv_nav-coop")],
    scenario: Annotated[str, typer.Option(envvar="COOPNAV_SCENARIO")] = "paper-high",
    router: Annotated[str | None, typer.Option(envvar="COOPNAV_ROUTER")] = None,
) -> None:
    """Run one node of a scenario in the foreground (what systemd's coopnav@.service runs)."""
    from coopnav import bus
    from coopnav.config import load_scenario
    from coopnav.launch import plan, start_gate_sets

    try:
        sc = load_scenario(scenario)
        plans = {p.node_id: p for p in plan(sc)}
    except ConfigError as e:
        fail(f"config: {e}")
    if node_id == "router":
        os.execv(sys.executable, [sys.executable, "-m", "services.router", "--listen", router or bus.router_endpoint()])
    if node_id not in plans:
        fail(f"{sc.path}: no enabled node {node_id!r} (have: {', '.join(plans)})")
    argv = plans[node_id].argv(sc.path, router or bus.router_endpoint(), start_gate_sets(list(plans.values()), node_id))
    os.execv(argv[0], argv)


@app.command()
def topics(
    seconds: Annotated[float, typer.Option(help="how long to listen (wall s)")] = 2.0,
    router: Annotated[str | None, typer.Option(envvar="COOPNAV_ROUTER")] = None,
) -> None:
    """Live keys with their rates, types and publishers, and the nodes alive."""
    from rich.console import Console
    from rich.table import Table

    from coopnav import bus
    from coopnav import topics as tt

    counts: dict[str, list] = {}
    alive: list[str] = []
    with bus.open_session(router) as session:
        sub = session.declare_subscriber(
            "**", lambda s: counts.setdefault(str(s.key_expr), [0, str(s.encoding)]).__setitem__(0, counts[str(s.key_expr)][0] + 1)
        )
        time.sleep(seconds)
        sub.undeclare()
        for reply in session.liveliness().get("sys/alive/*", timeout=1.0):
            if reply.ok is not None:
                alive.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    table = Table(title=f"live topics ({seconds:.1f} s)")
    for col in ("key", "type", "rate (msg/s wall)", "publisher", "nominal (Hz sim)"):
        table.add_column(col)
    for key in sorted(counts):
        n, enc = counts[key]
        try:
            t = tt.lookup(key)
            pub, nominal = t.publisher, f"{t.rate_hz:g}"
        except KeyError:
            pub, nominal = "? (not in table)", ""
        table.add_row(key, bus.type_from_encoding(enc) or enc, f"{n / seconds:.1f}", pub, nominal)
    console = Console(width=max(140, Console().width))  # never wrap keys
    console.print(table)
    console.print(f"alive: {', '.join(sorted(alive)) or '(none)'}")


@app.command()
def echo(
    key: Annotated[str, typer.Argument(help="key expression, e.g. uuv/nav/coop/pose")],
    count: Annotated[int, typer.Option(help="stop after N messages (0 = until Ctrl-C)")] = 0,
    router: Annotated[str | None, typer.Option(envvar="COOPNAV_ROUTER")] = None,
) -> None:
    """Print decoded messages on a key."""
    import queue

    from google.protobuf import text_format

    from coopnav import bus, schemas

    q: queue.SimpleQueue = queue.SimpleQueue()
    n = 0
    with bus.open_session(router) as session:
        sub = session.declare_subscriber(key, lambda s: q.put((str(s.key_expr), str(s.encoding), s.payload.to_bytes())))
        try:
            while count == 0 or n < count:
                try:
                    k, enc, payload = q.get(timeout=0.2)
                except queue.Empty:
                    continue
                type_name = bus.type_from_encoding(enc)
                try:
                    text = text_format.MessageToString(schemas.decode(type_name, payload), as_one_line=True)
                except Exception as e:
                    text = f"<undecodable {enc}: {e}>"
                typer.echo(f"{k} [{type_name}] {text}")
                n += 1
        except KeyboardInterrupt:
            pass
        finally:
            sub.undeclare()


@mcap_app.command("info")
def mcap_info(file: Path) -> None:
    """Channels, message counts, time span and metadata of a recording (finished or not)."""
    from coopnav import mcaptools

    try:
        typer.echo(mcaptools.info_text(mcaptools.info(file)))
    except mcaptools.NotMcap as e:
        fail(str(e))


@mcap_app.command("recover")
def mcap_recover(
    file: Path, out: Annotated[Path | None, typer.Option(help="output file (default FILE.recovered.mcap)")] = None
) -> None:
    """Salvage a recording whose writer was killed (no footer): rewrite every complete record."""
    from coopnav import mcaptools

    target = out or file.with_suffix(".recovered.mcap")
    try:
        n = mcaptools.recover(file, target)
    except mcaptools.NotMcap as e:
        fail(str(e))
    typer.echo(f"recovered {n} messages into {target}")


@systemd_app.command("generate")
def systemd_generate(
    scenario: Annotated[str, typer.Option()] = "paper-high",
    out: Annotated[Path, typer.Option(help="directory for the units")] = Path("deploy/systemd/generated"),
) -> None:
    """Write coopnav@.service drop-ins and coopnav.target for a scenario's nodes."""
    from coopnav import systemd
    from coopnav.config import load_scenario

    try:
        paths = systemd.generate(load_scenario(scenario), out)
    except ConfigError as e:
        fail(f"config: {e}")
    for p in paths:
        typer.echo(str(p))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
