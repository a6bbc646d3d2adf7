"""report.json's energy (coopnav/analysis/energy.py): the simulator's sim/energy/<vehicle> beside each distance."""

from __future__ import annotations

import pytest

from coopnav.analysis import analyze_recording
from coopnav.analysis.tables import markdown, summary_table
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs

NS = 1_000_000_000


def truth(vehicle: str, t_s: list[float], north: list[float], down: float) -> msgs.GroundTruthSeries:
    m = msgs.GroundTruthSeries(vehicle=vehicle)
    m.header.frame_id, m.header.stamp_ns = "map", int(t_s[-1] * NS)
    for t, n in zip(t_s, north, strict=True):
        m.sample_ns.append(int(t * NS))
        m.position_m.extend((n, 0.0, down))
        m.orientation_wxyz.extend((1.0, 0.0, 0.0, 0.0))
        m.velocity_map_mps.extend((0.0, 0.0, 0.0))
    return m


def energy(vehicle: str, t_s: float, propulsion_j: float, hotel_w: float, power_w: float) -> msgs.VehicleEnergy:
    m = msgs.VehicleEnergy(vehicle=vehicle, propulsion_energy_j=propulsion_j, hotel_power_w=hotel_w,
                           hotel_energy_j=hotel_w * t_s, propulsion_power_w=power_w)  # fmt: skip
    m.header.stamp_ns = int(t_s * NS)
    return m


def test_energy_over_the_distance_each_vehicle_went(tmp_path):
    """100 s: the UUV goes 100 m north at 40 m depth, the USV 50 m and back 20 m (70 m sailed)."""
    path = tmp_path / "run.mcap"
    t = [float(s) for s in range(101)]
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write_msg("sim/truth/uuv", truth("uuv", t, t, 40.0))
        w.write_msg("sim/truth/usv", truth("usv", t, [min(s, 50.0) - max(0.0, s - 80.0) for s in t], 0.5))
        for s in range(1, 101):  # the UUV at a steady 80 W, the USV at 200 W (its energy in J = 200 s)
            w.write_msg("sim/energy/uuv", energy("uuv", s, 80.0 * s, 60.0, 80.0))
            w.write_msg("sim/energy/usv", energy("usv", s, 200.0 * s, 150.0, 200.0))
            battery = msgs.BatterySample(remaining_pct=100.0 - s / 10, capacity_wh=5000.0, voltage_v=50.0)
            battery.header.stamp_ns = s * NS
            w.write_msg("usv/sensors/battery", battery)
        w.finish()
    rep = analyze_recording(str(path), str(tmp_path / "out"))
    e = rep["energy"]
    assert e["uuv_distance_m"] == pytest.approx(100.0) and e["usv_distance_m"] == pytest.approx(70.0)
    assert e["uuv_propulsion_wh"] == pytest.approx(8000 / 3600) and e["uuv_hotel_wh"] == pytest.approx(6000 / 3600)
    assert e["usv_energy_wh"] == pytest.approx((20000 + 15000) / 3600)
    assert e["usv_mean_propulsion_w"] == pytest.approx(200.0)
    assert e["usv_propulsion_wh_per_km"] == pytest.approx(20000 / 3600 / 0.07)
    assert not any("energy" in m for m in rep["missing"])
    assert "energy.png" in rep["files"]["plots"] and (tmp_path / "out" / "energy.png").stat().st_size > 1000
    md = markdown(rep)
    assert e["usv_battery_wh"] == 5000.0 and e["usv_battery_left_pct"] == pytest.approx(90.0)  # the last sample
    assert "uuv_battery_left_pct" not in e  # no battery monitor recorded for it
    assert "## Energy" in md and "| USV | 70 | 5.6 | 4.2 | 9.7 | 200.0 | 79.4 | 5000 | 90.0 |" in md
    assert "| UUV | 100 | 2.2 | 1.7 | 3.9 | 80.0 | 22.2 | — | — |" in md
    assert "energy: UUV 4 Wh (propulsion 2) over 100 m, USV 10 Wh (propulsion 6) over 70 m" in summary_table(rep)


def truth_only_report(tmp_path) -> dict:
    """The report of a recording with 2 s of the UUV's ground truth and nothing else."""
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RecordingWriter(f)
        w.write_msg("sim/truth/uuv", truth("uuv", [0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 10.0))
        w.finish()
    return analyze_recording(str(path), str(tmp_path / "out"), plots=False)


def test_a_recording_without_energy_says_so(tmp_path):
    rep = truth_only_report(tmp_path)
    assert rep["energy"] == {}
    assert any("sim/energy" in m for m in rep["missing"])
    assert "## Energy" not in markdown(rep)
