"""GeoTIFF survey grids (tifffile): ModelPixelScale + ModelTiepoint, PixelIsArea or PixelIsPoint, GDAL_NODATA.

The CRS is ProjectedCSTypeGeoKey's EPSG code. A user-defined CRS (32767) is read only where GDAL left
its ESRI WKT in a citation key; one given as projection GeoKeys is not read (the grid then has no CRS).
"""

from __future__ import annotations

from pathlib import Path

from services.sim.bathymetry import Georef, Grid, TerrainError, float_array, opened
from services.sim.bathymetry_crs import projected_crs_wkt

KIND = "GeoTIFF"
GEOGRAPHIC = 2  # GTModelTypeGeoKey of a latitude/longitude model
USER_DEFINED = 32767  # ProjectedCSTypeGeoKey of a CRS the GeoKeys spell out
ESRI_PE = "ESRI PE String = "  # how GDAL writes a user-defined CRS's WKT into a citation key


def _tiff(p: Path):
    import tifffile

    errors = (OSError, ValueError, IndexError, tifffile.TiffFileError)
    return opened(lambda: tifffile.TiffFile(p), errors, f"{KIND} {p}: not a readable TIFF")


def read_georef(p: Path) -> Georef:
    with _tiff(p) as tif:
        return _georef(tif, f"{KIND} {p}")


def read(p: Path) -> Grid:
    what = f"{KIND} {p}"
    with _tiff(p) as tif:
        georef = _georef(tif, what)
        page = tif.pages[0]
        nodata_tag = page.tags.get(42113)  # GDAL_NODATA, text
        values = float_array(page.asarray())
    if nodata_tag is not None:
        try:
            values[values == float(str(nodata_tag.value).strip("\x00 "))] = float("nan")
        except ValueError:
            raise TerrainError(f"{what}: GDAL_NODATA {nodata_tag.value!r} is not a number") from None
    return georef.with_values(values[::-1].copy())  # the file is north first


def _georef(tif, what: str) -> Georef:
    page = tif.pages[0]
    geo = tif.geotiff_metadata or {}
    if len(page.shape) != 2:
        raise TerrainError(f"{what}: needs one band of 2-D values, has shape {page.shape}")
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
    i_tie, j_tie, x_tie, y_tie = float(tie[0]), float(tie[1]), float(tie[3]), float(tie[4])
    point = int(geo.get("GTRasterTypeGeoKey", 1)) == 2  # PixelIsPoint: the tie is a pixel centre
    centre = 0.0 if point else 0.5
    rows, cols = page.shape
    x0 = x_tie + (centre - i_tie) * sx  # column 0's centre
    y_top = y_tie - (centre - j_tie) * sy  # row 0 (the north edge) centre; y falls with the row
    return Georef(x0, y_top - (rows - 1) * sy, sx, sy, (rows, cols), KIND, _crs_wkt(geo, what))


def _crs_wkt(geo: dict, what: str) -> str | None:
    code = geo.get("ProjectedCSTypeGeoKey")
    if code is None:
        return None
    if int(code) != USER_DEFINED:
        return projected_crs_wkt(int(code), f"{what} (ProjectedCSTypeGeoKey {int(code)})")
    for key in ("PCSCitationGeoKey", "GTCitationGeoKey"):
        text = str(geo.get(key, ""))
        if text.startswith(ESRI_PE):
            return projected_crs_wkt(text[len(ESRI_PE):], f"{what} ({key})")
    return None  # spelled out as projection GeoKeys: not read
