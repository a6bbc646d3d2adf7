"""Integration: the whole paper system (every service its own process) with a scripted
fake acoustic link; the cooperative method's error is well below the INS method's.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from coopnav.recording import iter_records
from tests.conftest import ROOT, free_port

# 81 fixes dropped, then everything 2.5 s late: coop still has to beat INS by far (200 s: four keyframes of
# Table 2's 60 s submaps; 2026-12-17: coop 0.086 m against INS 0.391 m, 114 fixes used).
FAKE = '["usv_to_uuv: drop 20-100", "usv_to_uuv: delay 2.5"]'


def test_coop_well_below_ins_with_a_fake_link(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", "paper-low", "--duration", "200",
         "--out", str(out), "--port", str(free_port()), "--quiet", "--no-plots", "--set",
         f"acoustic_link.fake_script={FAKE}"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert (out / "coop.tum").exists() and not list(out.glob("*.png"))  # --no-plots: the numbers, no figures
    ins, coop = report["methods"]["ins"], report["methods"]["coop"]
    assert ins["keyframes"] >= 4 and coop["keyframes"] >= 4
    assert coop["ate_rmse_m"] < 0.5 * ins["ate_rmse_m"], (coop, ins)
    assert coop["usbl_fixes_used"] > 90
    # The fake link did exactly what it was scripted to do.
    fates = [(m.seq, m.fate, round(m.delay_s, 3)) for m in (x.decode() for x in iter_records(
        str(out / "run.mcap"), {"link/transmissions"})) if m.direction == "usv_to_uuv"]
    assert sum(fate == "lost_script" for _, fate, _ in fates) == 81
    assert all(d == 2.5 for _, fate, d in fates if fate == "delivered")
    # The simulator's energy accounting reached the recording (1 Hz and at the end) and the report.
    stamps = [m.header.stamp_ns for m in (x.decode() for x in iter_records(str(out / "run.mcap"), {"sim/energy/usv"}))]
    assert len(stamps) >= 195 and stamps == sorted(set(stamps))
    e = report["energy"]
    assert e["usv_hotel_wh"] * 3600 == pytest.approx(150.0 * stamps[-1] * 1e-9, rel=1e-6)  # UsvDynamics.power
    assert 30.0 < e["usv_mean_propulsion_w"] < 600.0 and 30.0 < e["uuv_mean_propulsion_w"] < 300.0
    assert 130.0 < e["uuv_distance_m"] < 270.0 and e["usv_distance_m"] > 100.0
    # ... and each vehicle reports its battery monitor over MAVLink (BATTERY_STATUS, 1 Hz).
    from coopnav import mavlink

    for vehicle, sysid in (("uuv", 1), ("usv", 2)):
        codec = mavlink.MavlinkCodec(255, 190, mavlink.load_key("default"), 1)
        consumed = [m.energy_consumed for r in iter_records(str(out / "run.mcap"), {f"{vehicle}/mavlink/out"})
                    for m in codec.parse(r.decode().data) if m.get_type() == "BATTERY_STATUS" and m.get_srcSystem() == sysid]
        assert len(consumed) >= 170 and consumed == sorted(consumed), vehicle
        assert consumed[-1] / 36 == pytest.approx(e[f"{vehicle}_energy_wh"], rel=0.02)  # hJ, a second before the end
