"""BAG, the Bathymetric Attributed Grid (ONS Format Specification; HDF5, read with h5py).

What is read (the single-resolution grid; a variable-resolution BAG's refinements are not):
- `BAG_root/elevation`: float32 nodes, row-major from the south-west node, west to east, south to north;
  elevation positive up; 1e6 marks no data.
- `BAG_root/metadata`: ISO 19115 / 19139 XML. In `spatialRepresentationInfo/MD_Georectified`: each axis's
  `dimensionSize` and `resolution` (the row axis spaces northings, the column axis eastings), and
  `cornerPoints`, "x,y x,y" of the south-west and north-east nodes. The georeferencing is node based:
  a node is a sample point, so the south-west corner point is the first sample, not a cell's edge.
  In `referenceSystemInfo`: the horizontal CRS as WKT (codeSpace "WKT") or an EPSG code (codeSpace
  "EPSG"); a vertical datum given beside it is skipped.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from services.sim.bathymetry import Georef, Grid, TerrainError, float_array, opened
from services.sim.bathymetry_crs import epsg_from_text, is_vertical_crs, projected_crs_wkt

KIND = "BAG"
NODATA = 1.0e6  # the spec's unknown elevation
SPAN_TOL_CELLS = 1e-2  # corner points vs dimensionSize x resolution
VERTICAL_WKT = ("VERT_CS", "VERTCS", "VERTCRS", "VDATUM")  # WKT 1 and 2 of a vertical datum


def _bag(p: Path):
    import h5py

    return opened(lambda: h5py.File(p, "r"), (OSError, KeyError, ValueError), f"{KIND} {p}: not a readable BAG")


def read_georef(p: Path) -> Georef:
    with _bag(p) as f:
        return _georef(f, f"{KIND} {p}")


def read(p: Path) -> Grid:
    with _bag(p) as f:
        georef = _georef(f, f"{KIND} {p}")
        values = float_array(f["BAG_root/elevation"][()])
    values[values == NODATA] = np.nan
    return georef.with_values(values)  # already south first


def _georef(f, what: str) -> Georef:
    for name in ("BAG_root/elevation", "BAG_root/metadata"):
        if name not in f:
            raise TerrainError(f"{what}: not a BAG (no {name})")
    elevation = f["BAG_root/elevation"]
    if elevation.ndim != 2:
        raise TerrainError(f"{what}: BAG_root/elevation has shape {elevation.shape}, not 2-D")
    rows, cols = elevation.shape
    try:
        root = ET.fromstring(_metadata_text(f["BAG_root/metadata"]))
    except ET.ParseError as e:
        raise TerrainError(f"{what}: BAG_root/metadata is not XML ({e})") from None
    geo = next(_descendants(root, "MD_Georectified"), None)
    if geo is None:
        raise TerrainError(f"{what}: the metadata has no spatialRepresentationInfo/MD_Georectified")
    sizes, resolutions = _axes(geo, what)
    for axis, n in (("row", rows), ("column", cols)):
        if axis in sizes and sizes[axis] != n:
            raise TerrainError(f"{what}: the metadata's {axis} dimensionSize {sizes[axis]} is not "
                               f"elevation's {n}")  # fmt: skip
    llx, lly, urx, ury = _corner_points(geo, what)
    dx = resolutions.get("column") or (urx - llx) / (cols - 1)
    dy = resolutions.get("row") or (ury - lly) / (rows - 1)
    if dx <= 0 or dy <= 0:
        raise TerrainError(f"{what}: node spacing ({dx:g}, {dy:g}) must be > 0")
    spans = ((urx - llx) / dx, (ury - lly) / dy)
    # Node-based: the corners are (cols - 1, rows - 1) spacings apart. Some producers write them one
    # spacing further; GDAL reads those from the south-west corner too, and so does this.
    if not any(abs(spans[0] - (cols - k)) < SPAN_TOL_CELLS and abs(spans[1] - (rows - k)) < SPAN_TOL_CELLS
               for k in (1, 0)):  # fmt: skip
        raise TerrainError(f"{what}: cornerPoints span {urx - llx:g} x {ury - lly:g} m, not "
                           f"{cols - 1} x {rows - 1} nodes of {dx:g} x {dy:g} m")  # fmt: skip
    return Georef(llx, lly, dx, dy, (rows, cols), KIND, _crs_wkt(root, what))


def _metadata_text(ds) -> str:
    """The XML: the BAG library stores it as a 1-D array of single characters; a string is taken too."""
    raw = ds[()]
    if isinstance(raw, np.ndarray):
        raw = raw.tobytes() if raw.dtype.kind == "S" else "".join(str(v) for v in raw.ravel())
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", errors="replace")
    return str(raw).rstrip("\x00").strip()


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _descendants(el: ET.Element, name: str) -> Iterator[ET.Element]:
    return (e for e in el.iter() if _local(e.tag) == name)


def _child(el: ET.Element | None, *names: str) -> ET.Element | None:
    """Down through direct children by local name (namespaces vary between producers)."""
    for name in names:
        if el is None:
            return None
        el = next((c for c in el if _local(c.tag) == name), None)
    return el


def _text(el: ET.Element | None) -> str:
    return "".join(el.itertext()).strip() if el is not None else ""


def _axes(geo: ET.Element, what: str) -> tuple[dict[str, int], dict[str, float]]:
    """dimensionSize and resolution by axis name ("row", "column")."""
    sizes: dict[str, int] = {}
    resolutions: dict[str, float] = {}
    for prop in (c for c in geo if _local(c.tag) == "axisDimensionProperties"):
        dim = _child(prop, "MD_Dimension")
        if dim is None:
            continue
        name_el = _child(dim, "dimensionName")
        code = _child(name_el, "MD_DimensionNameTypeCode")  # BAG >= 1.5; before, the name is the text
        name = (code.get("codeListValue") or _text(code)) if code is not None else _text(name_el)
        size, measure = _text(_child(dim, "dimensionSize")), next(_descendants(dim, "Measure"), None)
        value = _child(measure, "value") if measure is not None else None  # BAG < 1.5: Measure/value
        value = measure if value is None else value
        try:
            if size:
                sizes[name.lower()] = int(float(size))
            if value is not None and _text(value):
                resolutions[name.lower()] = float(_text(value))
        except ValueError:
            raise TerrainError(f"{what}: the metadata's {name} axis has size {size!r}, resolution "
                               f"{_text(value)!r}: not numbers") from None  # fmt: skip
        if measure is not None and "deg" in (measure.get("uom") or "").lower():
            raise TerrainError(f"{what}: is in latitude/longitude (resolution in {measure.get('uom')}); "
                               "reproject it to a metric CRS")  # fmt: skip
    return sizes, resolutions


def _corner_points(geo: ET.Element, what: str) -> tuple[float, float, float, float]:
    corners = _child(geo, "cornerPoints")
    coords = next(_descendants(corners, "coordinates"), None) if corners is not None else None
    if coords is None:
        raise TerrainError(f"{what}: the metadata has no cornerPoints coordinates")
    text = _text(coords)
    for attr, default in (("cs", ","), ("ts", " ")):  # gml:coordinates' separators
        text = text.replace(coords.get(attr, default), " ")
    if coords.get("decimal", ".") != ".":
        text = text.replace(coords.get("decimal"), ".")
    try:
        numbers = [float(t) for t in text.split()]
    except ValueError:
        numbers = []
    if len(numbers) != 4:
        raise TerrainError(f"{what}: cornerPoints {_text(coords)!r} are not two x,y points")
    return numbers[0], numbers[1], numbers[2], numbers[3]


def _crs_wkt(root: ET.Element, what: str) -> str | None:
    """The first horizontal CRS among referenceSystemInfo (the spec's first; a vertical one follows)."""
    for info in _descendants(root, "referenceSystemInfo"):
        ident = _child(info, "MD_ReferenceSystem", "referenceSystemIdentifier", "RS_Identifier")
        code, space = _text(_child(ident, "code")), _text(_child(ident, "codeSpace")).upper()
        if not code:
            continue  # e.g. the legacy (BAG < 1.5) MD_CRS description: not read
        epsg = None if space == "WKT" else epsg_from_text(code)
        if space == "EPSG" and epsg is None:
            raise TerrainError(f"{what}: referenceSystemInfo EPSG code {code!r} has no number")
        crs_input: int | str = code if epsg is None else epsg  # no code: WKT
        vertical_wkt = isinstance(crs_input, str) and crs_input.upper().startswith(VERTICAL_WKT)
        if vertical_wkt or is_vertical_crs(crs_input):
            continue
        return projected_crs_wkt(crs_input, f"{what} (referenceSystemInfo)")
    return None
