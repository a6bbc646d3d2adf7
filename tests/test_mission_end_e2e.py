"""`coopnav up` on a short mission: the simulator ends the run a fixed sim time after the control
step that completed the mission, so every run of a seed ends at the same step whatever the load; the
mission ends with return to launch, done on the surface at home."""

from __future__ import annotations

import subprocess
import sys

import pytest

from coopnav.recording import iter_records
from tests.conftest import ROOT, free_port

END_AFTER_S = 5.0  # sim.end_after_mission_complete_s (its default)
RALLY = (90.0, 10.0)  # a rally point 30 m from the track's end (90, 40), nearer than home (0, 0)


def short_mission_scenario(tmp_path):
    """paper-high with a ~107 m mission (transit and one 50 m line) and no terrain or coop navigation."""
    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    for old, new in (
        ("area_north_m = [50.0, 470.0]", "area_north_m = [40.0, 90.0]"),
        ("area_east_m = [50.0, 260.0]", "area_east_m = [40.0, 50.0]"),
        ("[nodes.uuv_nav-terrain]\n", "[nodes.uuv_nav-terrain]\nenabled = false\n"),
        ("[nodes.uuv_nav-coop]\n", "[nodes.uuv_nav-coop]\nenabled = false\n"),
    ):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "short-mission.toml"
    path.write_text(text.replace('name = "paper-high"', 'name = "short-mission"'))
    return path


def run_short_mission(tmp_path, sets: list[str], analyze: bool = False):
    """`coopnav up` of the short mission with `--set`s; its output directory (report without plots if analyze)."""
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(short_mission_scenario(tmp_path)),
         "--out", str(out), "--port", str(free_port()), "--quiet", "--no-plots" if analyze else "--no-analyze",
         *[a for s in sets for a in ("--set", s)]],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    return out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """One run of the short mission ending with return to launch (`[scenario.mission] return_home`), with a
    rally point nearer than home; surfacing at full vertical thrust, so that the way up takes less of the
    test's time."""
    return run_short_mission(tmp_path_factory.mktemp("short-mission"), [
        "scenario.mission.return_home=true", "nodes.uuv_autopilot.config.surface_heave=-1",
        f"scenario.mission.rally_points_m=[[{RALLY[0]}, {RALLY[1]}]]"])  # fmt: skip


def test_the_run_ends_a_fixed_sim_time_after_the_mission_completion_step(short_run):
    out = short_run
    mcap = str(out / "run.mcap")
    statuses = [m.decode() for m in iter_records(mcap, {"uuv/autopilot/status"})]
    complete = [s for s in statuses if s.mission_complete]
    assert complete and all(s.mission_complete_ns == complete[0].mission_complete_ns for s in complete)
    assert not any(s.mission_complete_ns for s in statuses if not s.mission_complete)
    done_ns = complete[0].mission_complete_ns
    assert 60e9 < done_ns < 300e9  # ~107 m at 1 m/s
    # the completion step is a control step: one of the UUV commands' sample times
    commands = {m.decode().header.sample_ns for m in iter_records(mcap, {"uuv/cmd/thrusters"})}
    assert done_ns in commands
    clock = [m.decode() for m in iter_records(mcap, {"sim/clock"})]
    assert clock[-1].sim_time_ns == done_ns + round(END_AFTER_S * 1e9)  # the last step, to the nanosecond
    sim_status = [m.decode() for m in iter_records(mcap, {"sim/status"})]
    assert sim_status[-1].finished
    stops = [e.decode().detail for e in iter_records(mcap, {"sys/events"})]
    assert any("scenario complete (mission complete)" in d for d in stops), stops
    # The simulator started with the other nodes (after the recorder), building its world while they started;
    # its clock waited for them and for the mission (sim.start_after): the first status already flies it.
    events = [(e.node, e.event) for e in (x.decode() for x in iter_records(mcap, {"sys/events"}))]
    assert events.index(("sim", "start")) < events.index(("uuv_autopilot", "ready")), events
    assert statuses[0].mode == "mission" and statuses[0].mission_count > 0, statuses[0]
    assert "supervisor" in (out / "logs" / "sim.log").read_text().split("starting the clock")[0]


def test_a_mission_ending_with_return_to_launch_brings_the_uuv_to_its_rally_point_on_the_surface(short_run):
    """`[scenario.mission] return_home`: the planned survey's last item; the autopilot goes to the nearest of home
    (where it was armed) and the scenario's rally points (uploaded with the mission) and completes the mission
    on the surface there, which ends the run."""
    from coopnav.truth import truth_samples

    mcap = str(short_run / "run.mcap")
    statuses = [m.decode() for m in iter_records(mcap, {"uuv/autopilot/status"})]
    modes = [s.mode for s in statuses]
    assert "return" in modes and modes[-1] == "complete" and modes.index("return") < modes.index("complete")
    returning = [s for s in statuses if s.mode == "return"]
    assert all(s.return_reason == "mission" and s.mission_current == s.mission_count - 1 for s in returning)
    assert all(s.return_to == "rally point 0" for s in returning)
    home = (statuses[-1].home_north_m, statuses[-1].home_east_m)
    assert statuses[-1].home_set and abs(home[0]) < 2.0 and abs(home[1]) < 2.0  # where it was armed: the start
    last = truth_samples(list(iter_records(mcap, {"sim/truth/uuv"}))[-1].decode())
    north, east, depth = last.position[-1]
    assert ((north - RALLY[0]) ** 2 + (east - RALLY[1]) ** 2) ** 0.5 < 8.0 and depth < 0.6  # there, on the surface
