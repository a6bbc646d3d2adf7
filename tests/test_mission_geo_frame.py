"""A survey mission planned in latitude/longitude on a UTM grid lands on the intended map points: the planner
(coopnav.survey) and the autopilot's mission server convert through the same projected frame, so the
waypoints survive the round trip through MAVLink to within its 1e-7 deg quantisation."""

from __future__ import annotations

import math

import pyproj
import pytest

from coopnav import mission
from coopnav.config import load_scenario
from coopnav.geoframe import ProjectedPlane, geo_frame
from coopnav.geometry import geodetic_to_ned
from coopnav.mavlink import MavlinkCodec, mavlink2
from coopnav.supervisor import Supervisor
from coopnav.survey import MissionSpec, plan_lawnmower
from services.uuv_autopilot.config import AutopilotConfig, MissionLimits
from services.uuv_autopilot.core import AutopilotCore
from services.uuv_autopilot.mission_server import MissionRejected, to_waypoints
from tests.conftest import free_port
from tests.test_mission_protocol import KEY, upload
from tests.test_sim_grid_crs import scenario_on, write_geotiff

# 2.5 deg west of UTM 52N's central meridian: grid north is 1.5 deg off true north here
LAT0, LON0 = 37.5, 126.5
UTM52N = 32652
TO_UTM = pyproj.Transformer.from_crs(4326, UTM52N, always_xy=True)
FROM_UTM = pyproj.Transformer.from_crs(UTM52N, 4326, always_xy=True)


def grid_scenario(tmp_path):
    """paper-high (its lawn-mower over north 50..470, east 50..260) on a UTM grid whose map origin is at
    (LAT0, LON0), as every process loads it from the scenario file `coopnav up` writes."""
    e0, n0 = TO_UTM.transform(LON0, LAT0)
    sc = scenario_on(write_geotiff(tmp_path / "utm52.tif", sw=(e0 - 50.0, n0 - 50.0)))
    Supervisor(sc, tmp_path / "run", free_port(), quiet=True).prepare()
    return sc, load_scenario(str(tmp_path / "run" / "scenario.toml"))


def test_a_mission_planned_in_lat_lon_on_a_utm_grid_lands_on_the_intended_map_points(tmp_path):
    sc, child = grid_scenario(tmp_path)
    e0, n0 = sc.scenario.map_crs_origin_m
    plan = plan_lawnmower(MissionSpec.model_validate(sc.scenario.mission), geo_frame(sc.scenario))
    items = mission.items_from_scenario(child)  # what `coopnav up` uploads
    assert items == plan.items
    waypoints = [(it.x, it.y) for it in items if it.command == mission.CMD_WAYPOINT]
    assert len(waypoints) == len(plan.waypoints_ned) > 4
    for (lat, lon), (n, e) in zip(waypoints, plan.waypoints_ned, strict=True):  # pyproj's lat/lon of them
        want_lon, want_lat = FROM_UTM.transform(e0 + e, n0 + n)
        assert abs(lat - want_lat) < 1e-8 and abs(lon - want_lon) < 1e-8  # 1e-8 deg: about a millimetre
    # the autopilot's conversion, without the wire: back on the plan's map points
    geo = geo_frame(child.scenario)
    direct = to_waypoints(items, geo, MissionLimits())
    assert max(math.dist((w.north_m, w.east_m), p) for w, p in zip(direct, plan.waypoints_ned, strict=True)) < 1e-6
    # through MAVLink (MISSION_ITEM_INT: 1e-7 deg, <= 6 mm): on them to within a centimetre
    core, gcs = AutopilotCore(AutopilotConfig(), geo, KEY), MavlinkCodec(255, 190, KEY, 1)
    assert upload(core, gcs, items) == mavlink2.MAV_MISSION_ACCEPTED
    landed = [(w.north_m, w.east_m) for w in core.server.waypoints]
    assert max(math.dist(w, p) for w, p in zip(landed, plan.waypoints_ned, strict=True)) < 0.01
    # what the flat-earth conversion around the same origin made of those items: tens of metres off
    flat = [geodetic_to_ned(lat, lon, child.scenario.geodetic_origin) for lat, lon in waypoints]
    assert max(math.dist(f, p) for f, p in zip(flat, plan.waypoints_ned, strict=True)) > 10.0


def test_the_grid_scenarios_frame_is_the_utm_plane_at_the_map_origin(tmp_path):
    sc, child = grid_scenario(tmp_path)
    frame = geo_frame(child.scenario)
    assert isinstance(frame, ProjectedPlane)
    lat, lon = frame.to_geodetic(0.0, 0.0)
    assert abs(lat - LAT0) < 1e-9 and abs(lon - LON0) < 1e-9


def test_a_waypoint_the_maps_crs_cannot_express_is_rejected_as_a_bad_latitude():
    lambert93 = ProjectedPlane("EPSG:2154", (700_000.0, 6_600_000.0))  # France: no South Pole in it
    with pytest.raises(MissionRejected) as e:
        to_waypoints([mission.waypoint(0, -90.0, 0.0, 20.0)], lambert93, MissionLimits())
    assert e.value.code == mavlink2.MAV_MISSION_INVALID_PARAM5_X and "not on the map" in str(e.value)
