"""The map frame's place on the Earth (coopnav.geoframe): the flat-earth tangent plane is the old conversion
bit for bit, and a survey grid's projected plane is pyproj's transform of the grid coordinates, km away."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pyproj
import pytest

from coopnav import telemetry
from coopnav.geoframe import OutsideFrame, ProjectedPlane, TangentPlane, geo_frame
from coopnav.geometry import geodetic_to_ned, ned_to_geodetic
from coopnav.mavlink import MavlinkCodec
from coopnav.telemetry import VehicleState
from services.sim.bathymetry_crs import distance_m
from tests.conftest import ROOT
from tests.support.bag_file import UTM52N_WKT
from tests.test_sim_grid_crs import E_CM, N_37_5, utm_northing_on_the_central_meridian

# a map origin 37 km east of UTM 52N's central meridian (129 E) at 37.5 N; offsets up to 5 km from it
E0, N0 = E_CM + 37_000.0, N_37_5
OFFSETS = [(n, e) for n in (-5000.0, -800.0, 0.0, 1234.5, 5000.0) for e in (-5000.0, 0.0, 800.0, 4321.0)]


def test_the_tangent_plane_is_the_flat_earth_conversion_bit_for_bit():
    rng = np.random.default_rng(4)
    for origin in [(37.5, 129.5), (-33.9, 151.2), (0.0, 0.0), (64.1, -21.9)]:
        frame = TangentPlane(origin)
        for n, e in rng.uniform(-5000.0, 5000.0, (50, 2)):
            lat, lon = ned_to_geodetic(n, e, origin)
            assert frame.to_geodetic(n, e) == (lat, lon)
            assert frame.to_ned(lat, lon) == geodetic_to_ned(lat, lon, origin)


def test_mavlink_global_position_is_the_frames_latitude_longitude():
    mav = MavlinkCodec(1, 1, bytes(range(32)), 0).mav
    state = VehicleState(12.5, 800.25, -640.5, 30.0, 0.0, 0.0, 1.0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    origin = (37.5, 129.5)
    flat = telemetry.global_position(mav, state, TangentPlane(origin))
    lat, lon = ned_to_geodetic(800.25, -640.5, origin)  # what telemetry encoded before the frame
    assert (flat.lat, flat.lon) == (int(round(lat * 1e7)), int(round(lon * 1e7)))
    projected = ProjectedPlane("EPSG:32652", (E0, N0))
    on_grid = telemetry.global_position(mav, state, projected)
    lon, lat = pyproj.Transformer.from_crs(32652, 4326, always_xy=True).transform(E0 - 640.5, N0 + 800.25)
    assert (on_grid.lat, on_grid.lon) == (int(round(lat * 1e7)), int(round(lon * 1e7)))


def grid_north_azimuth_deg(frame: ProjectedPlane, north: float, east: float) -> float:
    """The true azimuth of a 1 m step along the map's north axis, by a WGS84 geodesic (no PROJ factors)."""
    lat1, lon1 = frame.to_geodetic(north, east)
    lat2, lon2 = frame.to_geodetic(north + 1.0, east)
    return pyproj.Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)[0]


def test_the_convergence_is_the_true_azimuth_of_grid_north_and_zero_on_the_tangent_plane():
    frame = ProjectedPlane("EPSG:32652", (E0, N0))  # 37 km east of the central meridian
    for n, e in OFFSETS:
        assert math.degrees(frame.convergence_rad(n, e)) == pytest.approx(grid_north_azimuth_deg(frame, n, e), abs=1e-6)
    assert frame.convergence_rad(0.0, 0.0) > 0  # east of the central meridian, grid north is east of true north
    west = ProjectedPlane("EPSG:32652", (E_CM - 220_000.0, N0))  # 2.5 degrees west: about -1.5 degrees
    assert math.degrees(west.convergence_rad(0.0, 0.0)) == pytest.approx(-1.53, abs=0.02)
    assert TangentPlane((37.5, 129.5)).convergence_rad(800.0, -640.0) == 0.0


