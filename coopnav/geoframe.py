"""The map frame's place on the Earth: map (north, east) <-> WGS84 (latitude, longitude).

Every conversion between the map and latitude/longitude (GNSS fixes, MAVLink positions, mission
waypoints) goes through one GeoFrame, built once per process from the scenario (`geo_frame`):

- TangentPlane: the flat-earth local tangent plane around `scenario.geodetic_origin` (the default),
  fine over a survey area of a few km on a synthetic seafloor.
- ProjectedPlane: the map is a projected CRS's plane (a survey grid's UTM zone, say) shifted so the map
  origin sits at grid coordinates (E0, N0): map (north, east) is grid (E0 + east, N0 + north), and "north"
  is grid north, with the projection's scale factor. pyproj is imported only here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

from coopnav.geometry import geodetic_to_ned, ned_to_geodetic, turn_yaw

WGS84 = "EPSG:4326"  # GNSS latitude/longitude


class OutsideFrame(ValueError):
    """A position the map's CRS cannot express (far outside its zone)."""


def map_point(frame, lat_deg: float, lon_deg: float) -> tuple[float, float] | None:
    """Map (north, east) of a latitude/longitude a ground station sent; None if it is not one (not finite, out of
    range) or the map's CRS cannot express it."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and abs(lat_deg) <= 90 and abs(lon_deg) <= 180):
        return None
    try:
        return frame.to_ned(lat_deg, lon_deg)
    except ValueError:  # OutsideFrame, or a transform that cannot
        return None


class GeoFrame(Protocol):
    def to_geodetic(self, north: float, east: float) -> tuple[float, float]:
        """(latitude, longitude) in degrees of a map position (m)."""
        ...

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Map (north, east) in metres of a WGS84 position."""
        ...

    def convergence_rad(self, north: float, east: float) -> float:
        """The true azimuth (rad, clockwise from true north) of the map's north axis at a map position:
        a heading in the map frame plus this is a true heading (MAVLink's yaw and hdg are true)."""
        ...


@dataclass(frozen=True)
class TangentPlane:
    origin: tuple[float, float]  # lat, lon (deg) of the map origin

    def to_geodetic(self, north: float, east: float) -> tuple[float, float]:
        return ned_to_geodetic(north, east, self.origin)

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        return geodetic_to_ned(lat_deg, lon_deg, self.origin)

    def convergence_rad(self, north: float, east: float) -> float:
        return 0.0  # the flat-earth plane's north lines are meridians (constant longitude)


@lru_cache(maxsize=16)
def _transformers(crs: str):
    """(to WGS84, from WGS84, the projection) of a projected CRS (WKT or "EPSG:n"), built once per process.
    pyproj is imported here, not at the top: the default (tangent plane) processes never load it."""
    import pyproj

    projected = pyproj.CRS.from_user_input(crs)
    # always_xy: (easting, northing) and (longitude, latitude), whatever the CRSs' axis order
    return (
        pyproj.Transformer.from_crs(projected, WGS84, always_xy=True),
        pyproj.Transformer.from_crs(WGS84, projected, always_xy=True),
        pyproj.Proj(projected),
    )


def to_lat_lon(crs: str, easting: float, northing: float) -> tuple[float, float]:
    """(latitude, longitude) of a point of a projected CRS; raises pyproj's ProjError where it has none."""
    lon, lat = _transformers(crs)[0].transform(easting, northing, errcheck=True)
    return float(lat), float(lon)


def from_lat_lon(crs: str, lat: float, lon: float) -> tuple[float, float]:
    """(easting, northing) in a projected CRS of a WGS84 position; raises pyproj's ProjError."""
    easting, northing = _transformers(crs)[1].transform(lon, lat, errcheck=True)
    return float(easting), float(northing)


class ProjectedPlane:
    def __init__(self, crs: str, origin_m: tuple[float, float]):
        from pyproj.exceptions import ProjError

        self.crs = crs  # WKT or "EPSG:n" of a projected CRS in metres
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))  # easting, northing of the map origin
        self._to_wgs84, self._from_wgs84, self._projection = _transformers(crs)
        self._proj_error = ProjError

    def to_geodetic(self, north: float, east: float) -> tuple[float, float]:
        e0, n0 = self.origin_m
        lon, lat = self._transform(self._to_wgs84, e0 + east, n0 + north, "map (north {1}, east {0})", east, north)
        return lat, lon

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        e0, n0 = self.origin_m
        easting, northing = self._transform(self._from_wgs84, lon_deg, lat_deg, "({1}, {0})", lon_deg, lat_deg)
        return northing - n0, easting - e0

    def convergence_rad(self, north: float, east: float) -> float:
        lat, lon = self.to_geodetic(north, east)
        # PROJ's meridian convergence is the true azimuth of grid north (checked against a geodesic in the tests)
        return math.radians(self._projection.get_factors(lon, lat).meridian_convergence)

    def _transform(self, transformer, x: float, y: float, what: str, *shown: float) -> tuple[float, float]:
        """`what`.format(*shown) names the position, formatted only on a failure (this runs per GNSS sample)."""
        try:
            u, v = transformer.transform(x, y, errcheck=True)
        except self._proj_error as e:
            raise OutsideFrame(f"{what.format(*shown)}: {e}") from None
        if not (math.isfinite(u) and math.isfinite(v)):
            raise OutsideFrame(f"{what.format(*shown)}: not in the map's CRS")
        return float(u), float(v)


def geo_frame(meta) -> GeoFrame:
    """The frame a scenario's [scenario] (coopnav.config.ScenarioMeta) describes: its map_crs plane when it
    has one (a survey grid's, derived in coopnav.config), else the tangent plane at its geodetic origin."""
    if meta.map_crs is None:
        return TangentPlane((float(meta.geodetic_origin[0]), float(meta.geodetic_origin[1])))
    return ProjectedPlane(meta.map_crs, tuple(meta.map_crs_origin_m))


class TrueNorth:
    """AHRS orientations are referenced to true north (AhrsSample v2), the map's axes to its own north: grid
    north on a projected map, the meridian convergence away (0.3-1.5 deg inside a UTM zone); on the tangent
    plane they are the same and nothing is turned. One per vehicle: the convergence is kept while the
    vehicle stays within REUSE_M of where it was computed (it changes ~1e-7 rad per metre east)."""

    REUSE_M = 10.0

    def __init__(self, geo: GeoFrame):
        self.geo = geo
        self.flat = isinstance(geo, TangentPlane)
        self._at: tuple[float, float] | None = None
        self._gamma = 0.0

    def convergence(self, north: float, east: float) -> float:
        """The true azimuth of map north at (north, east), rad (GeoFrame.convergence_rad, cached)."""
        if self.flat:
            return 0.0
        if self._at is None or math.hypot(north - self._at[0], east - self._at[1]) > self.REUSE_M:
            self._gamma, self._at = self.geo.convergence_rad(north, east), (north, east)
        return self._gamma

    def map_from_true(self, q, north: float, east: float):
        """A true-north-referenced attitude quaternion (w, x, y, z) in the map's axes."""
        return q if self.flat else turn_yaw(q, -self.convergence(north, east))

    def ahrs_in_map(self, q, version: int, north: float, east: float):
        """An AhrsSample's orientation (its header version) in the map's axes: v2 headings are true; a v1 sample
        (an older recording) is map-referenced already."""
        return q if version == 1 else self.map_from_true(q, north, east)
