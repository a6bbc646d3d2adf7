"""Commands through the USV's modem (services/uuv_autopilot/acoustic_commands.py): a relayed frame is acted on
at the first control step acoustic_command_age_s after its delivery, and answered in fragments for the modem."""

import itertools

import numpy as np

from coopnav.acoustic.mavlink_frames import TIMEOUT_NS, Fragmenter, Reassembler
from coopnav.mavlink import COMP_GCS, LINK_OPERATOR, SYSID_GCS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.uuv_autopilot.stepper import ControlStepper
from tests.test_autopilot_return import nav_at
from tests.test_autopilot_world import KEY, started_core

R = mav2


FRAME_NUMBERS = itertools.count()  # the relay numbers the frames it sends


def relayed(codec: MavlinkCodec, command: int, param1: float = 0.0, confirmation: int = 0, frame_bytes: int = 64):
    frame = codec.pack(codec.mav.command_long_encode(1, 1, command, confirmation, param1, 0, 0, 0, 0, 0, 0))
    fragmenter = Fragmenter(frame_bytes)
    fragmenter.number = next(FRAME_NUMBERS) % 256
    return fragmenter.fragments(frame)


def answers(fragments: list[bytes], operator: MavlinkCodec) -> list:
    r = Reassembler(TIMEOUT_NS)
    frames = [f for f in (r.add(x, 0) for x in fragments) if f is not None]
    return [m for f in frames for m in operator.parse(f)]


def test_a_relayed_return_is_acted_on_at_the_step_its_age_after_delivery_and_acked_over_the_link():
    core, _ = started_core(modem_frame_bytes=32, acoustic_command_age_s=2.0)
    operator = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)
    first, second = relayed(operator, R.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame_bytes=32)
    modes, sent = [], []
    for k in range(0, 200):  # 10 Hz control steps
        t = k / 10
        if k == 100:
            core.acoustic.on_fragment(second, 9.95, core.last_t)  # the second fragment first
        if k == 101:
            core.acoustic.on_fragment(first, 10.03, core.last_t)  # complete at 10.03 s: due at 12.03 s
        core.on_nav(nav_at(t, 0.5 * t, 0.0, 5.0))
        core.control(t)
        modes.append(core.mode)
        sent.append(core.acoustic.take())
    turn = modes.index("return")
    assert turn == 121 and modes[120] == "mission"  # 12.1 s: the first step at or after 12.03 s
    assert [k for k, s in enumerate(sent) if s] == [121]
    (ack,) = answers(sent[121], operator)
    assert ack.get_type() == "COMMAND_ACK" and ack.command == R.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert ack.result == R.MAV_RESULT_ACCEPTED and ack.target_system == SYSID_GCS
    assert all(len(f) <= 32 for f in sent[121]) and core.ret.reason == "command" and core.acoustic.late == 0


def test_a_frame_after_its_step_is_taken_at_the_next_counted_late_and_a_resend_is_answered_again():
    core, _ = started_core(modem_frame_bytes=64)
    operator = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)
    core.on_nav(nav_at(0.0, 0.0, 0.0, 5.0))
    core.control(0.0)
    core.on_nav(nav_at(30.0, 10.0, 0.0, 5.0))
    core.control(30.0)
    (only,) = relayed(operator, R.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)
    core.acoustic.on_fragment(only, 27.0, core.last_t)  # due at 29 s, the step at 30 s is past
    assert core.acoustic.late == 1
    core.control(30.1)
    assert core.mode == "hold"
    assert answers(core.acoustic.take(), operator)[0].result == R.MAV_RESULT_ACCEPTED
    (resend,) = relayed(operator, R.MAV_CMD_DO_PAUSE_CONTINUE, 0.0, confirmation=1)  # its answer was lost
    core.acoustic.on_fragment(resend, 31.0, core.last_t)
    core.control(33.0)
    assert core.mode == "hold" and answers(core.acoustic.take(), operator)[0].result == R.MAV_RESULT_ACCEPTED
    forged = MavlinkCodec(SYSID_GCS, COMP_GCS, bytes(32), LINK_OPERATOR)
    (bad,) = relayed(forged, R.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
    core.acoustic.on_fragment(bad, 34.0, core.last_t)
    core.control(36.0)
    assert core.mode == "hold" and core.acoustic.take() == [] and core.codec.counters["bad_signature"] == 1


def test_the_stepper_hands_the_answers_to_the_modem_with_the_steps_command():
    core, _ = started_core(modem_frame_bytes=64, acoustic_command_age_s=0.5)
    stepper = ControlStepper(core)
    operator = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)
    out = []
    for k in range(30):
        if k == 10:
            core.acoustic.on_fragment(relayed(operator, R.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)[0], 1.0, core.last_t)
        out += stepper.on_dvl(round(k * 1e8), True, 20.0)  # releases the pose before it
        out += stepper.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.1 * k, 0.0, 5.0))
    with_answer = [c for c in out if c.acoustic]
    assert len(with_answer) == 1 and with_answer[0].sample_ns == round(1.5e9) + 1
    assert answers(list(with_answer[0].acoustic), operator)[0].command == R.MAV_CMD_DO_FLIGHTTERMINATION
    assert core.mode == "abort"


