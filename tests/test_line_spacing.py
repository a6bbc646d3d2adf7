"""Survey lines placed one by one over the seafloor: hand values on flat and tilted planes, and the plan."""

import math

import numpy as np
import pytest

from coopnav.analysis.coverage_predict import predicted_coverage
from coopnav.analysis.line_spacing import TOLERANCE_M, Fan, LineSpacingError, place_lines
from coopnav.analysis.path_following import planned_survey
from coopnav.survey import MissionSpec

ALTITUDE = 20.0
BEAMS, HALF_FOV = 121, math.radians(60.0)  # one beam every degree, one on each usable edge (50 deg)
REACH = ALTITUDE * math.tan(math.radians(50.0))  # one side of the usable swath over a flat seafloor: 23.84 m
AREA = {"area_north_m": [0.0, 80.0], "area_east_m": [0.0, 150.0], "altitude_m": ALTITUDE}


class Plane:
    """depth_at(north, east) = depth0 - rise * east (rising to the east for rise > 0)."""

    def __init__(self, rise: float = 0.0, depth0: float = 60.0):
        self.rise, self.depth0 = rise, depth0

    def depth_at(self, north, east):
        return self.depth0 - self.rise * np.asarray(east, dtype=float) + 0.0 * np.asarray(north, dtype=float)


def lines_over(plane: Plane, min_overlap_m: float, **mission) -> tuple[MissionSpec, list[float]]:
    spec = MissionSpec.model_validate(AREA | mission)
    return spec, place_lines(spec, plane, Fan.of(spec, BEAMS, HALF_FOV, 250.0, math.radians(30.0)), min_overlap_m)


def predicted_pairs(spec: MissionSpec, plane: Plane) -> list[dict]:
    survey = planned_survey({"scenario": {"mission": spec.model_dump(mode="json")}})
    return predicted_coverage(survey, plane, ALTITUDE, None, BEAMS, HALF_FOV, 250.0)["line_pairs"]


def test_over_a_flat_seafloor_the_lines_are_a_swath_less_the_overlap_apart_from_edge_to_edge():
    spec, lines = lines_over(Plane(), 10.0)
    spacing = 2 * REACH - 10.0  # 37.7 m
    assert lines[0] == 0.0 and len(lines) == math.floor(150.0 / spacing) + 1  # within the area, as the lawn-mower
    gaps = np.diff(lines)
    assert gaps == pytest.approx(np.full(len(gaps), spacing), abs=TOLERANCE_M + 0.01)
    pairs = predicted_pairs(spec.model_copy(update={"lines_across_m": lines}), Plane())
    assert len(pairs) == len(lines) - 1
    assert all(p["min_overlap_m"] >= 10.0 - 1e-6 for p in pairs)


def test_over_a_seafloor_rising_across_every_pair_keeps_the_overlap_asked_for_and_no_more():
    k, wanted = 0.1, 8.0  # 5.7 deg
    plane = Plane(rise=k)
    spec, lines = lines_over(plane, wanted)
    t = math.tan(math.radians(50.0))
    # a line's swath reaches h t / (1 + k t) up the slope (east) and h t / (1 - k t) down it
    spacing = ALTITUDE * t / (1 + k * t) + ALTITUDE * t / (1 - k * t) - wanted
    assert np.diff(lines) == pytest.approx(np.full(len(lines) - 1, spacing), abs=TOLERANCE_M + 0.05)
    pairs = predicted_pairs(spec.model_copy(update={"lines_across_m": lines}), plane)
    assert len(pairs) == len(lines) - 1 >= 3
    assert all(wanted - 1e-6 <= p["min_overlap_m"] <= wanted + TOLERANCE_M + 0.05 for p in pairs)  # no closer


def test_lines_never_spread_wider_than_the_flat_usable_swath():
    # over a seafloor falling away to the east the fan reaches farther than the plan's swath
    spec, lines = lines_over(Plane(rise=-0.2), 0.0)
    flat = 2 * REACH
    assert max(np.diff(lines)) == pytest.approx(flat, abs=0.01)


