"""Each vehicle reports its battery monitor over MAVLink: SYS_STATUS and BATTERY_STATUS (coopnav/telemetry.py)."""

import math

import pytest

from coopnav.geoframe import TangentPlane
from coopnav.mavlink import MavlinkCodec, mavlink2
from coopnav.schemas import msgs
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.mavlink_side import UsvMavlink
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore

KEY = bytes(range(32))
GEO = TangentPlane((37.5, 129.5))
SAMPLE = msgs.BatterySample(voltage_v=27.31, current_a=5.42, consumed_wh=350.0, remaining_pct=75.0, capacity_wh=1400.0)


def messages(frames: bytes) -> dict:
    return {m.get_type(): m for m in MavlinkCodec(255, 190, KEY, 1).parse(frames)}


def check(got: dict) -> None:
    s, b = got["SYS_STATUS"], got["BATTERY_STATUS"]
    assert (s.voltage_battery, s.current_battery, s.battery_remaining) == (27310, 542, 75)
    assert s.onboard_control_sensors_present & mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
    assert b.voltages[0] == 27310 and b.current_battery == 542 and b.battery_remaining == 75
    assert b.energy_consumed == 350 * 36  # hJ
    assert b.current_consumed == round(350.0 / 27.31 * 1000)  # mAh at the present voltage


def test_the_uuv_autopilot_reports_its_battery():
    core = AutopilotCore(AutopilotConfig(), GEO, KEY)
    before = messages(core.heartbeat_frames(1.0))
    assert "BATTERY_STATUS" not in before
    assert (before["SYS_STATUS"].voltage_battery, before["SYS_STATUS"].battery_remaining) == (65535, -1)  # unknown
    assert core.on_battery(SAMPLE, 1.5)
    check(messages(core.heartbeat_frames(2.0)))
    bad = msgs.BatterySample(voltage_v=math.nan, current_a=1.0, consumed_wh=1.0, remaining_pct=50.0)
    assert not core.on_battery(bad, 2.5) and core.battery is SAMPLE


def test_the_usv_follower_reports_its_battery():
    core = FollowerCore(FollowerConfig())
    side = UsvMavlink(core, GEO, KEY, 2)
    assert "BATTERY_STATUS" not in messages(side.heartbeat_frames())
    core.on_battery(SAMPLE)
    check(messages(side.heartbeat_frames()))
    core.on_battery(msgs.BatterySample(voltage_v=50.0, current_a=math.inf, consumed_wh=1.0, remaining_pct=50.0))
    assert core.battery is SAMPLE and core.rejected_inputs == 1
    assert pytest.approx(messages(side.heartbeat_frames())["SYS_STATUS"].battery_remaining) == 75


def test_a_low_battery_aborts_the_mission_at_a_data_time_and_the_uuv_surfaces():
    """battery_abort_pct: the first sample under it, stamped t, aborts at the first control step at or after
    t + battery_age_s (the same step every run); the UUV surfaces and says why (STATUSTEXT)."""
    from tests.autonomy_world import flat_world
    from tests.test_autopilot_world import fly_on_battery, started_core

    core, gcs = started_core(battery_abort_pct=99.9)  # 1.4 Wh of the 1.4 kWh: ~45 s in
    samples, steps, texts = fly_on_battery(flat_world(seed=3), core, gcs, 120)
    low_at = next((t for t, s in samples if s.remaining_pct < 99.9), None)
    aborted_at = next((t for t, mode, _ in steps if mode == "abort"), None)
    depth = {round(t, 1): p[2] for t, _, p in steps}
    assert low_at is not None and 30.0 < low_at < 70.0
    assert aborted_at == pytest.approx(low_at + core.cfg.battery_age_s, abs=0.1 + 1e-9)
    assert len(texts) == 1 and texts[0].startswith("battery 99.") and "< 99.9 %: surfacing" in texts[0]
    assert depth[round(aborted_at + 40.0, 1)] < depth[round(aborted_at, 1)] - 2.0  # going up
    assert core.hold_ne is not None and core.mode == "abort"
