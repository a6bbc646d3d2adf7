"""Survey coverage: the usable swath placed with the true pose, against the plan, on hand values."""

import io
import json
import math

import numpy as np
import pytest

from coopnav.analysis.analyze import analyze_recording
from coopnav.analysis.coverage import Ping, run_coverage, seafloor_hits, survey_coverage
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.path_following import path_following, planned_survey
from coopnav.analysis.reader import load_run
from coopnav.geometry import euler_to_quat
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs

ALTITUDE = 20.0
DEPTH = 30.0  # vehicle depth; the flat seafloor is ALTITUDE below it
# Two 100 m lines along north, the second 0.7 usable swaths east of the first (30 % overlap):
# usable swath 2 * 20 tan(50 deg) = 47.67 m, spacing 33.37 m.
MISSION = {"area_north_m": [0.0, 100.0], "area_east_m": [0.0, 35.0], "altitude_m": ALTITUDE, "overlap": 0.3}
SCENARIO = {"scenario": {"mission": MISSION}}
SWATH = 2 * ALTITUDE * math.tan(math.radians(50.0))
SPACING = 0.7 * SWATH
ANGLES = np.radians(np.linspace(-60.0, 60.0, 241)).astype(np.float32)  # 0.5 deg apart


def flown(offset_east_m: float = 0.0, dt: float = 0.2) -> tuple[Trajectory, list[Ping]]:
    """The planned track at 1 m/s, offset east, with a ping every dt over a flat seafloor."""
    track = planned_survey(SCENARIO).track + [0.0, offset_east_m]
    lengths = np.linalg.norm(np.diff(track, axis=0), axis=1)
    s = np.arange(0.0, lengths.sum(), dt)
    ends = np.r_[0.0, np.cumsum(lengths)]
    k = np.clip(np.searchsorted(ends, s, side="right") - 1, 0, len(lengths) - 1)
    u = (s - ends[k]) / np.maximum(lengths[k], 1e-9)
    ne = track[k] + u[:, None] * (track[k + 1] - track[k])
    d = track[k + 1] - track[k]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    q = np.array([euler_to_quat(0.0, 0.0, float(y)) for y in yaw])
    truth = Trajectory(s, np.c_[ne, np.full(len(s), DEPTH)], q)
    ranges = (ALTITUDE / np.cos(ANGLES.astype(float))).astype(np.float32)
    return truth, [Ping(float(t), ANGLES, ranges) for t in s]


def coverage(offset_east_m: float = 0.0) -> dict:
    truth, pings = flown(offset_east_m)
    figures, _ = survey_coverage(planned_survey(SCENARIO), pings, truth, np.eye(3), np.zeros(3))
    return figures


def test_the_planned_survey_is_two_lines_and_the_swath_of_the_plan():
    survey = planned_survey(SCENARIO)
    assert survey.usable_swath_m == pytest.approx(SWATH)
    lines = survey.track[survey.survey_from :].ravel()
    assert lines == pytest.approx(np.ravel([[0, 0], [100, 0], [100, SPACING], [0, SPACING]]), abs=1e-6)
    assert survey.usable_half_angle_rad == pytest.approx(math.radians(50.0))


def test_flying_the_plan_covers_it_with_the_planned_overlap():
    f = coverage()
    area = 100.0 * (SPACING + SWATH)
    assert f["planned_area_m2"] == pytest.approx(area, rel=0.02)
    assert f["coverage_pct"] > 99.0 and f["holes"] == 0
    planned_overlap = 100.0 * (SWATH - SPACING) / (SPACING + SWATH)  # 17.6 %
    assert f["planned_overlap_pct"] == pytest.approx(planned_overlap, abs=1.0)
    assert f["overlap_pct"] == pytest.approx(planned_overlap, abs=1.0)


def test_a_path_five_metres_east_leaves_a_five_metre_strip_along_the_west_edge():
    f = coverage(5.0)
    area = 100.0 * (SPACING + SWATH)
    assert f["hole_area_m2"] == pytest.approx(500.0, abs=110.0)  # a 5 m x 100 m strip, to a cell
    assert f["largest_hole_m2"] == pytest.approx(f["hole_area_m2"], abs=5.0) and f["holes"] == 1
    assert f["coverage_pct"] == pytest.approx(100.0 * (1 - 500.0 / area), abs=1.5)
    # lines 20 m apart of their planned 33 m: the gap between them is sounded twice instead
    wide = coverage(0.0)
    assert f["overlap_pct"] == pytest.approx(wide["overlap_pct"], abs=1.0)  # both lines moved together


def test_the_nadir_beam_of_a_vehicle_rolled_starboard_down_lands_to_port():
    roll = math.radians(10.0)
    truth = Trajectory(np.array([0.0, 1.0]), np.array([[0.0, 0.0, DEPTH]] * 2),
                       np.array([euler_to_quat(roll, 0.0, 0.0)] * 2))
    ping = Ping(0.5, np.array([0.0], np.float32), np.array([ALTITUDE / math.cos(roll)], np.float32))
    hits, owner, ping_ne = seafloor_hits([ping], truth, np.eye(3), np.zeros(3), math.radians(50.0))
    assert hits[0] == pytest.approx([0.0, -ALTITUDE * math.tan(roll)], abs=1e-4)
    assert owner.tolist() == [0] and ping_ne[0] == pytest.approx([0.0, 0.0])
    outside = Ping(0.5, np.array([math.radians(55.0)], np.float32), np.array([30.0], np.float32))
    assert len(seafloor_hits([outside], truth, np.eye(3), np.zeros(3), math.radians(50.0))[0]) == 0


