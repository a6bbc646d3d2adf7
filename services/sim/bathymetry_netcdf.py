"""NetCDF / GMT grids (`.nc`, `.grd`; MB-System's mbgrid writes these): 1-D `x`, `y` (either order), 2-D `z`.

The CRS is read from the CF grid-mapping variable that z's `grid_mapping` attribute names (else one called
`crs` or `spatial_ref`): its `crs_wkt` (CF), `spatial_ref` (GDAL), an EPSG code, or the CF projection
parameters. Latitude/longitude grids are refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.sim.bathymetry import Georef, Grid, TerrainError, float_dtype, opened
from services.sim.bathymetry_crs import epsg_from_text, projected_crs_wkt

KIND = "NetCDF grid"
EPSG_ATTRIBUTES = ("epsg_code", "EPSG_code", "epsg")  # e.g. "EPSG:32652" or 32652
GRID_MAPPING_NAMES = ("crs", "spatial_ref")  # where GDAL and others put it when z names none


def _dataset(p: Path):
    import netCDF4

    errors = (OSError, ValueError, KeyError, RuntimeError)  # RuntimeError: netCDF4's HDF5 errors
    return opened(lambda: netCDF4.Dataset(p), errors, f"{KIND} {p}: not a readable NetCDF")


def read_georef(p: Path) -> Georef:
    with _dataset(p) as ds:
        georef, _, _ = _layout(ds, f"{KIND} {p}")
    return georef


def read(p: Path) -> Grid:
    with _dataset(p) as ds:
        georef, z, (flip_x, flip_y) = _layout(ds, f"{KIND} {p}")
        stored = np.ma.asarray(z[:])
        values = np.ma.filled(stored.astype(float_dtype(stored.dtype)), np.nan)
    if flip_x:
        values = values[:, ::-1]
    if flip_y:
        values = values[::-1]
    return georef.with_values(np.ascontiguousarray(values))


def _layout(ds, what: str):
    """The georeferencing, the z variable, and whether x, y run backwards (east to west, north to south)."""
    names = {k.lower(): k for k in ds.variables}
    if "lon" in names or "longitude" in names:
        raise TerrainError(f"{what}: is in latitude/longitude; use terrain.source = \"gebco\" for it "
                           "or reproject it to metres")  # fmt: skip
    if not all(k in names for k in ("x", "y", "z")):
        raise TerrainError(f"{what}: needs x, y and z variables, has {sorted(ds.variables)}")
    x = np.asarray(ds.variables[names["x"]][:], dtype=float)
    y = np.asarray(ds.variables[names["y"]][:], dtype=float)
    z = ds.variables[names["z"]]
    if tuple(z.shape) != (y.size, x.size):
        raise TerrainError(f"{what}: z has shape {tuple(z.shape)}, (y, x) is ({y.size}, {x.size})")
    flip_x, flip_y = bool(x.size > 1 and x[0] > x[-1]), bool(y.size > 1 and y[0] > y[-1])
    x, y = (x[::-1] if flip_x else x), (y[::-1] if flip_y else y)
    dx, dy = (float(np.diff(a).mean()) if a.size > 1 else 0.0 for a in (x, y))
    for name, a, d in (("x", x, dx), ("y", y, dy)):
        if a.size > 1 and (d <= 0 or np.abs(np.diff(a) - d).max() > 1e-6 * d):
            raise TerrainError(f"{what}: {name} is not evenly spaced")
    georef = Georef(float(x[0]), float(y[0]), dx, dy, (y.size, x.size), KIND, _crs_wkt(ds, z, what))
    return georef, z, (flip_x, flip_y)


def _crs_wkt(ds, z, what: str) -> str | None:
    named = z.getncattr("grid_mapping") if "grid_mapping" in z.ncattrs() else None
    if named is not None and named not in ds.variables:
        raise TerrainError(f"{what}: z's grid_mapping {named!r} names no variable")
    name = named or next((n for n in GRID_MAPPING_NAMES if n in ds.variables), None)
    if name is None:
        return None
    var = ds.variables[name]
    attrs = {k: var.getncattr(k) for k in var.ncattrs()}
    where = f"{what} (grid mapping {name!r})"
    for key in ("crs_wkt", "spatial_ref"):
        if str(attrs.get(key, "")).strip():
            return projected_crs_wkt(str(attrs[key]), where)
    code = next((attrs[k] for k in EPSG_ATTRIBUTES if k in attrs), None)
    if code is not None:
        epsg = epsg_from_text(str(code))
        if epsg is None:
            raise TerrainError(f"{where}: EPSG code {str(code)!r} has no number")
        return projected_crs_wkt(epsg, where)
    if "grid_mapping_name" in attrs:
        return projected_crs_wkt(attrs, where)
    return None  # a variable named crs without CRS attributes
