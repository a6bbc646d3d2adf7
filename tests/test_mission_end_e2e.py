"""`coopnav up` on a short mission: the simulator ends the run a fixed sim time after the control
step that completed the mission, so every run of a seed ends at the same step whatever the load."""

from __future__ import annotations

import subprocess
import sys

from coopnav.recording import iter_records
from tests.conftest import ROOT, free_port

END_AFTER_S = 5.0  # sim.end_after_mission_complete_s (its default)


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


def test_the_run_ends_a_fixed_sim_time_after_the_mission_completion_step(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(short_mission_scenario(tmp_path)),
         "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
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