def test_the_radio_reaches_the_uuv_only_near_the_surface_when_a_depth_is_set():
    core, _ = started_core(radio_max_depth_m=0.5)
    assert core.radio_up  # no estimate yet: launched on the surface
    core.on_nav(nav_at(1.0, 0.0, 0.0, 0.3))
    assert core.radio_up
    core.on_nav(nav_at(2.0, 0.0, 0.0, 0.5))
    assert not core.radio_up  # the antenna under water
    idealised, _ = started_core()
    idealised.on_nav(nav_at(2.0, 0.0, 0.0, 80.0))
    assert idealised.radio_up


def _dive_and_surface(core) -> tuple[list, list]:
    """42 s at 10 Hz: on the surface until 15 s, then 20 m down, back up at 35 s; the control steps' commands and
    (sample time, the frames a ground station reads) of those that carried fragments: at 20 and 30 s only (not at
    10 s, the radio up, nor at 40 s)."""
    stepper = ControlStepper(core)
    ground = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)  # verifies the UUV's signature
    out = []
    for k in range(420):
        depth = 20.0 if 150 <= k < 350 else 0.2
        out += stepper.on_dvl(round(k * 1e8), True, 20.0)
        out += stepper.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.5 * k, 3.0, depth))
    sent = [(c.sample_ns, answers(list(c.acoustic), ground)) for c in out if c.acoustic]
    assert [t for t, _ in sent] == [round(20e9) + 1, round(30e9) + 1]
    return out, sent


