"""`coopnav up` with two small batteries: the USV's reaches its cut-off first and goes dark (no sensor, no
thrust, no modem), the UUV hears nothing more from it and returns home (the lost-contact failsafe), then the
UUV's own battery cuts off on the way: its services fall silent, it floats up, and the run ends a fixed sim
time after that cut-off."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.test_mission_end_e2e import run_short_mission

BATTERY_WH = 3.0  # ~70 s of the short mission
USV_BATTERY_WH = 2.5  # ~25 s of following
LINK_LOSS_S = 15.0  # uuv_autopilot.link_loss_timeout_s
END_S = 30.0  # the run's end after the UUV's cut-off


@pytest.fixture(scope="module")
def dark_run(tmp_path_factory):
    return run_short_mission(tmp_path_factory.mktemp("cutoff"), [
        f"sim.uuv.power.battery_wh={BATTERY_WH}", f"sim.usv.power.battery_wh={USV_BATTERY_WH}",
        f"uuv_autopilot.link_loss_timeout_s={LINK_LOSS_S}", f"sim.end_after_mission_complete_s={END_S}"])  # fmt: skip


def test_the_run_ends_a_fixed_sim_time_after_the_uuvs_cutoff(dark_run):
    mcap = str(dark_run / "run.mcap")
    cut = [m.decode() for m in iter_records(mcap, {"uuv/failsafe"})]
    cut = [e for e in cut if e.reason == "battery_cutoff"]
    assert len(cut) == 1
    dark_ns = cut[0].header.stamp_ns
    assert 50e9 < dark_ns < 100e9
    energy = [m.decode() for m in iter_records(mcap, {"sim/energy/uuv"})]
    assert energy[-1].dark_ns == dark_ns
    assert (energy[-1].propulsion_energy_j + energy[-1].hotel_energy_j) / 3600 == pytest.approx(BATTERY_WH, abs=0.01)
    clock = [m.decode().sim_time_ns for m in iter_records(mcap, {"sim/clock"})]
    assert clock[-1] == dark_ns + round(END_S * 1e9)
    stops = [e.decode().detail for e in iter_records(mcap, {"sys/events"})]
    assert any("scenario complete (UUV battery cut off)" in d for d in stops), stops


def cutoff_ns(mcap: str, vehicle: str) -> int:
    (t,) = [e.header.stamp_ns for e in (m.decode() for m in iter_records(mcap, {f"{vehicle}/failsafe"}))
            if e.reason == "battery_cutoff"]  # fmt: skip
    return t


def test_the_uuv_returns_home_when_the_dark_usv_falls_silent(dark_run):
    mcap = str(dark_run / "run.mcap")
    usv_dark, uuv_dark = cutoff_ns(mcap, "usv"), cutoff_ns(mcap, "uuv")
    assert 10e9 < usv_dark < uuv_dark - (LINK_LOSS_S + 10.0) * 1e9  # the way home begins before the UUV is dark
    usv_keys = {"usv/sensors/gnss", "usv/sensors/ahrs", "usv/sensors/usbl", "usv/sensors/battery", "usv/cmd/thrusters",
                "usv/usbl/fix", "usv/link/tx"}  # fmt: skip
    last = {}
    for m in iter_records(mcap, usv_keys):
        last[m.key] = m.decode().header.stamp_ns
    assert set(last) == usv_keys and max(last.values()) <= usv_dark, last
    rx = [m.decode().header.stamp_ns for m in iter_records(mcap, {"uuv/link/rx"})]
    assert rx and max(rx) <= usv_dark + 3e9  # the last in flight (at most ~2 s of link delay)
    statuses = [m.decode() for m in iter_records(mcap, {"uuv/autopilot/status"})]
    returning = [s for s in statuses if s.mode == "return"]
    assert returning and {s.return_reason for s in returning} == {"link"}
    # the silence counted from the last delivery, aged link_age_s (5 s): the return within a status period after
    began = returning[0].header.stamp_ns
    assert max(rx) + (LINK_LOSS_S + 5.0) * 1e9 <= began <= max(rx) + (LINK_LOSS_S + 5.0 + 1.1) * 1e9
    texts = [m.decode() for m in iter_records(mcap, {"uuv/mavlink/out"})]
    assert any(b"no USV contact for 15 s: returning" in f.data for f in texts)
    dark = [t.decode() for t in iter_records(mcap, {"link/transmissions"})]
    assert any(t.fate == "dark" for t in dark if t.direction == "uuv_to_usv")  # its status to a dark USV
    assert all(t.fate == "dark" for t in dark if t.tx_ns > usv_dark)


def test_a_dark_uuv_sends_nothing_and_floats_up(dark_run):
    mcap = str(dark_run / "run.mcap")
    dark_ns = cutoff_ns(mcap, "uuv")
    uuv_keys = {"uuv/sensors/ahrs", "uuv/sensors/dvl", "uuv/sensors/depth", "uuv/sensors/mbes", "uuv/sensors/battery",
                "uuv/cmd/thrusters", "uuv/autopilot/status", "uuv/nav/ins/pose", "uuv/link/tx"}  # fmt: skip
    stamps: dict[str, list[int]] = {k: [] for k in uuv_keys}
    for m in iter_records(mcap, uuv_keys):
        stamps[m.key].append(m.decode().header.stamp_ns)
    for key, s in stamps.items():
        assert s, f"{key}: nothing before the cut-off either"
        assert max(s) <= dark_ns, f"{key} published at {max(s) / 1e9:.2f} s, after the cut-off at {dark_ns / 1e9:.2f} s"
    # the ground station hears no HEARTBEAT from a dark autopilot: the gateway's frames stop at the cut-off too
    frames = [m.decode().header.stamp_ns for m in iter_records(mcap, {"uuv/mavlink/out"})]
    assert frames and max(frames) <= dark_ns
    rows = [truth_samples(m.decode()) for m in iter_records(mcap, {"sim/truth/uuv"})]
    t = np.concatenate([r.t_ns for r in rows])
    z = np.concatenate([r.position[:, 2] for r in rows])
    k = np.searchsorted(t, dark_ns)
    # Submerged on its way home when it went dark; positively buoyant, it goes on up without thrust.
    assert z[k] > 2.0 and z[-1] < z[k] - 0.5
