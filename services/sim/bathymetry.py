"""Georeferenced bathymetry grids in metres, read at their true scale (terrain source "grid").

Four formats, chosen by the file's extension, one module each:
- GeoTIFF (`.tif`, `.tiff`; bathymetry_geotiff.py): ModelPixelScale + ModelTiepoint, PixelIsArea or
  PixelIsPoint, GDAL_NODATA, the CRS from the GeoKeys (an EPSG code); a projected (metric) model only.
- ESRI ASCII grid (`.asc`; bathymetry_ascii.py): `ncols nrows xllcorner|xllcenter yllcorner|yllcenter
  cellsize [NODATA_value]`, rows north first; the CRS from a `.prj` file beside it (WKT).
- NetCDF / GMT grid (`.nc`, `.grd`; bathymetry_netcdf.py; MB-System's mbgrid writes these): 1-D `x`, `y`
  and a 2-D `z`; the CRS from z's CF grid_mapping variable (crs_wkt, spatial_ref or an EPSG code).
- BAG, the Bathymetric Attributed Grid (`.bag`; bathymetry_bag.py): HDF5 `BAG_root/elevation` and its
  ISO 19115 XML metadata (node spacing, corner points, the CRS as WKT or an EPSG code).

Every reader returns a `Grid`: values[i, j] at y = y0 + i * dy (northing), x = x0 + j * dx
(easting), NaN where the file has no data, and the grid's CRS as WKT (None when the file has none).
Values are as stored (elevation or depth); the caller turns them into depth. `read_grid_georef`
reads only where the samples are and the CRS, not the values (cheap on a large grid). Every
problem is a `TerrainError` with one line naming the file.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager as ContextManager
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SUFFIXES = {".tif": "GeoTIFF", ".tiff": "GeoTIFF", ".asc": "ESRI ASCII grid", ".nc": "NetCDF grid",
            ".grd": "NetCDF grid", ".bag": "BAG"}  # fmt: skip
READERS = {"GeoTIFF": "services.sim.bathymetry_geotiff", "ESRI ASCII grid": "services.sim.bathymetry_ascii",
           "NetCDF grid": "services.sim.bathymetry_netcdf", "BAG": "services.sim.bathymetry_bag"}  # fmt: skip


class TerrainError(Exception):
    """A terrain source problem, rendered as one readable line."""


@contextmanager
def opened(open_file: Callable[[], ContextManager], errors: tuple[type[Exception], ...], what: str) -> Iterator:
    """open_file()'s context; errors (the file is not of its format, or damaged) become one TerrainError
    line, "<what> (<the library's message>)"."""
    try:
        with open_file() as f:
            yield f
    except errors as e:
        raise TerrainError(f"{what} ({e})") from None


@dataclass(frozen=True)
class Georef:
    """Where a grid's samples lie, and in which CRS: all of a grid but its values."""

    x0: float  # easting of the south-west sample (a sample point: the cell centre), m
    y0: float  # its northing, m
    dx: float  # column spacing, m (> 0)
    dy: float  # row spacing, m (> 0)
    shape: tuple[int, int]  # rows (south -> north), columns (west -> east)
    kind: str  # the format, for messages
    crs_wkt: str | None = None  # a projected CRS in metres; None: the file names none

    def with_values(self, values: np.ndarray) -> Grid:
        return Grid(values, self.x0, self.y0, self.dx, self.dy, self.kind, self.crs_wkt)


@dataclass(frozen=True)
class Grid:
    values: np.ndarray  # (rows south -> north, cols west -> east), as stored (float32 or float64); NaN = no data
    x0: float  # easting of values[0, 0] (a sample point: the cell centre), m
    y0: float  # northing of values[0, 0], m
    dx: float  # column spacing, m (> 0)
    dy: float  # row spacing, m (> 0)
    kind: str  # the format, for messages
    crs_wkt: str | None = None  # a projected CRS in metres (bathymetry_crs); None: the file names none

    @property
    def x_extent(self) -> tuple[float, float]:
        return self.x0, self.x0 + (self.values.shape[1] - 1) * self.dx

    @property
    def y_extent(self) -> tuple[float, float]:
        return self.y0, self.y0 + (self.values.shape[0] - 1) * self.dy


def float_dtype(dtype) -> type:
    """float32 grids stay float32 (a survey GeoTIFF can hold 10^9 cells); everything else becomes float64."""
    return np.float32 if np.dtype(dtype) == np.float32 else np.float64


def float_array(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=float_dtype(a.dtype))


def _reader(path: str | Path):
    p = Path(path)
    kind = SUFFIXES.get(p.suffix.lower())
    if kind is None:
        raise TerrainError(f"bathymetry grid {p}: unknown format {p.suffix!r} (use {', '.join(sorted(SUFFIXES))})")
    if not p.is_file():
        raise TerrainError(f"bathymetry grid {p} not found")
    return p, kind, importlib.import_module(READERS[kind])


def _check_shape(shape: tuple[int, ...], what: str) -> None:
    if min(shape) < 2:
        raise TerrainError(f"{what}: needs at least 2 x 2 cells, has {tuple(shape)}")


def read_grid(path: str | Path) -> Grid:
    p, kind, reader = _reader(path)
    grid = reader.read(p)
    _check_shape(grid.values.shape, f"{kind} {p}")
    if not (np.isfinite(grid.values).any()):
        raise TerrainError(f"{kind} {p}: has no data (every cell is no-data)")
    return grid


def read_grid_georef(path: str | Path) -> Georef:
    """The grid's placement and CRS without reading its values. Kept per file (path, mtime, size): loading a
    scenario, its overrides and the simulator's config each ask, and a BAG's header is an XML parse."""
    p, kind, reader = _reader(path)
    key = tuple(_file_version(f) for f in (p, p.with_suffix(".prj")))  # an ESRI grid's CRS is in its .prj
    georef = _GEOREFS.get(key)
    if georef is None:
        georef = reader.read_georef(p)
        _check_shape(georef.shape, f"{kind} {p}")
        _GEOREFS.clear()  # one grid per scenario: keep the last only
        _GEOREFS[key] = georef
    return georef


_GEOREFS: dict[tuple, Georef] = {}


def _file_version(path: Path) -> tuple | None:
    """(path, mtime, size), None for a missing file."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return str(path.resolve()), st.st_mtime_ns, st.st_size