def test_under_water_a_high_latency2_goes_up_the_modem_every_period_in_three_harsh_fragments_and_a_parity():
    from coopnav import high_latency
    from coopnav.geoframe import map_point
    from coopnav.schemas import msgs

    core, _ = started_core(modem_frame_bytes=32, radio_max_depth_m=0.5, acoustic_telemetry_period_s=10.0)
    core.on_battery(msgs.BatterySample(voltage_v=15.2, current_a=2.5, consumed_wh=10.0, remaining_pct=87.4), 0.0)
    out, sent = _dive_and_surface(core)
    assert sum(len(c.acoustic) for c in out) == 2 * 4  # 66 bytes: three 32-byte fragments and their parity
    plain, _ = started_core(modem_frame_bytes=32, radio_max_depth_m=0.5, modem_parity=False)
    assert sum(len(c.acoustic) for c in _dive_and_surface(plain)[0]) == 2 * 3  # (the full set: six)
    wp = core.executor.current
    for t, frames in sent:
        (report,) = frames
        assert report.get_type() == "HIGH_LATENCY2" and report.get_srcSystem() == 1
        beat = high_latency.heartbeat_fields(report)
        assert beat.type == R.MAV_TYPE_SUBMARINE and beat.custom_mode == 1  # mission
        assert beat.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED and beat.system_status == R.MAV_STATE_ACTIVE
        t_s, lat, lon, depth = high_latency.position(report)
        north, east = map_point(core.geo, lat, lon)
        assert abs(t_s - t / 1e9) < 1e-3  # the estimate's time (ms)
        assert abs(north - 0.5 * (t // 100_000_000)) < 0.01 and abs(east - 3.0) < 0.01 and depth == 20.0
        assert report.battery == 87 and report.wp_num == wp.seq and report.failure_flags == 0
        distance = np.hypot(wp.north_m - north, wp.east_m - east)
        assert abs(report.target_distance - distance / 10) <= 0.5  # decametres
    assert all(len(f) <= 32 for c in out for f in c.acoustic)


def test_under_water_the_heartbeat_battery_and_position_go_up_the_modem_every_period():
    from coopnav.geoframe import map_point

    core, _ = started_core(modem_frame_bytes=32, radio_max_depth_m=0.5, acoustic_telemetry_period_s=10.0,
                           acoustic_telemetry_format="full")  # fmt: skip
    out, sent = _dive_and_surface(core)
    for t, frames in sent:
        assert [m.get_type() for m in frames] == ["HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT"]
        heartbeat, _, position = frames
        assert heartbeat.type == R.MAV_TYPE_SUBMARINE and heartbeat.custom_mode == 1  # mission
        assert heartbeat.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED and heartbeat.get_srcSystem() == 1
        north, east = map_point(core.geo, position.lat / 1e7, position.lon / 1e7)
        assert abs(north - 0.5 * (t // 100_000_000)) < 0.01 and abs(east - 3.0) < 0.01
        assert position.relative_alt == -20_000
    assert all(len(f) <= 32 for c in out for f in c.acoustic)
    off, _ = started_core(radio_max_depth_m=0.5, acoustic_telemetry_period_s=None)
    quiet = ControlStepper(off)
    for k in range(300):
        quiet.on_dvl(round(k * 1e8), True, 20.0)
        assert not any(c.acoustic for c in quiet.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.0, 0.0, 20.0)))


def test_the_battery_goes_up_in_sys_status_under_water():
    from coopnav.schemas import msgs

    core, _ = started_core(radio_max_depth_m=0.5, acoustic_telemetry_format="full")
    core.on_battery(msgs.BatterySample(voltage_v=15.2, current_a=2.5, consumed_wh=10.0, remaining_pct=87.4), 1.0)
    core.on_nav(nav_at(2.0, 0.0, 0.0, 30.0))
    core.acoustic.telemetry(core.acoustic_telemetry(2.0))
    (_, sys_status, _) = answers(core.acoustic.take(), MavlinkCodec(0, 0, KEY))
    assert sys_status.battery_remaining == 87 and sys_status.voltage_battery == 15200
    core.on_nav(nav_at(3.0, 0.0, 0.0, 0.1))
    assert core.acoustic_telemetry(3.0) == b""  # the radio carries it on the surface


def _through_a_harsh_modem(commands) -> tuple[list[str], int]:
    """The control steps' fragments (and their status packets) through a lossless link with harsh's modem (250
    bit/s, a 2-packet queue): the frames the USV puts together, and the fragments its queue dropped."""
    from services.acoustic_link.core import LinkCore, Packet
    from services.acoustic_link.params import LinkParams

    link = LinkCore(LinkParams(bitrate_bps=250.0, queue_max=2, max_payload_bytes=32), seed=1, range_fn=lambda t: 0.0)
    seq = itertools.count()
    for c in commands:
        if c.status:
            link.submit("uuv_to_usv", Packet(next(seq), "uuv_status", len(c.status), c.next_sample_ns))
        for fragment in c.acoustic:
            link.submit("uuv_to_usv", Packet(next(seq), "mavlink", len(fragment), c.next_sample_ns, fragment))
    deliveries, records = link.advance(10**12)
    usv = Reassembler(TIMEOUT_NS)
    frames = [f for f in (usv.add(d.packet.payload, d.rx_ns) for d in deliveries if d.packet.kind == "mavlink") if f]
    types = [m.get_type() for f in frames for m in MavlinkCodec(0, 0, KEY).parse(f)]
    return types, sum(r.fate == "queue_drop" for r in records)


def _dive(core) -> list:
    stepper, out = ControlStepper(core), []
    for k in range(400):  # 40 s at 10 Hz, 20 m down from the first step: telemetry at 10, 20 and 30 s
        out += stepper.on_dvl(round(k * 1e8), True, 20.0)
        out += stepper.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.5 * k, 3.0, 20.0))
    return out


