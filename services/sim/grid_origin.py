"""The map origin's latitude/longitude from a survey grid's CRS (terrain source "grid").

The map is the grid's projected plane, shifted so that the map origin (north 0, east 0) sits at the
grid coordinates `TerrainConfig.map_origin_in_grid` gives. When the grid names a CRS, those coordinates
transformed to WGS84 are the scenario's geodetic origin unless [scenario] sets one (coopnav/config.py
derives it, once, for every process); a geodetic origin set there that disagrees with the grid's by more
than ORIGIN_TOLERANCE_M is a configuration error. GNSS fixes and MAVLink positions away from the origin
still come from the flat-earth conversion around it (coopnav.geometry), not from the CRS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError
from pyproj.exceptions import ProjError

from services.sim.bathymetry import TerrainError, read_grid_georef
from services.sim.bathymetry_crs import crs_label, distance_m, to_lat_lon
from services.sim.config import TerrainConfig

ORIGIN_TOLERANCE_M = 100.0  # an explicit geodetic origin this far from the grid's is a mistake, not rounding


@dataclass(frozen=True)
class GridOrigin:
    lat_lon: tuple[float, float]  # WGS84, deg
    grid_xy: tuple[float, float]  # easting, northing in the grid's CRS, m
    crs: str  # the CRS's name and EPSG code
    what: str  # the format and file, for messages


def grid_geodetic_origin(cfg: TerrainConfig) -> GridOrigin | None:
    """The map origin's WGS84 position by the grid's CRS; None unless the terrain is a grid with a CRS."""
    if cfg.source != "grid":
        return None
    georef = read_grid_georef(cfg.grid_path)  # the header only: cheap on a large grid
    if georef.crs_wkt is None:
        return None
    what = f"{georef.kind} {cfg.grid_path}"
    xy = cfg.map_origin_in_grid(georef.x0, georef.y0)
    try:
        lat_lon = to_lat_lon(georef.crs_wkt, *xy)
    except ProjError as e:
        raise TerrainError(f"{what}: the map origin (easting {xy[0]:.1f}, northing {xy[1]:.1f}) has no "
                           f"latitude/longitude in {crs_label(georef.crs_wkt)} ({e})") from None  # fmt: skip
    return GridOrigin(lat_lon, xy, crs_label(georef.crs_wkt), what)


def check_geodetic_origin(cfg: TerrainConfig, origin: tuple[float, float], origin_from: str) -> None:
    """TerrainError when the scenario's geodetic origin is not where the grid's CRS puts the map origin."""
    found = grid_geodetic_origin(cfg)
    if found is None:
        return
    d = distance_m(tuple(origin), found.lat_lon)
    if d <= ORIGIN_TOLERANCE_M:
        return
    given = "set in [scenario]" if origin_from == "scenario" else f"from {origin_from}"
    (lat, lon), (glat, glon) = origin, found.lat_lon
    (x, y) = found.grid_xy
    raise TerrainError(
        f"{found.what}: scenario.geodetic_origin ({lat:.6f}, {lon:.6f}, {given}) is {d:.0f} m from where the "
        f"grid's CRS {found.crs} puts the map origin ({glat:.6f}, {glon:.6f}; easting {x:.1f}, northing "
        f"{y:.1f}); leave scenario.geodetic_origin unset to take it from the grid"
    )


def scenario_grid_origin(nodes: dict[str, Any]) -> GridOrigin | None:
    """The grid-derived geodetic origin of a scenario's simulator, if it runs on a grid with a CRS.

    Called while the scenario is validated, before the simulator's own config: a terrain config that is
    not valid gives None here, and the simulator's validation then reports it with its one line."""
    for node_id, launch in nodes.items():
        if not launch.enabled or (launch.service or node_id.split("-", 1)[0]) != "sim":
            continue
        terrain = launch.config.get("terrain")
        if not isinstance(terrain, dict) or terrain.get("source") != "grid":
            continue
        try:
            # source "flat" checks every field's type and fills the defaults without reading the file
            checked = TerrainConfig.model_validate({**terrain, "source": "flat"})
            return grid_geodetic_origin(checked.model_copy(update={"source": "grid"}))
        except (ValidationError, TerrainError):
            return None
    return None
