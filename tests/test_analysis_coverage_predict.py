"""The plan's own coverage over a seafloor, against hand values on flat and tilted planes."""

import math

import numpy as np
import pytest

from coopnav.analysis.coverage_predict import beam_ranges, predicted_coverage
from coopnav.analysis.path_following import planned_survey

ALTITUDE = 20.0
# Two 100 m lines along north, 0.7 usable swaths apart (test_analysis_coverage.py's survey)
SURVEY = planned_survey({"scenario": {"mission": {"area_north_m": [0.0, 100.0], "area_east_m": [0.0, 35.0],
                                                  "altitude_m": ALTITUDE, "overlap": 0.3}}})  # fmt: skip
TAN = math.tan(math.radians(50.0))  # the usable edge
SWATH = 2 * ALTITUDE * TAN
SPACING = 0.7 * SWATH


class Plane:
    """A seafloor depth_at(north, east) = depth0 - rise * east (rising to the east for rise > 0)."""

    def __init__(self, depth0: float = 60.0, rise: float = 0.0):
        self.depth0, self.rise = depth0, rise

    def depth_at(self, north, east):
        return self.depth0 - self.rise * np.asarray(east, dtype=float) + 0.0 * np.asarray(north, dtype=float)


def predict(plane: Plane) -> dict:
    # 121 beams over +-60 deg: one every degree, one at each usable edge
    return predicted_coverage(SURVEY, plane, ALTITUDE, None, 121, math.radians(60.0), 250.0)


def test_over_a_flat_seafloor_the_plan_covers_its_area_with_its_own_overlap():
    f = predict(Plane())
    assert f["coverage_pct"] > 99.5 and f["holes"] == 0
    assert len(f["line_pairs"]) == 1
    pair = f["line_pairs"][0]
    assert pair["flat_overlap_m"] == pytest.approx(SWATH - SPACING)
    assert pair["min_overlap_m"] == pytest.approx(SWATH - SPACING, abs=0.05)
    assert pair["across_m"] == pytest.approx([0.0, SPACING])


def test_over_a_seafloor_rising_east_the_lines_overlap_by_the_hand_computed_width():
    k = 0.1  # 5.7 deg across the lines
    f = predict(Plane(rise=k))
    # each line's swath reaches h tan a / (1 + k tan a) up the slope (east) and h tan a / (1 - k tan a) down it
    overlap = ALTITUDE * TAN / (1 + k * TAN) + ALTITUDE * TAN / (1 - k * TAN) - SPACING  # 14.99 m
    assert f["line_pairs"][0]["min_overlap_m"] == pytest.approx(overlap, abs=0.05)
    assert f["min_line_overlap_m"] == pytest.approx(overlap, abs=0.05)
    # the east edge falls short up the slope: a strip of 23.84 - 21.30 m along the second line's east side
    short = ALTITUDE * TAN - ALTITUDE * TAN / (1 + k * TAN)
    assert f["hole_area_m2"] == pytest.approx(100.0 * short, abs=100.0)  # to a 1 m cell along 100 m


def test_a_slope_too_steep_for_the_fixed_point_is_marched_to_the_first_crossing():
    k = 1.0  # 45 deg: the fixed point diverges at the 50 deg beams (k tan a = 1.19)
    pos = np.array([[0.0, 0.0, 40.0]])  # 20 m above the seafloor straight below (depth 60)
    angles = np.radians([50.0, -50.0, 0.0])
    r = beam_ranges(pos, np.array([0.0]), angles, Plane(rise=k).depth_at, 250.0)[0]
    a = math.radians(50.0)
    assert r[0] == pytest.approx(ALTITUDE / (math.cos(a) + k * math.sin(a)), abs=1e-3)  # up the slope
    assert math.isnan(r[1])  # down the slope the seafloor falls away faster than the beam descends
    assert r[2] == pytest.approx(ALTITUDE, abs=1e-6)


def test_a_survey_off_the_seafloor_grid_predicts_nothing():
    class Nowhere:
        def depth_at(self, north, east):
            return np.full(np.shape(north), np.nan)

    assert predict(Nowhere()) == {}


def test_mission_plan_prints_the_predicted_coverage_of_the_paper_survey(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "plan", "--scenario", "paper-high", "--out",
                        str(tmp_path / "m.waypoints"), "--coverage"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "predicted over the seafloor" in r.stdout
    pairs = [line for line in r.stdout.splitlines() if "at its narrowest" in line]
    assert len(pairs) == 5  # six lines
    narrowest = [float(line.split("overlap")[1].split("m at")[0]) for line in pairs]
    assert all(0.0 < w < 17.9 for w in narrowest)  # relief narrows every pair somewhere below the flat 17.9 m


def test_the_least_overlap_that_keeps_a_minimum_over_a_sloping_seafloor_is_the_hand_computed_one():
    from coopnav.analysis.coverage_predict import narrowest_overlap, overlap_for

    k, wanted = 0.1, 20.0
    plane = Plane(rise=k)

    def narrowest_at(overlap: float) -> float:
        survey = planned_survey({"scenario": {"mission": {"area_north_m": [0.0, 60.0], "area_east_m": [0.0, 150.0],
                                                          "altitude_m": ALTITUDE, "overlap": overlap}}})  # fmt: skip
        return narrowest_overlap(survey, plane, ALTITUDE, None, 121, math.radians(60.0), 250.0)

    reach = ALTITUDE * TAN / (1 + k * TAN) + ALTITUDE * TAN / (1 - k * TAN)  # both lines' swath sides across a pair
    expected = 1 - (reach - wanted) / SWATH  # spacing SWATH (1 - o) = reach - wanted: 0.405
    overlap, narrowest = overlap_for(wanted, narrowest_at, 0.1)
    assert overlap == pytest.approx(expected, abs=0.006) and narrowest >= wanted
    assert narrowest_at(overlap - 0.01) < wanted  # the least such overlap, not just one that works
    assert overlap_for(wanted, narrowest_at, 0.5)[0] == 0.5  # already enough: unchanged
    assert overlap_for(60.0, narrowest_at, 0.1) is None  # more than two swath sides can give


def test_mission_plan_min_overlap_keeps_a_plan_that_has_it_and_refuses_one_no_swath_is_wide_enough_for(tmp_path):
    import subprocess
    import sys

    def plan(metres: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "plan", "--scenario", "paper-high",
                               "--out", str(tmp_path / "m.waypoints"), "--min-overlap", metres],
                              capture_output=True, text=True, timeout=180)  # fmt: skip

    ok = plan("2")  # the paper's plan keeps 4.7 m at its narrowest
    assert ok.returncode == 0, ok.stderr
    assert "overlap 0.300 (was 0.3;" in ok.stdout and "predicted over the seafloor" in ok.stdout
    bad = plan("500")  # wider than any swath of a ±60° fan out to 250 m (433 m): refused before any prediction
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0
    assert "--min-overlap 500: no two swaths can overlap by that much (a swath is at most 433 m wide" in bad.stderr