def test_legs_along_east_place_the_lines_across_north():
    spec, lines = lines_over(Plane(), 10.0, area_north_m=[0.0, 100.0], area_east_m=[0.0, 60.0], legs_along="east")
    assert lines[0] == 0.0 and len(lines) == 3  # 0, 37.7, 75.4 m
    assert lines[1] == pytest.approx(2 * REACH - 10.0, abs=TOLERANCE_M + 0.01)


def test_an_overlap_no_two_lines_can_give_is_refused():
    with pytest.raises(LineSpacingError, match="whole usable swath"):
        lines_over(Plane(), 2 * REACH + 1.0)

    class Nowhere:
        def depth_at(self, north, east):
            return np.full(np.shape(north), np.nan)

    with pytest.raises(LineSpacingError, match="off the seafloor grid"):
        lines_over(Nowhere(), 5.0)


def test_a_plan_with_its_own_lines_flies_them_and_the_analysis_counts_them_as_its_lines():
    from coopnav.geoframe import TangentPlane
    from coopnav.survey import plan_lawnmower

    spec = MissionSpec.model_validate(AREA | {"lines_across_m": [0.0, 30.0, 75.0]})
    plan = plan_lawnmower(spec, TangentPlane((37.5, 129.5)))
    assert plan.legs == 3 and plan.spacing_m == pytest.approx(37.5)
    assert [e for _, e in plan.waypoints_ned] == [0.0, 0.0, 30.0, 30.0, 75.0, 75.0]
    assert [n for n, _ in plan.waypoints_ned] == [0.0, 80.0, 80.0, 0.0, 0.0, 80.0]  # back and forth
    survey = planned_survey({"scenario": {"mission": spec.model_dump(mode="json")}})
    assert np.array([seg[:, 1] for seg in survey.lines(1.0)]) == pytest.approx(np.array([[0.0, 0.0], [30.0, 30.0], [75.0, 75.0]]))


def test_at_no_overlap_the_turns_are_a_swath_long_and_still_not_lines():
    survey = planned_survey({"scenario": {"mission": AREA | {"overlap": 0.0}}})
    swath = survey.usable_swath_m
    lines = survey.lines(swath)
    assert len(lines) == 4  # 0, 47.7, 95.3, 143.0 m across; the turns between them one swath long (counted as
    # lines when a line was any leg at least a swath long: 6 lines)
    assert all(abs(seg[1][0] - seg[0][0]) == pytest.approx(80.0) for seg in lines)


@pytest.mark.parametrize("lines, message", [([10.0, 5.0], "increasing order"), ([1.0, 1.0], "increasing order"),
                                            ([0.0, float("nan")], "finite")])
def test_lines_out_of_order_are_a_readable_error(lines, message):
    with pytest.raises(ValueError, match=message):
        MissionSpec.model_validate(AREA | {"lines_across_m": lines})


def test_mission_plan_line_overlap_places_the_paper_lines_each_pair_keeping_it(tmp_path):
    import subprocess
    import sys

    def plan(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "plan", "--scenario", "paper-high",
                               "--out", str(tmp_path / "m.waypoints"), *args], capture_output=True, text=True,
                              timeout=180)  # fmt: skip

    ok = plan("--line-overlap", "6")  # the paper's uniform plan keeps only 4.7 m at its narrowest
    assert ok.returncode == 0, ok.stderr
    assert "set [scenario.mission] lines_across_m = [50, " in ok.stdout
    pairs = [line for line in ok.stdout.splitlines() if "at its narrowest" in line]
    narrowest = [float(line.split("overlap")[1].split("m at")[0]) for line in pairs]
    assert len(narrowest) >= 4 and all(w >= 6.0 for w in narrowest)  # five lines within the area
    both = plan("--line-overlap", "6", "--min-overlap", "3")
    assert both.returncode == 2 and "give one" in both.stderr
