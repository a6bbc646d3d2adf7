"""Write a `Grid` as GeoTIFF, ESRI ASCII grid or NetCDF/GMT grid (formats `bathymetry.read_grid` reads).

`coopnav terrain export` uses it to hand the simulator's seafloor to GIS tools (QGIS, GDAL, GMT),
and to start your own grid from. A grid with a CRS (`Grid.crs_wkt`) is written with it, as each format's
readers look for it: GeoTIFF ProjectedCSTypeGeoKey (an EPSG code), a `.prj` beside an ESRI ASCII grid,
a CF grid-mapping variable `crs` in NetCDF. Without one the coordinates are just metres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.sim.bathymetry import SUFFIXES, Grid, TerrainError
from services.sim.bathymetry_crs import cf_grid_mapping, epsg_code, esri_wkt

NODATA = -99999.0
WRITERS = ("GeoTIFF", "ESRI ASCII grid", "NetCDF grid")


def write_grid(path: str | Path, grid: Grid) -> Path:
    p = Path(path)
    kind = SUFFIXES.get(p.suffix.lower())
    if kind not in WRITERS:
        writable = sorted(s for s, k in SUFFIXES.items() if k in WRITERS)
        raise TerrainError(f"{p}: cannot write grid format {p.suffix!r} (use {', '.join(writable)})")
    p.parent.mkdir(parents=True, exist_ok=True)
    {"GeoTIFF": _write_geotiff, "ESRI ASCII grid": _write_ascii, "NetCDF grid": _write_netcdf}[kind](p, grid)
    return p


def _write_ascii(p: Path, g: Grid) -> None:
    if abs(g.dx - g.dy) > 1e-9 * g.dx:
        raise TerrainError(f"{p}: an ESRI ASCII grid needs square cells, this grid has {g.dx:g} x {g.dy:g} m")
    rows, cols = g.values.shape
    values = np.where(np.isfinite(g.values), g.values, NODATA)[::-1]  # north first
    with p.open("w") as f:
        f.write(f"ncols {cols}\nnrows {rows}\nxllcenter {float(g.x0)!r}\nyllcenter {float(g.y0)!r}\n"
                f"cellsize {float(g.dx)!r}\n"
                f"NODATA_value {NODATA:g}\n")  # fmt: skip
        np.savetxt(f, values, fmt="%.4f")
    prj = p.with_suffix(".prj")
    if g.crs_wkt is not None:
        prj.write_text(esri_wkt(g.crs_wkt))
    else:
        prj.unlink(missing_ok=True)  # it described the grid this file replaces


def _write_geotiff(p: Path, g: Grid) -> None:
    import tifffile

    rows = g.values.shape[0]
    top = g.y0 + (rows - 1) * g.dy  # the north row's centre
    # GeoKeyDirectory: version 1.1.0, then keys: GTModelType projected, GTRasterType PixelIsPoint
    # [, ProjectedCSType EPSG code].
    keys = [(1024, 1), (1025, 2)]
    if g.crs_wkt is not None:
        code = epsg_code(g.crs_wkt)
        if code is None:
            raise TerrainError(f"{p}: a GeoTIFF is written with an EPSG code; this grid's CRS has none "
                               "(write .asc or .nc, which carry any CRS)")  # fmt: skip
        keys.append((3072, code))
    geokeys = (1, 1, 0, len(keys), *(v for key, value in keys for v in (key, 0, 1, value)))
    tifffile.imwrite(
        p,
        np.where(np.isfinite(g.values), g.values, NODATA)[::-1].astype(np.float32),
        extratags=[
            (33550, "d", 3, (g.dx, g.dy, 0.0), False),  # ModelPixelScale
            (33922, "d", 6, (0.0, 0.0, 0.0, g.x0, top, 0.0), False),  # ModelTiepoint: pixel (0, 0) centre
            (34735, "H", len(geokeys), geokeys, False),
            (42113, "s", 0, f"{NODATA:g}", False),  # GDAL_NODATA
        ],
    )


def _write_netcdf(p: Path, g: Grid) -> None:
    import netCDF4

    rows, cols = g.values.shape
    with netCDF4.Dataset(p, "w") as ds:
        ds.createDimension("x", cols)
        ds.createDimension("y", rows)
        x = ds.createVariable("x", "f8", ("x",))
        y = ds.createVariable("y", "f8", ("y",))
        x[:], y[:] = g.x0 + g.dx * np.arange(cols), g.y0 + g.dy * np.arange(rows)
        x.units = y.units = "m"
        z = ds.createVariable("z", "f4", ("y", "x"), fill_value=np.float32(np.nan))
        z[:] = g.values.astype(np.float32)
        ds.Conventions = "COARDS"  # what GMT's grdinfo reads
        if g.crs_wkt is not None:
            crs = ds.createVariable("crs", "i4")
            crs.setncatts(cf_grid_mapping(g.crs_wkt))
            z.grid_mapping = "crs"
