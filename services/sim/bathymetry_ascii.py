"""ESRI ASCII grids: `ncols nrows xllcorner|xllcenter yllcorner|yllcenter cellsize [NODATA_value]`, then the
rows, north first. The CRS is the WKT in the `.prj` file of the same name beside it (as ArcGIS and GDAL
write it).
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

import numpy as np

from services.sim.bathymetry import Georef, Grid, TerrainError
from services.sim.bathymetry_crs import projected_crs_wkt

KIND = "ESRI ASCII grid"
HEADER = {"ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize", "nodata_value"}


def read_georef(p: Path) -> Georef:
    with _open(p) as f:
        header, _ = _header(f, f"{KIND} {p}")
    return _georef(header, p)


def read(p: Path) -> Grid:
    what = f"{KIND} {p}"
    with _open(p) as f:
        header, first_row = _header(f, what)
        georef = _georef(header, p)
        try:
            data = np.array(f"{first_row} {f.read()}".split(), dtype=float)
        except (OSError, UnicodeDecodeError) as e:
            raise TerrainError(f"{what}: not readable ({e})") from None
        except ValueError as e:
            raise TerrainError(f"{what}: data is not numbers ({e})") from None
    rows, cols = georef.shape
    if data.size != rows * cols:
        raise TerrainError(f"{what}: {data.size} values for ncols {cols} x nrows {rows} = {rows * cols}")
    values = data.reshape(rows, cols)[::-1].copy()  # the file is north first
    if "nodata_value" in header:
        values[values == header["nodata_value"]] = np.nan
    return georef.with_values(values)


def _open(p: Path) -> TextIO:
    try:
        return p.open()
    except OSError as e:
        raise TerrainError(f"{KIND} {p}: not readable ({e})") from None


def _header(f: TextIO, what: str) -> tuple[dict[str, float], str]:
    """The header's numbers by (lower-case) key, and the first data line."""
    header: dict[str, float] = {}
    try:
        for number, line in enumerate(f, 1):
            parts = line.split()
            if not parts or parts[0].lower() not in HEADER:
                return header, line
            try:
                header[parts[0].lower()] = float(parts[1])
            except (IndexError, ValueError):
                raise TerrainError(f"{what}: header line {number} {line.strip()!r} has no number") from None
    except UnicodeDecodeError as e:
        raise TerrainError(f"{what}: not readable ({e})") from None
    return header, ""


def _georef(header: dict[str, float], p: Path) -> Georef:
    what = f"{KIND} {p}"
    missing = [k for k in ("ncols", "nrows", "cellsize") if k not in header]
    if "xllcorner" not in header and "xllcenter" not in header:
        missing.append("xllcorner")
    if "yllcorner" not in header and "yllcenter" not in header:
        missing.append("yllcorner")
    if missing:
        raise TerrainError(f"{what}: header lacks {', '.join(missing)}")
    cols, rows, cell = int(header["ncols"]), int(header["nrows"]), header["cellsize"]
    if cell <= 0:
        raise TerrainError(f"{what}: cellsize {cell:g} must be > 0")
    half = 0.5 * cell
    x0 = header["xllcenter"] if "xllcenter" in header else header["xllcorner"] + half
    y0 = header["yllcenter"] if "yllcenter" in header else header["yllcorner"] + half
    return Georef(x0, y0, cell, cell, (rows, cols), KIND, _prj_crs_wkt(p))


def _prj_crs_wkt(p: Path) -> str | None:
    prj = next((c for c in (p.with_suffix(".prj"), p.with_suffix(".PRJ")) if c.is_file()), None)
    if prj is None:
        return None
    try:
        text = prj.read_text().strip()
    except (OSError, UnicodeDecodeError) as e:
        raise TerrainError(f"{KIND} {p}: its {prj.name} is not readable ({e})") from None
    return projected_crs_wkt(text, f"{KIND} {p} ({prj.name})")
