"""The gateway core's routing of UDP frames: by target system, and the UUV's through the USV's modem."""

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
