"""Georeferenced bathymetry grids in metres, read at their true scale (terrain source "grid").

Three formats, chosen by the file's extension:
- GeoTIFF (`.tif`, `.tiff`): ModelPixelScale + ModelTiepoint, PixelIsArea or PixelIsPoint,
  GDAL_NODATA; a projected (metric) model only.
- ESRI ASCII grid (`.asc`): `ncols nrows xllcorner|xllcenter yllcorner|yllcenter cellsize
  [NODATA_value]`, rows north first.
- NetCDF / GMT grid (`.nc`, `.grd`; MB-System's mbgrid writes these): 1-D `x`, `y` and a 2-D `z`.

Every reader returns a `Grid`: values[i, j] at y = y0 + i * dy (northing), x = x0 + j * dx
(easting), NaN where the file has no data. Values are as stored (elevation or depth); the
caller turns them into depth. Every problem is a `TerrainError` with one line naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

SUFFIXES = {".tif": "GeoTIFF", ".tiff": "GeoTIFF", ".asc": "ESRI ASCII grid", ".nc": "NetCDF grid", ".grd": "NetCDF grid"}
ASCII_HEADER = {"ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize", "nodata_value"}
GEOGRAPHIC = 2  # GTModelTypeGeoKey of a latitude/longitude model


class TerrainError(Exception):
    """A terrain source problem, rendered as one readable line."""


@dataclass(frozen=True)
class Grid:
    values: np.ndarray  # (rows south -> north, cols west -> east), as stored (float32 or float64); NaN = no data
    x0: float  # easting of values[0, 0] (a sample point: the cell centre), m
    y0: float  # northing of values[0, 0], m
    dx: float  # column spacing, m (> 0)
    dy: float  # row spacing, m (> 0)
    kind: str  # the format, for messages

    @property
    def x_extent(self) -> tuple[float, float]:
        return self.x0, self.x0 + (self.values.shape[1] - 1) * self.dx

    @property
    def y_extent(self) -> tuple[float, float]:
        return self.y0, self.y0 + (self.values.shape[0] - 1) * self.dy


def _float_dtype(dtype) -> type:
    """float32 grids stay float32 (a survey GeoTIFF can hold 10^9 cells); everything else becomes float64."""
    return np.float32 if np.dtype(dtype) == np.float32 else np.float64


def _float_array(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=_float_dtype(a.dtype))


def read_grid(path: str | Path) -> Grid:
    p = Path(path)
    kind = SUFFIXES.get(p.suffix.lower())
    if kind is None:
        raise TerrainError(f"bathymetry grid {p}: unknown format {p.suffix!r} (use {', '.join(sorted(SUFFIXES))})")
    if not p.is_file():
        raise TerrainError(f"bathymetry grid {p} not found")
    reader = {"GeoTIFF": _read_geotiff, "ESRI ASCII grid": _read_ascii, "NetCDF grid": _read_netcdf}[kind]
    grid = reader(p)
    if min(grid.values.shape) < 2:
        raise TerrainError(f"{kind} {p}: needs at least 2 x 2 cells, has {grid.values.shape}")
    if not (np.isfinite(grid.values).any()):
        raise TerrainError(f"{kind} {p}: has no data (every cell is no-data)")
    return grid


def _read_ascii(p: Path) -> Grid:
    what = f"ESRI ASCII grid {p}"
    header: dict[str, float] = {}
    try:
        with p.open() as f:
            lines = f.readlines()
    except (OSError, UnicodeDecodeError) as e:
        raise TerrainError(f"{what}: not readable ({e})") from None
    body = 0  # the first data line
    while body < len(lines) and lines[body].split()[:1] and lines[body].split()[0].lower() in ASCII_HEADER:
        parts = lines[body].split()
        try:
            header[parts[0].lower()] = float(parts[1])
        except (IndexError, ValueError):
            raise TerrainError(f"{what}: header line {body + 1} {lines[body].strip()!r} has no number") from None
        body += 1
    missing = [k for k in ("ncols", "nrows", "cellsize") if k not in header]
    if "xllcorner" not in header and "xllcenter" not in header:
        missing.append("xllcorner")
    if "yllcorner" not in header and "yllcenter" not in header:
        missing.append("yllcorner")
    if missing:
        raise TerrainError(f"{what}: header lacks {', '.join(missing)}")
    ncols, nrows, cell = int(header["ncols"]), int(header["nrows"]), header["cellsize"]
    if cell <= 0:
        raise TerrainError(f"{what}: cellsize {cell:g} must be > 0")
    try:
        data = np.array(" ".join(lines[body:]).split(), dtype=float)
    except ValueError as e:
        raise TerrainError(f"{what}: data is not numbers ({e})") from None
    if data.size != ncols * nrows:
        raise TerrainError(f"{what}: {data.size} values for ncols {ncols} x nrows {nrows} = {ncols * nrows}")
    values = data.reshape(nrows, ncols)[::-1].copy()  # the file is north first
    if "nodata_value" in header:
        values[values == header["nodata_value"]] = np.nan
    half = 0.5 * cell
    x0 = header["xllcenter"] if "xllcenter" in header else header["xllcorner"] + half
    y0 = header["yllcenter"] if "yllcenter" in header else header["yllcorner"] + half
    return Grid(values, x0, y0, cell, cell, "ESRI ASCII grid")


def _read_geotiff(p: Path) -> Grid:
    import tifffile

    what = f"GeoTIFF {p}"
    try:
        with tifffile.TiffFile(p) as tif:
            page = tif.pages[0]
            geo = tif.geotiff_metadata or {}
            nodata_tag = page.tags.get(42113)  # GDAL_NODATA, text
            values = _float_array(page.asarray())
    except (OSError, ValueError, tifffile.TiffFileError) as e:
        raise TerrainError(f"{what}: not a readable TIFF ({e})") from None
    if values.ndim != 2:
        raise TerrainError(f"{what}: needs one band of 2-D values, has shape {values.shape}")
    if int(geo.get("GTModelTypeGeoKey", 1)) == GEOGRAPHIC:
        raise TerrainError(f"{what}: is in latitude/longitude; reproject it to a metric CRS "
                           "(e.g. gdalwarp -t_srs EPSG:326NN for UTM zone NN)")  # fmt: skip
    scale, tie = geo.get("ModelPixelScale"), geo.get("ModelTiepoint")
    if scale is None or tie is None or len(tie) < 6:
        raise TerrainError(f"{what}: not georeferenced (needs ModelPixelScale and ModelTiepoint; "
                           "a rotated ModelTransformation is not supported)")  # fmt: skip
    sx, sy = float(scale[0]), float(scale[1])
    if sx <= 0 or sy <= 0:
        raise TerrainError(f"{what}: pixel scale ({sx:g}, {sy:g}) must be > 0")
    if nodata_tag is not None:
        try:
            values[values == float(str(nodata_tag.value).strip("\x00 "))] = np.nan
        except ValueError:
            raise TerrainError(f"{what}: GDAL_NODATA {nodata_tag.value!r} is not a number") from None
    i_tie, j_tie, x_tie, y_tie = float(tie[0]), float(tie[1]), float(tie[3]), float(tie[4])
    point = int(geo.get("GTRasterTypeGeoKey", 1)) == 2  # PixelIsPoint: the tie is a pixel centre
    centre = 0.0 if point else 0.5
    rows = values.shape[0]
    x0 = x_tie + (centre - i_tie) * sx  # column 0's centre
    y_top = y_tie - (centre - j_tie) * sy  # row 0 (the north edge) centre; y falls with the row
    return Grid(values[::-1].copy(), x0, y_top - (rows - 1) * sy, sx, sy, "GeoTIFF")


def _read_netcdf(p: Path) -> Grid:
    import netCDF4

    what = f"NetCDF grid {p}"
    try:
        with netCDF4.Dataset(p) as ds:
            names = {k.lower(): k for k in ds.variables}
            if "lon" in names or "longitude" in names:
                raise TerrainError(f"{what}: is in latitude/longitude; use terrain.source = \"gebco\" for it "
                                   "or reproject it to metres")  # fmt: skip
            if not all(k in names for k in ("x", "y", "z")):
                raise TerrainError(f"{what}: needs x, y and z variables, has {sorted(ds.variables)}")
            x = np.asarray(ds.variables[names["x"]][:], dtype=float)
            y = np.asarray(ds.variables[names["y"]][:], dtype=float)
            z = np.ma.asarray(ds.variables[names["z"]][:])
            values = np.ma.filled(z.astype(_float_dtype(z.dtype)), np.nan)
    except TerrainError:
        raise
    except (OSError, ValueError, KeyError) as e:
        raise TerrainError(f"{what}: not a readable NetCDF ({e})") from None
    if values.shape != (y.size, x.size):
        raise TerrainError(f"{what}: z has shape {values.shape}, (y, x) is ({y.size}, {x.size})")
    if x.size > 1 and x[0] > x[-1]:
        x, values = x[::-1], values[:, ::-1]
    if y.size > 1 and y[0] > y[-1]:
        y, values = y[::-1], values[::-1]
    dx, dy = (float(np.diff(a).mean()) if a.size > 1 else 0.0 for a in (x, y))
    for name, a, d in (("x", x, dx), ("y", y, dy)):
        if a.size > 1 and (d <= 0 or np.abs(np.diff(a) - d).max() > 1e-6 * d):
            raise TerrainError(f"{what}: {name} is not evenly spaced")
    return Grid(np.ascontiguousarray(values), float(x[0]), float(y[0]), dx, dy, "NetCDF grid")
