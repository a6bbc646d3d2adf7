"""`coopnav terrain info GRID` and `coopnav terrain export OUT` (registered by coopnav/cli.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

app = typer.Typer(help="Seafloor grids: check your own bathymetry, export the simulator's.", no_args_is_help=True)


def _fail(text: str, code: int = 2) -> None:
    typer.echo(f"error: {text}", err=True)
    raise typer.Exit(code)


@app.command()
def info(grid: Annotated[Path, typer.Argument(help="GeoTIFF (.tif), ESRI ASCII (.asc) or NetCDF/GMT (.nc, .grd), metres")]) -> None:
    """What the simulator reads from a bathymetry grid: size, cells, extent, value range, no-data."""
    from services.sim.bathymetry import TerrainError, read_grid

    try:
        g = read_grid(grid)
    except TerrainError as e:
        _fail(str(e))
    rows, cols = g.values.shape
    finite = g.values[np.isfinite(g.values)]
    (x_lo, x_hi), (y_lo, y_hi) = g.x_extent, g.y_extent
    typer.echo(f"{grid}: {g.kind}, {cols} x {rows} cells of {g.dx:g} x {g.dy:g} m")
    typer.echo(f"  samples: easting {x_lo:.2f}..{x_hi:.2f}, northing {y_lo:.2f}..{y_hi:.2f} "
               f"({x_hi - x_lo:.1f} x {y_hi - y_lo:.1f} m)")  # fmt: skip
    typer.echo(f"  values {finite.min():.2f}..{finite.max():.2f} as stored, {g.values.size - finite.size} no-data cells")
    sign = "elevation (negative below the surface)" if finite.max() <= 0 else (
        "depth (positive down)" if finite.min() >= 0 else "mixed signs: elevation with land, or depth with errors")
    typer.echo(f"  looks like {sign}; use it with --set sim.terrain.source=grid --set sim.terrain.grid_path={grid}")


@app.command()
def export(
    out: Annotated[Path, typer.Argument(help="output grid: .tif, .asc, .nc or .grd (by extension)")],
    scenario: Annotated[str, typer.Option(help="scenario name in deploy/scenarios or a TOML file")] = "paper-high",
    set_: Annotated[list[str] | None, typer.Option("--set", help="sim.KEY=VALUE, e.g. sim.terrain.crop=[0,0,24,24]")] = None,
) -> None:
    """Write the scenario's seafloor, exactly as the simulator builds it, as a grid in map metres (elevation)."""
    from coopnav.config import ConfigError, build_config, load_scenario
    from coopnav.launch import service_spec
    from coopnav.supervisor import apply_run_overrides
    from services.sim.bathymetry import Grid, TerrainError
    from services.sim.bathymetry_write import write_grid
    from services.sim.terrain import build_terrain

    try:
        sc = apply_run_overrides(load_scenario(scenario), sets=set_ or [])
        cfg = build_config(service_spec("sim").config, sc, "sim")
        terrain = build_terrain(cfg.terrain, sc.scenario.seed)
        grid = Grid(-terrain.depth, terrain.origin_east_m, terrain.origin_north_m, terrain.cell_m, terrain.cell_m,
                    "export")  # fmt: skip
        path = write_grid(out, grid)
    except (ConfigError, TerrainError) as e:
        _fail(str(e))
    rows, cols = terrain.depth.shape
    typer.echo(f"{path}: {cols} x {rows} cells of {terrain.cell_m:g} m, elevation (m, negative down), easting = map east "
               f"{terrain.origin_east_m:g}.., northing = map north {terrain.origin_north_m:g}..; {terrain.source}")
