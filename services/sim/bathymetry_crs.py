"""The coordinate reference system (CRS) of a survey grid, with pyproj.

A grid's CRS is kept as WKT text (`Grid.crs_wkt`): plain, hashable data that every format can carry.
Only a projected CRS in metres is usable: the simulator takes the grid's metres as map metres.
Transforms to and from latitude/longitude are coopnav.geoframe's (to_lat_lon, from_lat_lon), the map
frame's own.
"""

from __future__ import annotations

import re
from functools import lru_cache

import pyproj
from pyproj.exceptions import CRSError

from services.sim.bathymetry import TerrainError


def projected_crs_wkt(crs_input: int | str | dict, what: str) -> str:
    """WKT of a projected CRS in metres, from an EPSG code, WKT / PROJ text or CF grid-mapping attributes.

    `what` names the file (and where in it the CRS was found) for the one-line TerrainError."""
    try:
        if isinstance(crs_input, dict):
            crs = pyproj.CRS.from_cf(crs_input)
        else:
            crs = pyproj.CRS.from_user_input(crs_input)
    except CRSError as e:
        text = " ".join(str(e).split())  # PROJ's messages can span lines
        raise TerrainError(f"{what}: not a CRS pyproj can read ({text})") from None
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs  # a compound CRS adds a vertical datum
    if horizontal.is_geographic:
        raise TerrainError(f"{what}: is in latitude/longitude ({horizontal.name}), not a projected CRS "
                           "in metres (reproject a file, e.g. gdalwarp -t_srs EPSG:326NN for UTM zone NN)")
    if not horizontal.is_projected:
        raise TerrainError(f"{what}: CRS {horizontal.name!r} is not a projected (map) CRS")
    units = {(a.unit_name, a.unit_conversion_factor) for a in horizontal.axis_info[:2]}
    if any(abs(factor - 1.0) > 1e-12 for _, factor in units):
        names = ", ".join(sorted(name for name, _ in units))
        raise TerrainError(f"{what}: CRS {horizontal.name!r} is in {names}; the simulator needs a grid in "
                           "metres")  # fmt: skip
    return horizontal.to_wkt()


def epsg_from_text(text: str) -> int | None:
    """The EPSG code in a file's spelling of it: "32652", "EPSG:32652", "epsg:32652" or a name that ends
    in one, "WGS 84 / UTM zone 52N (EPSG:32652)" (BAG, netCDF attributes); None if it has none."""
    m = re.fullmatch(r"\s*(?:EPSG:)?(\d+)\s*", text, flags=re.IGNORECASE) or re.search(r"EPSG:(\d+)", text,
                                                                                    flags=re.IGNORECASE)
    return int(m.group(1)) if m else None


def is_vertical_crs(crs_input: int | str) -> bool:
    """A vertical datum (a BAG's second reference system, say): not the grid's horizontal CRS."""
    try:
        return pyproj.CRS.from_user_input(crs_input).is_vertical
    except CRSError:
        return False


@lru_cache(maxsize=16)
def _crs(wkt: str) -> pyproj.CRS:
    return pyproj.CRS.from_wkt(wkt)


def same_crs(a: str, b: str) -> bool:
    return _crs(a) == _crs(b)


def crs_label(wkt: str) -> str:
    """'WGS 84 / UTM zone 52N (EPSG:32652)', or the bare name when no EPSG code matches."""
    crs = _crs(wkt)
    code = crs.to_epsg()
    return f"{crs.name} (EPSG:{code})" if code else crs.name


def distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Geodesic distance (m, WGS84) between two (lat, lon) positions."""
    _, _, d = pyproj.Geod(ellps="WGS84").inv(a[1], a[0], b[1], b[0])
    return float(d)


def epsg_code(wkt: str) -> int | None:
    return _crs(wkt).to_epsg()


def esri_wkt(wkt: str) -> str:
    """The CRS as an ESRI `.prj` file has it (WKT 1, ESRI flavour)."""
    return _crs(wkt).to_wkt("WKT1_ESRI")


def cf_grid_mapping(wkt: str) -> dict:
    """Attributes of a CF grid-mapping variable: crs_wkt and the projection's parameters, and spatial_ref
    (WKT 1) for GDAL before 3."""
    crs = _crs(wkt)
    return {**crs.to_cf(), "spatial_ref": crs.to_wkt("WKT1_GDAL")}