def test_path_following_reports_the_survey_lines_apart_from_the_transit():
    scenario = {"scenario": {"mission": MISSION | {"start_m": [-40.0, 0.0]}}}
    t = np.arange(0.0, 300.0)
    p = np.c_[np.linspace(-40.0, 90.0, len(t)), np.full(len(t), 2.0), np.full(len(t), DEPTH)]  # 2 m east
    pf = path_following(scenario, t, p)
    assert [leg["kind"] for leg in pf["legs"]] == ["transit", "survey", "survey", "survey"]
    assert pf["legs"][0]["length_m"] == pytest.approx(40.0)
    assert pf["survey_cross_track_rms_m"] == pytest.approx(2.0)
    assert pf["legs"][1]["rms_m"] == pytest.approx(2.0) and pf["legs"][2]["samples"] == 0


def _recording(path, pings_bad: bool = False) -> None:
    truth, pings = flown(0.0)
    toml = ('[scenario]\nname = "coverage-test"\nsensor_profile = "high-cost"\n[scenario.mission]\n'
            'area_north_m = [0.0, 100.0]\narea_east_m = [0.0, 35.0]\naltitude_m = 20.0\noverlap = 0.3\n')
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.metadata("scenario", {"name": "coverage-test", "toml": toml})
        w.metadata("config/sim", {"json": json.dumps({"uuv_geometry": {"mbes": {"position_m": [0.0, 0.0, 0.0]}}})})
        for k in range(0, len(truth), 5):  # one series a second
            gt = msgs.GroundTruthSeries(vehicle="uuv")
            for j in range(k, min(k + 5, len(truth))):
                gt.sample_ns.append(int(round(truth.t[j] * 1e9)))
                gt.position_m.extend(truth.p[j].tolist())
                gt.orientation_wxyz.extend(truth.q[j].tolist())
                gt.velocity_map_mps.extend((0.0, 0.0, 0.0))
            gt.header.stamp_ns = gt.sample_ns[-1]
            for j in range(k, min(k + 5, len(truth))):
                m = msgs.MbesPing(max_range_m=200.0)
                m.header.sample_ns = m.header.stamp_ns = int(round(pings[j].t_s * 1e9))
                ranges = pings[j].ranges_m.copy()
                ranges[::7] = np.nan  # no return from a few beams
                m.beam_angles_rad.extend(pings[j].angles_rad.tolist())
                m.ranges_m.extend(ranges.tolist())
                if pings_bad and j == 10:
                    m.ranges_m.append(5.0)  # a beam more than angles: malformed
                w.write_msg("uuv/sensors/mbes", m)
            w.write_msg("sim/truth/uuv", gt)
        w.finish()


def test_a_recording_gives_coverage_in_the_report_and_a_malformed_ping_costs_one_message(tmp_path):
    _recording(tmp_path / "run.mcap", pings_bad=True)
    run = load_run(tmp_path / "run.mcap")
    assert len(run.mbes) == len(flown()[1]) - 1
    assert any("uuv/sensors/mbes: 1 undecodable" in p for p in run.problems)
    report = analyze_recording(str(tmp_path / "run.mcap"), str(tmp_path / "out"))
    assert report["coverage"]["coverage_pct"] > 99.0
    assert report["coverage"] == pytest.approx(run_coverage(load_run(tmp_path / "run.mcap"))[0])
    assert "coverage.png" in report["files"]["plots"] and (tmp_path / "out" / "coverage.png").stat().st_size > 0
    assert "## Survey coverage" in (tmp_path / "out" / "report.md").read_text()


def test_without_pings_the_report_says_coverage_is_missing(tmp_path):
    buf = io.BytesIO()
    from coopnav.analysis.synthetic import SyntheticRun, write_synthetic

    write_synthetic(buf, SyntheticRun(duration_s=120.0, mbes_hz=0.0))
    (tmp_path / "run.mcap").write_bytes(buf.getvalue())
    report = analyze_recording(str(tmp_path / "run.mcap"), str(tmp_path / "out"), plots=False)
    assert report["coverage"] == {} and any("uuv/sensors/mbes" in m for m in report["missing"])


def test_the_grid_stays_on_the_map_lattice_whatever_the_returns_extent():
    truth, pings = flown(0.0)
    survey = planned_survey(SCENARIO)
    base, _ = survey_coverage(survey, pings, truth, np.eye(3), np.zeros(3))
    far = Ping(pings[10].t_s, np.array([0.0], np.float32), np.array([ALTITUDE + 0.37], np.float32))
    longer = [*pings, Ping(pings[10].t_s, np.array([0.9], np.float32), np.array([83.3], np.float32)), far]
    more, _ = survey_coverage(survey, sorted(longer, key=lambda p: p.t_s), truth, np.eye(3), np.zeros(3))
    assert more["planned_area_m2"] == base["planned_area_m2"]  # a stray long return widened the grid only
    assert more["coverage_pct"] == base["coverage_pct"]
