"""QGC WPL 110 files and the lawn-mower planner."""

import math

import pytest

from coopnav import mission as M
from coopnav.config import load_scenario
from coopnav.geoframe import TangentPlane, geo_frame
from coopnav.survey import MissionSpec, plan_lawnmower, swath_width

GEO = TangentPlane((37.5, 129.5))


def test_wpl_round_trip(tmp_path):
    items = plan_lawnmower(MissionSpec(), GEO).items
    path = M.write_wpl(tmp_path / "m.waypoints", items)
    assert path.read_text().splitlines()[0] == "QGC WPL 110"
    assert M.read_wpl(path) == items


GOOD = "QGC WPL 110\n0\t1\t10\t16\t0\t5\t0\t0\t37.5\t129.5\t25\t1\n"


@pytest.mark.parametrize(
    "text, line, what",
    [
        ("", 1, "empty file"),
        ("QGC WPL 100\n", 1, "expected header"),
        (GOOD + "1\t0\t10\t16\t0\t5\t0\t0\t37.5\t129.5\n", 3, "expected 12 fields, got 10"),
        (GOOD + "1\t0\t10\t16\t0\t5\t0\t0\tnorth\t129.5\t25\t1\n", 3, "not a number"),
        (GOOD + "\n\n1\t0\tten\t16\t0\t5\t0\t0\t37.5\t129.5\t25\t1\n", 5, "must be integers"),
        (GOOD + "2\t0\t10\t16\t0\t5\t0\t0\t37.5\t129.5\t25\t1\n", 3, "item index 2, expected 1"),
        ("QGC WPL 110\n", 1, "no mission items"),
    ],
)
def test_malformed_file_names_the_line(tmp_path, text, line, what):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(M.MissionFileError) as e:
        M.read_wpl(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}:{line}: ") and what in msg and "\n" not in msg


def test_scenario_mission_from_a_file(tmp_path):
    items = plan_lawnmower(MissionSpec(area_north_m=(0, 100), area_east_m=(0, 40)), GEO).items
    M.write_wpl(tmp_path / "survey.waypoints", items)
    assert M.scenario_items({"file": "survey.waypoints"}, GEO, base_dir=tmp_path) == items


def test_lawnmower_spacing_gives_requested_overlap():
    spec = MissionSpec(area_north_m=(0, 300), area_east_m=(0, 200), altitude_m=20, overlap=0.3)
    plan = plan_lawnmower(spec, GEO)
    usable = swath_width(20, 50)  # +-60 deg fan minus 10 deg noisy edges
    assert plan.usable_swath_m == pytest.approx(usable)
    assert plan.spacing_m == pytest.approx(usable * 0.7)
    # adjacent track lines: overlap of the usable swaths is exactly the requested 30 %
    easts = sorted({round(e, 6) for _, e in plan.waypoints_ned})
    assert len(easts) == plan.legs == math.floor(200 / plan.spacing_m) + 1
    gaps = [b - a for a, b in zip(easts, easts[1:], strict=False)]
    assert all((usable - g) / usable == pytest.approx(0.3) for g in gaps)
    # legs alternate direction and lengths add up
    norths = [n for n, _ in plan.waypoints_ned]
    assert norths[:4] == [0, 300, 300, 0]
    assert plan.survey_length_m == pytest.approx(plan.legs * 300 + (plan.legs - 1) * plan.spacing_m)
    assert plan.items[0].command == M.CMD_CHANGE_SPEED
    assert all(it.frame == M.FRAME_TERRAIN_ALT and it.z == 20 for it in plan.items[1:])


def test_depth_mode_and_spec_validation():
    plan = plan_lawnmower(MissionSpec(depth_m=30, planning_altitude_m=15), GEO)
    assert all(it.frame == M.FRAME_RELATIVE_ALT and it.z == -30 for it in plan.items[1:])
    with pytest.raises(ValueError, match="not both"):
        MissionSpec(depth_m=30, altitude_m=20)
    with pytest.raises(ValueError, match="planning_altitude_m"):
        MissionSpec(depth_m=30)
    with pytest.raises(ValueError, match="max must be greater"):
        MissionSpec(area_north_m=(100, 50))


@pytest.mark.parametrize("name", ["paper-high", "paper-low"])
def test_paper_scenarios_fly_the_same_2_8_km_survey(name):
    sc = load_scenario(name)
    spec = MissionSpec.model_validate(sc.scenario.mission)
    plan = plan_lawnmower(spec, geo_frame(sc.scenario))
    assert 2650 <= plan.total_length_m <= 2950
    assert spec.overlap >= 0.3 and plan.legs >= 4
    assert M.scenario_items(sc.scenario.mission, geo_frame(sc.scenario)) == plan.items
    assert M.items_from_scenario(sc) == plan.items
