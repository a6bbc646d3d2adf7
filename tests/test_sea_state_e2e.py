"""`coopnav up` in a 1.5 m sea with the USBL's acoustic timing compensated at the reply's reception: the USV
rolls and pitches, every fix is made (stamped after its ping, matched to it by the follower through its
ping id: no command waits), the fixes' covariances fit their errors, and the report says how the USV moved."""

from __future__ import annotations

import json

from coopnav.recording import iter_records
from tests.conftest import ROOT, coopnav_up


def test_a_rough_sea_with_reception_compensated_fixes_runs_through_and_is_reported(tmp_path):
    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    text = text.replace("[nodes.uuv_nav-terrain]\n", "[nodes.uuv_nav-terrain]\nenabled = false\n")
    (tmp_path / "sea.toml").write_text(text)
    sets = ["sim.waves.significant_height_m=1.5", "sim.waves.peak_period_s=5", "sim.sensors.usbl_timing=acoustic",
            "usv_usbl.motion_compensation=reception"]  # fmt: skip
    r = coopnav_up(tmp_path / "sea.toml", tmp_path / "run", sets, 60, plots=False)  # the report, no figures
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    run = tmp_path / "run"
    report = json.loads((run / "report.json").read_text())
    motion, usbl = report["usv_motion"], report["usbl"]
    assert motion["usv_pitch_std_deg"] > 1.0 and motion["usv_heave_std_m"] > 0.15  # it rides the waves
    assert usbl["fixes"] >= 55 and 1.5 < usbl["fix_nees_mean"] < 4.5 and usbl["fix_error_rms_m"] < 0.15
    pings = {m.ping_id: m.header.sample_ns for m in (rec.decode() for rec in iter_records(str(run / "run.mcap"),
                                                                                        {"usv/sensors/usbl"}))}  # fmt: skip
    fixes = [rec.decode() for rec in iter_records(str(run / "run.mcap"), {"usv/usbl/fix"})]
    # stamped at the reply's departure: the interrogation's leg after the ping (no turnaround here)
    assert all(abs((f.header.sample_ns - pings[f.ping_id]) * 1e-9 - f.slant_range_m / 1500.0) < 1e-3 for f in fixes)
    assert max(f.slant_range_m for f in fixes) > 20.0  # dived 60 s into the mission: 25 m away
    def last_counters(node: str) -> dict:
        statuses = [m for m in (rec.decode() for rec in iter_records(str(run / "run.mcap"), {f"sys/status/{node}"}))
                    if hasattr(m, "counters")]  # fmt: skip
        return dict(statuses[-1].counters)

    sim, follower = last_counters("sim"), last_counters("usv_follower")
    assert not sim.get("command_wait_timeout:usv") and not sim.get("cmd_late:usv"), sim  # the USV never waited
    assert not sim.get("command_wait_timeout:uuv"), sim  # nor the UUV (its GNSS awash at the start used to stall it)
    assert not follower.get("fixes_given_up") and not follower.get("late_fixes"), follower
    assert "The USV rolled" in (run / "report.md").read_text()
