"""The gateway core's routing of UDP frames: by target system, and the UUV's through the USV's modem."""

import numpy as np

from coopnav.mavlink import COMP_GCS, SYSID_GCS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.mavlink_gateway.core import GatewayCore

KEY = bytes(range(32))


def frames_for(*targets: int) -> bytes:
    qgc = MavlinkCodec(SYSID_GCS, COMP_GCS, None, require_signed=False)  # QGroundControl signs nothing
    return b"".join(qgc.pack(qgc.mav.command_long_encode(t, 1, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0))
                    for t in targets)  # fmt: skip


def targets_in(data: bytes) -> list[int]:
    return [m.target_system for m in MavlinkCodec(0, 0, KEY).parse(data)]


def test_frames_go_to_their_vehicle_or_the_uuvs_to_the_usv_for_its_modem():
    direct = GatewayCore(KEY, ["uuv", "usv"], True, 4.0)
    out = direct.udp_to_vehicles(frames_for(1, 2, 0))
    assert {k: targets_in(v) for k, v in out.items()} == {"uuv": [1, 0], "usv": [2, 0]}
    relayed = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=True)
    out = relayed.udp_to_vehicles(frames_for(1, 2, 0))
    assert {k: targets_in(v) for k, v in out.items()} == {"usv": [1, 2, 0]}  # still addressed to the UUV; re-signed
    assert relayed.counters["to_vehicle"] == 3


def test_the_uuvs_relayed_answers_pass_on_their_own_signing_stream():
    core = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=True)
    telemetry = MavlinkCodec(1, 1, KEY, 0)
    acoustic = MavlinkCodec(1, 1, KEY, 4, initial_timestamp=telemetry.mav.signing.timestamp - 1000)  # 10 ms older
    hb = telemetry.pack(telemetry.mav.heartbeat_encode(12, 0, 0, 0, 4))
    ack = acoustic.pack(acoustic.mav.command_ack_encode(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, SYSID_GCS, COMP_GCS))
    assert core.vehicle_to_udp("uuv", hb, 0.0) == hb
    assert core.vehicle_to_udp("uuv", ack, 0.1) == ack  # signed before the heartbeat, on link 4: not a replay
    same_stream = MavlinkCodec(1, 1, KEY, 0, initial_timestamp=telemetry.mav.signing.timestamp - 1000)
    late = same_stream.pack(same_stream.mav.command_ack_encode(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 255, 190))
    assert core.vehicle_to_udp("uuv", late, 0.2) == b""  # what one stream for both would do
    assert core.rejected()["replayed"] == 1


def _heartbeats(data: bytes) -> list:
    return [m for m in MavlinkCodec(0, 0, KEY).parse(data) if m.get_type() == "HEARTBEAT"]  # signature checked


def test_the_uuvs_heartbeat_heard_up_the_modem_is_held_at_one_hertz_for_the_ground_station():
    core = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=True, heartbeat_hold_s=30.0)
    uuv = MavlinkCodec(1, 1, KEY, 4)
    mission_mode = uuv.pack(uuv.mav.heartbeat_encode(12, 0, 129, 1, 4))
    assert core.held_heartbeat(0.0) == b""  # nothing heard yet
    sent = [0.0] if core.vehicle_to_udp("uuv", mission_mode, 0.0, via_modem=True) == mission_mode else []
    t = 0.0
    while t < 40.0:  # the gateway's loop, every 20 ms; the UUV's next acoustic heartbeat at 10 s, then none
        t = round(t + 0.02, 2)
        if t == 10.0:
            assert core.vehicle_to_udp("uuv", uuv.pack(uuv.mav.heartbeat_encode(12, 0, 129, 5, 4)), t, via_modem=True)
            sent.append(t)
        held = _heartbeats(core.held_heartbeat(t))
        if held:
            (hb,) = held
            assert (hb.get_srcSystem(), hb.type, hb.base_mode, hb.system_status) == (1, 12, 129, 4)
            assert hb.custom_mode == (1 if t < 10.0 else 5)  # the last one heard: its mode
            sent.append(t)
    gaps = np.diff(sent)
    assert gaps.max() <= 1.0 + 1e-9  # QGroundControl keeps the vehicle (3.5 s)
    assert 39.0 <= sent[-1] <= 40.0  # held for 30 s after the last one heard (10 s), then the silence shows
    assert core.counters["heartbeats_held"] == len(sent) - 2