def test_mavlink_headings_and_global_velocities_are_true_on_a_grid_map_and_unchanged_on_the_plane():
    mav = MavlinkCodec(1, 1, bytes(range(32)), 0).mav
    yaw = math.radians(359.5)  # just west of grid north: the true heading wraps past 0 on the eastern grid
    state = VehicleState(1.0, 200.0, 100.0, 30.0, 0.1, -0.05, yaw, (1.5, 0.25, 0.1), (0.0, 0.0, 0.02))
    plane = TangentPlane((37.5, 129.5))
    flat = telemetry.position_messages(mav, state, plane)
    assert flat[0].yaw == pytest.approx(math.remainder(yaw, 2 * math.pi), abs=1e-6)  # float32 on the wire
    assert (flat[2].vx, flat[2].vy, flat[2].hdg) == (150, 25, 35950)
    west = ProjectedPlane("EPSG:32652", (E_CM - 220_000.0, N0))
    gamma = math.radians(grid_north_azimuth_deg(west, 200.0, 100.0))
    attitude, local, global_ = telemetry.position_messages(mav, state, west)
    assert attitude.yaw == pytest.approx(math.remainder(yaw + gamma, 2 * math.pi), abs=1e-6)
    assert global_.hdg == round(math.degrees((yaw + gamma) % (2 * math.pi)) * 100) % 36000
    assert global_.hdg == pytest.approx(35950 - 153, abs=3)
    assert (local.x, local.y, local.vx, local.vy) == pytest.approx((200.0, 100.0, 1.5, 0.25))  # the map frame's
    speed_true = math.hypot(global_.vx, global_.vy)
    course_true = math.degrees(math.atan2(global_.vy, global_.vx))
    assert speed_true == pytest.approx(100 * math.hypot(1.5, 0.25), abs=1.0)
    assert course_true == pytest.approx(math.degrees(math.atan2(0.25, 1.5) + gamma), abs=0.5)  # cm/s rounding
    # the velocity is a true-north vector: a 1 m/s along-grid-north velocity points along the convergence
    grid_north = VehicleState(1.0, 200.0, 100.0, 0.0, 0.0, 0.0, 0.0, (10.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    g = telemetry.global_position(mav, grid_north, west, west.convergence_rad(200.0, 100.0))
    assert math.degrees(math.atan2(g.vy, g.vx)) == pytest.approx(math.degrees(gamma), abs=0.1)


def test_the_default_scenario_converts_on_the_tangent_plane_without_loading_pyproj():
    code = (
        "import sys\n"
        "from coopnav.config import load_scenario\n"
        "from coopnav.geoframe import TangentPlane, geo_frame\n"
        "from coopnav import mission, telemetry, survey\n"
        "import services.uuv_autopilot.core, services.usv_follower.mavlink_side\n"
        "import services.sim.sensors.position\n"
        "sc = load_scenario('paper-high')\n"
        "frame = geo_frame(sc.scenario)\n"
        "assert frame == TangentPlane((37.5, 129.5)), frame\n"
        "assert len(mission.items_from_scenario(sc)) > 4\n"
        "assert 'pyproj' not in sys.modules, 'pyproj loaded'\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_the_projected_plane_is_pyprojs_transform_of_the_grid_coordinates_km_away():
    frame = ProjectedPlane(UTM52N_WKT, (E0, N0))
    utm = pyproj.Transformer.from_crs(32652, 4326, always_xy=True)  # from the EPSG code, not the WKT
    for n, e in OFFSETS:
        lon, lat = utm.transform(E0 + e, N0 + n)
        assert distance_m(frame.to_geodetic(n, e), (lat, lon)) < 1e-3
    # on the central meridian, against the meridian arc by hand: map north is grid north, k0 = 0.9996
    on_cm = ProjectedPlane("EPSG:32652", (E_CM, N_37_5))
    for lat in (37.45, 37.5, 37.55):
        north, east = on_cm.to_ned(lat, 129.0)
        assert abs(north - (utm_northing_on_the_central_meridian(lat) - N_37_5)) < 1e-3 and abs(east) < 1e-6


def test_a_projected_round_trip_is_within_a_micrometre():
    frame = ProjectedPlane(UTM52N_WKT, (E0, N0))
    for n, e in [*OFFSETS, (9_876.5, -9_999.0)]:
        back = frame.to_ned(*frame.to_geodetic(n, e))
        assert math.dist(back, (n, e)) < 1e-6


@pytest.mark.parametrize(("lon0", "at_800_north_m"), [(129.0, 2.71), (129.5, 5.03), (126.5, 21.3)])
def test_the_tangent_plane_misses_the_chart_by_metres_800_m_out(lon0, at_800_north_m):
    """What the projected frame fixes (the README's numbers): the tangent plane around the same origin puts a
    point 800 m grid-north of it this far from pyproj's position (sphere vs ellipsoid, scale, convergence)."""
    e0, n0 = pyproj.Transformer.from_crs(4326, 32652, always_xy=True).transform(lon0, 37.5)
    frame = ProjectedPlane("EPSG:32652", (e0, n0))
    flat = TangentPlane(frame.to_geodetic(0.0, 0.0))
    assert distance_m(frame.to_geodetic(800.0, 0.0), flat.to_geodetic(800.0, 0.0)) == pytest.approx(
        at_800_north_m, abs=0.05
    )


def test_a_position_the_crs_cannot_express_is_refused_not_a_nan():
    frame = ProjectedPlane("EPSG:2154", (700_000.0, 6_600_000.0))  # Lambert-93 (France)
    with pytest.raises(OutsideFrame):
        frame.to_ned(-90.0, 0.0)
    with pytest.raises(OutsideFrame):
        ProjectedPlane("EPSG:32652", (E0, N0)).to_ned(math.nan, 129.0)


def test_geo_frame_follows_the_scenarios_map_crs():
    class Meta:
        geodetic_origin, map_crs, map_crs_origin_m = (37.5, 129.5), None, None

    assert geo_frame(Meta()) == TangentPlane((37.5, 129.5))
    Meta.map_crs, Meta.map_crs_origin_m = "EPSG:32652", (E0, N0)
    frame = geo_frame(Meta())
    assert isinstance(frame, ProjectedPlane) and frame.origin_m == (E0, N0)
