"""`coopnav terrain info GRID` and `coopnav terrain export OUT` (registered by coopnav/cli.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from coopnav.cli_fail import fail

app = typer.Typer(help="Seafloor grids: check your own bathymetry, export the simulator's.", no_args_is_help=True)


GRID_HELP = "GeoTIFF (.tif), ESRI ASCII (.asc), NetCDF/GMT (.nc, .grd) or BAG (.bag), metres"


@app.command()
def info(grid: Annotated[Path, typer.Argument(help=GRID_HELP)]) -> None:
    """What the simulator reads from a bathymetry grid: size, cells, extent, CRS, value range, no-data."""
    from coopnav.geoframe import to_lat_lon
    from services.sim.bathymetry import TerrainError, read_grid
    from services.sim.bathymetry_crs import crs_label

    try:
        g = read_grid(grid)
        sw = to_lat_lon(g.crs_wkt, g.x0, g.y0) if g.crs_wkt is not None else None
    except TerrainError as e:
        fail(str(e))
    rows, cols = g.values.shape
    finite = g.values[np.isfinite(g.values)]
    (x_lo, x_hi), (y_lo, y_hi) = g.x_extent, g.y_extent
    typer.echo(f"{grid}: {g.kind}, {cols} x {rows} cells of {g.dx:g} x {g.dy:g} m")
    typer.echo(f"  samples: easting {x_lo:.2f}..{x_hi:.2f}, northing {y_lo:.2f}..{y_hi:.2f} "
               f"({x_hi - x_lo:.1f} x {y_hi - y_lo:.1f} m)")  # fmt: skip
    if sw is not None:
        typer.echo(f"  CRS {crs_label(g.crs_wkt)}: the south-west sample is at latitude {sw[0]:.7f}, "
                   f"longitude {sw[1]:.7f}; a run takes scenario.geodetic_origin from it")  # fmt: skip
    else:
        typer.echo("  no CRS in the file: set scenario.geodetic_origin to the map origin's lat/lon")
    typer.echo(f"  values {finite.min():.2f}..{finite.max():.2f} as stored, {g.values.size - finite.size} no-data cells")
    sign = "elevation (negative below the surface)" if finite.max() <= 0 else (
        "depth (positive down)" if finite.min() >= 0 else "mixed signs: elevation with land, or depth with errors")
    typer.echo(f"  looks like {sign}; use it with --set sim.terrain.source=grid --set sim.terrain.grid_path={grid}")


EPSG_HELP = "write it in this projected CRS (e.g. 32652: UTM zone 52N), the map origin at its geodetic origin"


@app.command()
def export(
    out: Annotated[Path, typer.Argument(help="output grid: .tif, .asc, .nc or .grd (by extension)")],
    scenario: Annotated[str, typer.Option(help="scenario name in deploy/scenarios or a TOML file")] = "paper-high",
    set_: Annotated[list[str] | None, typer.Option("--set", help="sim.KEY=VALUE, e.g. sim.terrain.crop=[0,0,24,24]")] = None,
    epsg: Annotated[int | None, typer.Option(help=EPSG_HELP)] = None,
) -> None:
    """Write the scenario's seafloor, exactly as the simulator builds it, as a grid (elevation): in map
    metres, or with --epsg in that CRS, placed so that a run on the file derives the same geodetic origin."""
    from pyproj.exceptions import ProjError

    from coopnav.config import ConfigError, build_config, load_scenario
    from coopnav.geoframe import from_lat_lon
    from coopnav.launch import service_spec
    from coopnav.run_overrides import apply_run_overrides
    from services.sim.bathymetry import Grid, TerrainError
    from services.sim.bathymetry_crs import crs_label, projected_crs_wkt
    from services.sim.bathymetry_write import write_grid
    from services.sim.terrain import build_terrain

    try:
        wkt = projected_crs_wkt(epsg, f"--epsg {epsg}") if epsg is not None else None
        sc = apply_run_overrides(load_scenario(scenario), sets=set_ or [])
        cfg = build_config(service_spec("sim").config, sc, "sim")
        # the map origin's grid coordinates: the scenario's geodetic origin in the CRS, or the map's own 0, 0
        e0, n0 = from_lat_lon(wkt, *sc.scenario.geodetic_origin) if wkt is not None else (0.0, 0.0)
        terrain = build_terrain(cfg.terrain, sc.scenario.seed)
        grid = Grid(-terrain.depth, e0 + terrain.origin_east_m, n0 + terrain.origin_north_m, terrain.cell_m,
                    terrain.cell_m, "export", wkt)  # fmt: skip
        path = write_grid(out, grid)
    except (ConfigError, TerrainError) as e:
        fail(str(e))
    except ProjError as e:
        fail(f"--epsg {epsg}: scenario.geodetic_origin {sc.scenario.geodetic_origin} is not in it ({e})")
    rows, cols = terrain.depth.shape
    if wkt is not None:
        frame = (f"in {crs_label(wkt)}, the map origin (scenario.geodetic_origin "
                 f"{sc.scenario.geodetic_origin}) at easting {e0:.3f}, northing {n0:.3f}")  # fmt: skip
    else:
        frame = (f"easting = map east {terrain.origin_east_m:g}.., "
                 f"northing = map north {terrain.origin_north_m:g}..")  # fmt: skip
    typer.echo(f"{path}: {cols} x {rows} cells of {terrain.cell_m:g} m, elevation (m, negative down), "
               f"{frame}; {terrain.source}")  # fmt: skip
