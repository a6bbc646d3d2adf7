"""A small BAG written by hand with h5py, laid out as the ONS Format Specification has it (not with the code
under test): BAG_root with a "Bag Version" attribute, metadata (ISO 19139 XML as 1-D characters), elevation
and uncertainty (float32, south row first), and an empty tracking_list."""

from __future__ import annotations

import h5py
import numpy as np

UTM52N_WKT = (
    'PROJCS["WGS 84 / UTM zone 52N",GEOGCS["WGS 84",DATUM["WGS_1984",'
    'SPHEROID["WGS 84",6378137,298.257223563]],'
    'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],'
    'PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",129],PARAMETER["scale_factor",0.9996],'
    'PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1]]'
)
MLLW_WKT = 'VERT_CS["MLLW",VERT_DATUM["Mean Lower Low Water",2005]]'


def _reference_system(code: str, space: str) -> str:
    return ("<gmd:referenceSystemInfo><gmd:MD_ReferenceSystem><gmd:referenceSystemIdentifier>"
            "<gmd:RS_Identifier>"
            f"<gmd:code><gco:CharacterString>{code}</gco:CharacterString></gmd:code>"
            f"<gmd:codeSpace><gco:CharacterString>{space}</gco:CharacterString></gmd:codeSpace>"
            f"</gmd:RS_Identifier></gmd:referenceSystemIdentifier></gmd:MD_ReferenceSystem>"
            f"</gmd:referenceSystemInfo>")  # fmt: skip


def _dimension(name: str, size: int, resolution: float) -> str:
    return ('<gmd:axisDimensionProperties><gmd:MD_Dimension><gmd:dimensionName>'
            '<gmd:MD_DimensionNameTypeCode codeList="http://www.isotc211.org/2005/resources/Codelist/'
            'gmxCodelists.xml#MD_DimensionNameTypeCode" '
            f'codeListValue="{name}">{name}</gmd:MD_DimensionNameTypeCode></gmd:dimensionName>'
            f'<gmd:dimensionSize><gco:Integer>{size}</gco:Integer></gmd:dimensionSize>'
            f'<gmd:resolution><gco:Measure uom="Metres">{resolution!r}</gco:Measure></gmd:resolution>'
            f'</gmd:MD_Dimension></gmd:axisDimensionProperties>')  # fmt: skip


def metadata_xml(rows: int, cols: int, sw: tuple[float, float], ne: tuple[float, float], cell: float,
                 reference_systems: list[tuple[str, str]]) -> str:  # fmt: skip
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<gmi:MI_Metadata xmlns:gmi="http://www.isotc211.org/2005/gmi" '
        'xmlns:gmd="http://www.isotc211.org/2005/gmd" '
        'xmlns:gco="http://www.isotc211.org/2005/gco" xmlns:gml="http://www.opengis.net/gml/3.2" '
        'xmlns:bag="http://www.opennavsurf.org/schema/bag">'
        "<gmd:spatialRepresentationInfo><gmd:MD_Georectified>"
        "<gmd:numberOfDimensions><gco:Integer>2</gco:Integer></gmd:numberOfDimensions>"
        f"{_dimension('row', rows, cell)}{_dimension('column', cols, cell)}"
        '<gmd:cellGeometry><gmd:MD_CellGeometryCode codeListValue="point">point</gmd:MD_CellGeometryCode>'
        "</gmd:cellGeometry>"
        '<gmd:cornerPoints><gml:Point gml:id="id1"><gml:coordinates decimal="." cs="," ts=" ">'
        f"{sw[0]!r},{sw[1]!r} {ne[0]!r},{ne[1]!r}</gml:coordinates></gml:Point></gmd:cornerPoints>"
        "<gmd:pointInPixel><gmd:MD_PixelOrientationCode>center</gmd:MD_PixelOrientationCode>"
        "</gmd:pointInPixel>"
        "</gmd:MD_Georectified></gmd:spatialRepresentationInfo>"
        + "".join(_reference_system(code, space) for code, space in reference_systems)
        + "</gmi:MI_Metadata>"
    )


def write_bag(path, elevation_south_first: np.ndarray, sw: tuple[float, float], cell: float,
              reference_systems: list[tuple[str, str]] | None = None,
              ne: tuple[float, float] | None = None):  # fmt: skip
    """elevation[i, j] at northing sw[1] + i * cell, easting sw[0] + j * cell (nodes); NaN is written as 1e6.

    reference_systems: (code, codeSpace) in order; default the UTM 52N WKT and an MLLW vertical datum.
    ne: the north-east corner point (default: the last node)."""
    rows, cols = elevation_south_first.shape
    ne = ne or (sw[0] + (cols - 1) * cell, sw[1] + (rows - 1) * cell)
    systems = reference_systems if reference_systems is not None else [(UTM52N_WKT, "WKT"), (MLLW_WKT, "WKT")]
    xml = metadata_xml(rows, cols, sw, ne, cell, systems)
    with h5py.File(path, "w") as f:
        root = f.create_group("BAG_root")
        root.attrs["Bag Version"] = np.bytes_("2.0.1")
        root.create_dataset("metadata", data=np.frombuffer(xml.encode(), dtype="S1"), maxshape=(None,))
        known = np.isfinite(elevation_south_first)
        elevation = np.where(known, elevation_south_first, 1.0e6).astype(np.float32)
        root.create_dataset("elevation", data=elevation)
        root.create_dataset("uncertainty", data=np.full(elevation.shape, 0.5, dtype=np.float32))
        tracking = np.dtype([("row", "<u4"), ("col", "<u4"), ("depth", "<f4"), ("uncertainty", "<f4"),
                             ("track_code", "u1"), ("list_series", "<u2")])  # fmt: skip
        root.create_dataset("tracking_list", shape=(0,), maxshape=(None,), dtype=tracking)
    return path
