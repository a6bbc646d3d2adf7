"""Path following: the true path's cross-track distance from the planned track, against hand values."""

import math

import numpy as np
import pytest

from coopnav.analysis.path_following import cross_track, path_following, planned_track

SCENARIO = {"scenario": {"mission": {"area_north_m": [50.0, 470.0], "area_east_m": [50.0, 60.0]}}}


def test_cross_track_is_the_distance_to_the_nearest_leg_or_its_end():
    track = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    points = np.array([[5.0, 2.0], [12.0, 5.0], [-3.0, 4.0], [11.0, -1.0], [10.0, 10.0]])
    assert cross_track(track, points) == pytest.approx([2.0, 2.0, 5.0, math.sqrt(2.0), 0.0])
    assert cross_track(track, points, block=2) == pytest.approx(cross_track(track, points))  # in blocks


def test_the_planned_track_starts_where_the_vehicle_starts_then_follows_the_waypoints():
    track = planned_track({"scenario": {"mission": {"area_north_m": [50.0, 470.0], "area_east_m": [50.0, 260.0],
                                                    "start_m": [-5.0, 3.0]}}})  # fmt: skip
    assert track[0] == pytest.approx([-5.0, 3.0])
    assert track[1] == pytest.approx([50.0, 50.0], abs=1e-6) and track[2] == pytest.approx([470.0, 50.0], abs=1e-6)
    assert len(track) == 1 + 2 * 6  # six legs (README: 41.7 m apart)
    assert track[3, 1] - track[2, 1] == pytest.approx(41.71, abs=0.01)


def test_a_path_one_metre_beside_its_leg_is_one_metre_off_and_a_missing_mission_file_gives_nothing():
    t = np.arange(0.0, 421.0, 0.1)
    north = 50.0 + t
    p = np.c_[north, np.full_like(t, 51.0), np.full_like(t, 25.0)]  # one track line (area narrower than a spacing)
    pf = path_following(SCENARIO, t, p)
    assert pf["cross_track_rms_m"] == pytest.approx(1.0) and pf["cross_track_max_m"] == pytest.approx(1.0)
    assert pf["samples"] == 421 and pf["track_vertices"] == 3
    p[2000:2100, 1] = 54.0  # 10 s four metres off
    worse = path_following(SCENARIO, t, p)
    assert worse["cross_track_max_m"] == pytest.approx(4.0) and worse["cross_track_rms_m"] > 1.0
    assert path_following({"scenario": {"mission": {"file": "/nonexistent/mission.waypoints"}}}, t, p) == {}