def test_a_heartbeat_by_radio_ends_the_hold_and_without_the_modem_path_nothing_is_held():
    core = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=True, heartbeat_hold_s=30.0)
    modem, radio = MavlinkCodec(1, 1, KEY, 4), MavlinkCodec(1, 1, KEY, 0)
    core.vehicle_to_udp("uuv", modem.pack(modem.mav.heartbeat_encode(12, 0, 129, 1, 4)), 0.0, via_modem=True)
    assert _heartbeats(core.held_heartbeat(1.0))
    core.vehicle_to_udp("uuv", radio.pack(radio.mav.heartbeat_encode(12, 0, 129, 1, 4)), 1.5)  # surfaced
    assert [core.held_heartbeat(t) for t in (2.6, 5.0, 9.0)] == [b""] * 3
    direct = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=False, heartbeat_hold_s=30.0)
    direct.vehicle_to_udp("uuv", modem.pack(modem.mav.heartbeat_encode(12, 0, 129, 1, 4)), 0.0, via_modem=True)
    assert direct.held_heartbeat(1.0) == b""


def test_a_high_latency2_up_the_modem_passes_to_the_ground_station_and_is_held_as_the_heartbeat_it_stands_for():
    from coopnav import high_latency
    from coopnav.geoframe import TangentPlane
    from coopnav.telemetry import VehicleState

    core = GatewayCore(KEY, ["uuv", "usv"], True, 4.0, uuv_via_usv=True, heartbeat_hold_s=30.0)
    uuv = MavlinkCodec(1, 1, KEY, 6)
    state = VehicleState(100.0, 10.0, 20.0, 30.0, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    report = uuv.pack(high_latency.high_latency2(
        uuv.mav, state, TangentPlane((39.5, 2.6)), mav_type=12, base_mode=217, custom_mode=1, system_status=4,
        wp_num=2, target=None, speed_sp_mps=1.0, battery_pct=80.0, failure_flags=0,
    ))  # fmt: skip
    assert core.vehicle_to_udp("uuv", report, 0.0, via_modem=True) == report  # QGroundControl takes it as a heartbeat
    assert core.held_heartbeat(0.5) == b""  # within the second
    (hb,) = _heartbeats(core.held_heartbeat(1.0))
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type, hb.base_mode, hb.custom_mode, hb.system_status) == (
        1, 1, 12, 217, 1, 4)  # fmt: skip
    assert core.vehicle_to_udp("uuv", uuv.pack(uuv.mav.high_latency2_encode(*[0] * 27)), 0.1, via_modem=True) == b""
    assert core.counters["throttled"] == 1  # at most telemetry_max_hz, like the other telemetry


def test_the_modem_link_is_one_or_the_other_for_the_uuv_in_one_line():
    import pytest

    from coopnav.config import ConfigError, build_config, load_scenario
    from services.mavlink_gateway.config import GatewayConfig

    sc = load_scenario("paper-high")
    cfg = build_config(GatewayConfig, sc, "mavlink_gateway", ["uuv_modem_udp_target=127.0.0.1:14551"])
    assert cfg.modem_link and not cfg.uuv_via_usv
    live = load_scenario("qgc-live")  # the ready scenario for QGroundControl: the modem link on 14551, real time
    assert build_config(GatewayConfig, live, "mavlink_gateway").uuv_modem_udp_target == "127.0.0.1:14551"
    assert (live.scenario.speed, live.scenario.link_profile) == ("1", "typical")
    for sets, why in ((["uuv_via_usv=true"], "choose one"), (["vehicles=[\"usv\"]"], "needs \"uuv\" in vehicles"),
                      ([], "expected HOST:PORT"), (["allow_remote=false"], "not loopback")):  # fmt: skip
        target = "localhost:x" if why == "expected HOST:PORT" else "10.0.0.7:14551" if why == "not loopback" else "127.0.0.1:1"
        with pytest.raises(ConfigError, match=why) as e:
            build_config(GatewayConfig, sc, "mavlink_gateway", [f"uuv_modem_udp_target={target}", *sets])
        assert "\n" not in str(e.value).strip()
