"""`coopnav up` with a UUV whose battery reaches its cut-off mid-mission: the vehicle goes dark (no sensor, no
thrust, no modem), its services fall silent, it rises, and the run ends a fixed sim time after the cut-off."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.conftest import ROOT, free_port
from tests.test_mission_end_e2e import short_mission_scenario

BATTERY_WH = 2.5  # ~60 s of the short mission
END_S = 30.0  # the run's end after the cut-off: the UUV's way from diving to rising


@pytest.fixture(scope="module")
def dark_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cutoff")
    out = tmp / "run"
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(short_mission_scenario(tmp)),
         "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze",
         "--set", f"sim.uuv.power.battery_wh={BATTERY_WH}", "--set", f"sim.end_after_mission_complete_s={END_S}"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    return out


def test_the_run_ends_a_fixed_sim_time_after_the_uuvs_cutoff(dark_run):
    mcap = str(dark_run / "run.mcap")
    cut = [m.decode() for m in iter_records(mcap, {"uuv/failsafe"})]
    cut = [e for e in cut if e.reason == "battery_cutoff"]
    assert len(cut) == 1
    dark_ns = cut[0].header.stamp_ns
    assert 40e9 < dark_ns < 90e9
    energy = [m.decode() for m in iter_records(mcap, {"sim/energy/uuv"})]
    assert energy[-1].dark_ns == dark_ns
    assert (energy[-1].propulsion_energy_j + energy[-1].hotel_energy_j) / 3600 == pytest.approx(BATTERY_WH, abs=0.01)
    clock = [m.decode().sim_time_ns for m in iter_records(mcap, {"sim/clock"})]
    assert clock[-1] == dark_ns + round(END_S * 1e9)
    stops = [e.decode().detail for e in iter_records(mcap, {"sys/events"})]
    assert any("scenario complete (UUV battery cut off)" in d for d in stops), stops


def test_a_dark_uuv_sends_nothing_and_rises(dark_run):
    mcap = str(dark_run / "run.mcap")
    dark_ns = next(m.decode().header.stamp_ns for m in iter_records(mcap, {"uuv/failsafe"})
                   if m.decode().reason == "battery_cutoff")  # fmt: skip
    uuv_keys = {"uuv/sensors/ahrs", "uuv/sensors/dvl", "uuv/sensors/depth", "uuv/sensors/mbes", "uuv/sensors/battery",
                "uuv/cmd/thrusters", "uuv/autopilot/status", "uuv/nav/ins/pose", "uuv/link/tx"}  # fmt: skip
    stamps: dict[str, list[int]] = {k: [] for k in uuv_keys}
    for m in iter_records(mcap, uuv_keys):
        stamps[m.key].append(m.decode().header.stamp_ns)
    for key, s in stamps.items():
        assert s, f"{key}: nothing before the cut-off either"
        assert max(s) <= dark_ns, f"{key} published at {max(s) / 1e9:.2f} s, after the cut-off at {dark_ns / 1e9:.2f} s"
    late = [t.decode() for t in iter_records(mcap, {"link/transmissions"})]
    assert all(t.fate == "dark" for t in late if t.tx_ns > dark_ns and t.direction == "uuv_to_usv")
    # the ground station hears no HEARTBEAT from a dark autopilot: the gateway's frames stop at the cut-off too
    frames = [m.decode().header.stamp_ns for m in iter_records(mcap, {"uuv/mavlink/out"})]
    assert frames and max(frames) <= dark_ns
    rows = [truth_samples(m.decode()) for m in iter_records(mcap, {"sim/truth/uuv"})]
    t = np.concatenate([r.t_ns for r in rows])
    z = np.concatenate([r.position[:, 2] for r in rows])
    vz = np.concatenate([r.velocity_map[:, 2] for r in rows])  # down
    k = np.searchsorted(t, dark_ns)
    # Submerged and diving when it went dark; positively buoyant, it stops sinking and starts to rise.
    assert z[k] > 3.0 and vz[k] > 0.05
    assert vz[-1] < 0.0 and int(np.argmax(z)) > k and z.max() - z[-1] > 0.05