def test_the_telemetry_goes_to_the_modem_one_fragment_per_frame_air_time_and_so_gets_through_its_queue():
    cfg = dict(modem_frame_bytes=32, radio_max_depth_m=0.5, acoustic_telemetry_period_s=10.0,
               acoustic_telemetry_format="full", modem_parity=False)  # six fragments a period: the queue's test
    paced, _ = started_core(**cfg, modem_bitrate_bps=250.0)
    assert paced.acoustic.fragment_interval_s == 32 * 8 / 250.0  # 1.024 s
    out = _dive(paced)
    handed = [c.sample_ns / 1e9 for c in out for _ in c.acoustic]
    assert len(handed) == 18  # three periods of HEARTBEAT, SYS_STATUS and GLOBAL_POSITION_INT: 2 fragments each
    assert min(np.diff(handed)) > 0.95 and 5 * 1.024 <= handed[5] - handed[0] < 6.5  # the air time's rate, no slower
    types, dropped = _through_a_harsh_modem(out)
    assert dropped == 0 and types == ["HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT"] * 3
    at_once, _ = started_core(**cfg, modem_bitrate_bps=0.0)  # all six with their step's command, as before
    types, dropped = _through_a_harsh_modem(_dive(at_once))
    assert dropped >= 9 and len(types) <= 3  # the queue took two of each six: at most one frame a period whole


def test_a_report_supersedes_the_one_waiting_whole_but_not_one_already_going():
    core, _ = started_core(modem_frame_bytes=32, modem_bitrate_bps=250.0, radio_max_depth_m=0.5,
                           acoustic_telemetry_format="full", modem_parity=False)  # fmt: skip
    core.on_nav(nav_at(2.0, 0.0, 0.0, 30.0))
    for k in range(12):  # 12 reports of 6 fragments handed in at once: the last is the one that counts
        core.acoustic.telemetry(core.acoustic_telemetry(2.0 + k))
    assert core.acoustic.telemetry_superseded == 11 and core.acoustic.outbox_drops == 0
    first = core.acoustic.take(3.0)  # one fragment of the 12th report goes
    core.acoustic.telemetry(core.acoustic_telemetry(20.0))  # the 12th is going: it ends first, then the 13th
    assert core.acoustic.telemetry_superseded == 11
    taken = first + [f for t in range(30) for f in core.acoustic.take(4.1 + t * 1.1)]
    usv = Reassembler(TIMEOUT_NS)
    frames = [f for f in (usv.add(x, 0) for x in taken) if f]
    assert len(taken) == 12 and len(frames) == 6  # two whole reports of three frames, no fragment astray
    kinds = [m.get_type() for f in frames for m in MavlinkCodec(0, 0, KEY).parse(f)]
    assert kinds == ["HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT"] * 2


def test_a_full_outbox_drops_whole_frames_the_oldest_telemetry_first_never_one_going():
    core, _ = started_core(modem_frame_bytes=32, modem_bitrate_bps=250.0, modem_parity=False)
    uuv = MavlinkCodec(1, 1, KEY, 4)
    texts = [uuv.pack(uuv.mav.statustext_encode(6, f"answer {k:02d}".ljust(40).encode())) for k in range(30)]
    core.acoustic.answer(texts[0])  # 3 fragments (62 bytes signed in 32-byte frames)
    going = core.acoustic.take(1.0)  # its first fragment has gone
    core.acoustic.telemetry(texts[1])  # stands in for a report: 3 fragments
    for text in texts[2:24]:  # 22 answers more: 2 + 3 + 66 = 71 fragments > 64
        core.acoustic.answer(text)
    assert core.acoustic.outbox_drops == 9  # the report, then the two oldest answers not going: whole, 3 each
    taken = going + [f for t in range(100) for f in core.acoustic.take(2.1 + t * 1.1)]
    usv = Reassembler(TIMEOUT_NS)
    frames = [f for f in (usv.add(x, 0) for x in taken) if f]
    assert len(taken) == 3 + 60 and len(frames) == 21  # every fragment that went is part of a whole frame
    said = [m.text.strip() for f in frames for m in MavlinkCodec(0, 0, KEY).parse(f)]
    assert said == ["answer 00"] + [f"answer {k:02d}" for k in range(4, 24)]


