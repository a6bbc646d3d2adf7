"""The map frame on a survey grid with a CRS (terrain source "grid"): its CRS and the map origin's lat/lon.

The map is the grid's projected plane, shifted so that the map origin (north 0, east 0) sits at the
grid coordinates `TerrainConfig.map_origin_in_grid` gives. When the grid names a CRS, coopnav/config.py
derives, once for every process, the scenario's map frame from it (scenario.map_crs, map_crs_origin_m:
GNSS fixes, MAVLink positions and mission waypoints convert through that CRS, coopnav.geoframe) and,
unless [scenario] sets one, its geodetic origin (those coordinates transformed to WGS84). A geodetic origin
set there that disagrees with the grid's by more than ORIGIN_TOLERANCE_M, or a map CRS set there that is
not the grid's, is a configuration error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError
from pyproj.exceptions import ProjError

from coopnav.geoframe import to_lat_lon
from services.sim.bathymetry import TerrainError, read_grid_georef
from services.sim.bathymetry_crs import crs_label, distance_m, same_crs
from services.sim.config import TerrainConfig

ORIGIN_TOLERANCE_M = 100.0  # an explicit geodetic origin this far from the grid's is a mistake, not rounding
ORIGIN_MATCH_M = 1e-3  # the map CRS's origin must be the terrain's: both place the same map


@dataclass(frozen=True)
class GridOrigin:
    lat_lon: tuple[float, float]  # WGS84, deg
    grid_xy: tuple[float, float]  # easting, northing in the grid's CRS, m
    crs: str  # the CRS's name and EPSG code
    crs_wkt: str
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
    return GridOrigin(lat_lon, xy, crs_label(georef.crs_wkt), georef.crs_wkt, what)


def check_scenario_frame(cfg: TerrainConfig, meta) -> None:
    """TerrainError when the scenario's geodetic origin is not where the grid's CRS puts the map origin, or
    its map CRS (scenario.map_crs, map_crs_origin_m) is not the grid's plane at that point."""
    found = grid_geodetic_origin(cfg)
    if found is None:
        return
    _check_geodetic_origin(found, tuple(meta.geodetic_origin), meta.geodetic_origin_from)
    if meta.map_crs is not None:
        _check_map_crs(found, meta.map_crs, tuple(meta.map_crs_origin_m))


def _check_geodetic_origin(found: GridOrigin, origin: tuple[float, float], origin_from: str) -> None:
    d = distance_m(origin, found.lat_lon)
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


def _check_map_crs(found: GridOrigin, crs_wkt: str, origin_m: tuple[float, float]) -> None:
    # the terrain is the grid's plane: a map frame in another CRS, or shifted, would put it off the chart
    if not same_crs(crs_wkt, found.crs_wkt):
        raise TerrainError(f"{found.what}: scenario.map_crs {crs_label(crs_wkt)} is not the grid's CRS "
                           f"{found.crs}; leave scenario.map_crs unset to take it from the grid")  # fmt: skip
    d = math.dist(origin_m, found.grid_xy)
    if d > ORIGIN_MATCH_M:
        (e, n), (x, y) = origin_m, found.grid_xy
        raise TerrainError(
            f"{found.what}: scenario.map_crs_origin_m (easting {e:.3f}, northing {n:.3f}) is {d:.3f} m from "
            f"where the terrain puts the map origin (easting {x:.3f}, northing {y:.3f}); move the terrain "
            "with sim.terrain.grid_origin_m, or leave scenario.map_crs unset"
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
