"""The lost-contact failsafe (services/uuv_autopilot/link_watch.py): nothing from the USV over the acoustic link
for link_loss_timeout_s of data time during a mission -> return or abort."""

import pytest
from pydantic import ValidationError

from coopnav.mavlink import mavlink2
from services.uuv_autopilot.config import AutopilotConfig
from services.uuv_autopilot.core import AutopilotCore
from services.uuv_autopilot.link_watch import LinkWatch
from tests.test_autopilot_return import nav_at, of_type
from tests.test_autopilot_world import GEO, KEY, started_core

R = mavlink2


def test_the_silence_counts_from_the_newest_aged_delivery_or_the_missions_start():
    watch = LinkWatch(AutopilotConfig(link_loss_timeout_s=20.0, link_age_s=5.0))
    assert watch.check(3.0, in_mission=False) is None and watch.since_s is None  # not counting before a mission
    assert watch.check(10.0, in_mission=True) is None and watch.since_s == 5.0  # the mission's first step, aged
    assert watch.check(29.9, True) is None
    assert watch.check(30.0, True).text == "no USV contact for 20 s: returning"  # never heard: from 5 s
    watch = LinkWatch(AutopilotConfig(link_loss_timeout_s=20.0, link_age_s=5.0))
    watch.check(10.0, True)
    for rx in (12.0, 8.0, 30.5):  # in any order; the last is not aged until 35.5
        watch.on_delivery(rx)
    assert watch.check(30.0, True) is None and watch.heard_s == 12.0
    assert watch.check(36.9, True) is None and watch.heard_s == 30.5
    assert watch.check(55.5, True).action == "return"  # 20 s of aged silence after 30.5
    assert watch.late == 0


def test_a_delivery_after_its_step_is_counted_late_and_taken():
    watch = LinkWatch(AutopilotConfig(link_loss_timeout_s=20.0, link_age_s=5.0, link_loss_action="abort"))
    watch.check(10.0, True)
    watch.check(30.0, True)  # looked up to 25 s
    watch.on_delivery(24.0)  # should have been in by then
    assert watch.late == 1 and watch.heard_s == 24.0
    loss = watch.check(49.0, True)
    assert loss.action == "abort" and loss.text == "no USV contact for 20 s: surfacing"
    with pytest.raises(ValidationError):
        AutopilotConfig(link_loss_action="hold")


def test_lost_contact_sends_the_uuv_home_from_its_mission_and_says_so():
    core, gcs = started_core(link_loss_timeout_s=30.0)
    core.on_nav(nav_at(0.0, 0.0, 0.0))
    core.control(0.0)  # home here, the mission begins
    for k in range(1, 60):  # a fix every second until 20 s, then silence
        if k <= 20:
            core.on_link_delivery(float(k))
        core.on_nav(nav_at(k, 0.5 * k, 0.0, 5.0))
        _, frames = core.control(float(k))
        if core.mode != "mission":
            break
    # the last delivery at 20 s; aged by 5 s, 30 s of silence at the step at 55 s
    assert core.mode == "return" and k == 55 and core.ret.reason == "link" and core.ret.target == "home"
    assert [m.text for m in of_type(gcs.parse(frames), "STATUSTEXT")] == ["no USV contact for 30 s: returning"]
    hb = of_type(gcs.parse(core.heartbeat_frames(55.0)), "HEARTBEAT")[0]
    assert hb.system_status == R.MAV_STATE_CRITICAL and core.status()["return_reason"] == "link"
    again = AutopilotCore(AutopilotConfig(link_loss_timeout_s=30.0), GEO, KEY)  # a restart keeps the watch
    again.restore(core.storage())
    again.on_nav(nav_at(55.1, 27.0, 0.0, 5.0))
    again.control(55.1)  # taken up at its first control step
    assert again.mode == "return" and (again.link_watch.heard_s, again.link_watch.since_s) == (20.0, -5.0)


def test_without_a_timeout_the_silence_does_nothing():
    core, gcs = started_core()
    assert not core.link_watch.enabled
    for k in range(0, 400, 10):
        core.on_nav(nav_at(float(k), 0.5 * k, 0.0, 5.0))
        core.control(float(k))
    assert core.mode == "mission" and core.status()["return_reason"] == ""