def _harsh_core_at_depth():
    core, _ = started_core(modem_frame_bytes=32, modem_bitrate_bps=250.0, radio_max_depth_m=0.5,
                           acoustic_command_age_s=0.5, acoustic_telemetry_period_s=10.0)  # fmt: skip
    return core, ControlStepper(core), MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)


def _relayed_frame(operator: MavlinkCodec, msg) -> list[bytes]:
    fragmenter = Fragmenter(32)
    fragmenter.number = next(FRAME_NUMBERS) % 256
    return fragmenter.fragments(operator.pack(msg))


def test_a_parameter_list_through_the_modem_streams_every_value_without_a_drop_answers_first_values_of_now():
    """33 PARAM_VALUE are 99 fragments on `harsh` (three each with the parity): more than the outbox holds. They go
    one frame at a time as the modem takes them, each signed as it goes (the ground station's replay window
    accepts all), behind the answers (a later command's ACK overtakes them) and the reports; a value set while
    the list goes is sent as it is by then."""
    core, stepper, operator = _harsh_core_at_depth()
    mav = operator.mav
    sends = {20: _relayed_frame(operator, mav.param_request_list_encode(1, 1)),
             300: _relayed_frame(operator, mav.command_long_encode(1, 1, R.MAV_CMD_REQUEST_MESSAGE, 0,
                                                                      R.MAVLINK_MSG_ID_HIGH_LATENCY2, 0, 0, 0, 0, 0, 0)),
             400: _relayed_frame(operator, mav.param_set_encode(1, 1, b"WP_RADIUS", 4.5, R.MAV_PARAM_TYPE_REAL32))}
    heard, usv = [], Reassembler(TIMEOUT_NS)
    for k in range(2500):  # 250 s at 10 Hz, 20 m down
        for fragment in sends.get(k, []):
            core.acoustic.on_fragment(fragment, k / 10, core.last_t)
        steps = stepper.on_dvl(round(k * 1e8), True, 20.0)
        for c in steps + stepper.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.5 * k, 3.0, 20.0)):
            frames = [f for f in (usv.add(x, 0) for x in c.acoustic) if f is not None]
            heard += [(k / 10, m) for f in frames for m in operator.parse(f)]  # signatures checked
    assert core.acoustic.outbox_drops == 0 and core.acoustic.streaming == 0
    values = [(t, m) for t, m in heard if m.get_type() == "PARAM_VALUE"]
    assert [m.param_index for _, m in values if m.param_id != "WP_RADIUS"] == [i for i in range(33) if i != 1]
    assert operator.counters["bad_signature"] == 0 and all(m.param_count == 33 for _, m in values)
    ack = next(t for t, m in heard if m.get_type() == "COMMAND_ACK")
    assert values[0][0] < ack < values[-1][0]  # the ACK went in the middle of the list
    radius = [(t, m.param_value) for t, m in values if m.param_id == "WP_RADIUS"]
    assert len(radius) == 2 and radius[0][1] != 4.5 and radius[1][1] == 4.5  # listed before the set; its answer
    assert len(values) == 34 and 90 < values[-1][0] - values[0][0] < 200  # ~1 s a fragment, reports between


def test_a_parameter_list_request_while_the_list_goes_is_refused_and_one_after_it_starts_another():
    """Through the modem a ground station resends its request long before a list can have come up: restarting the
    list at each resend would never let one finish."""
    core, stepper, operator = _harsh_core_at_depth()
    request = operator.mav.param_request_list_encode(1, 1)
    indices, usv = [], Reassembler(TIMEOUT_NS)
    for k in range(5000):
        if k in (20, 150, 2500):  # a resend 13 s after the first; another request once the list is up
            for fragment in _relayed_frame(operator, request):
                core.acoustic.on_fragment(fragment, k / 10, core.last_t)
        steps = stepper.on_dvl(round(k * 1e8), True, 20.0)
        for c in steps + stepper.on_pose(round(k * 1e8) + 1, nav_at(k / 10, 0.5 * k, 3.0, 20.0)):
            frames = [f for f in (usv.add(x, 0) for x in c.acoustic) if f is not None]
            indices += [m.param_index for f in frames for m in operator.parse(f) if m.get_type() == "PARAM_VALUE"]
    assert indices == list(range(33)) * 2 and core.acoustic.stream_repeats == 1
