"""The USV modem's MAVLink relay (services/usv_usbl/relay.py): only verified frames for the UUV go down, at
their stamp plus the relay latency; the UUV's answers come up whole."""

from coopnav.acoustic.mavlink_frames import TIMEOUT_NS, Fragmenter, Reassembler
from coopnav.mavlink import COMP_GCS, LINK_OPERATOR, SYSID_GCS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from services.usv_usbl.relay import MavlinkRelay

KEY = bytes(range(32))
S = 1_000_000_000


def gcs(key=KEY, signed=True) -> MavlinkCodec:
    return MavlinkCodec(SYSID_GCS, COMP_GCS, key if signed else None, LINK_OPERATOR, require_signed=False)


def rtl(codec: MavlinkCodec, target: int = 1) -> bytes:
    return codec.pack(codec.mav.command_long_encode(target, 1, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0))


def queued(relay: MavlinkRelay, data: bytes, stamp_ns: int, now_ns: int) -> int:
    """How many fragments relay.down() put into the modem's outbox."""
    before = len(relay.outbox)
    assert relay.down(data, stamp_ns, now_ns) == b""  # nothing for the ground station from the relay itself
    return len(relay.outbox) - before


def test_a_verified_frame_for_the_uuv_goes_down_byte_for_byte_at_its_stamp_plus_the_latency():
    relay = MavlinkRelay(KEY, 32, S // 2, TIMEOUT_NS)
    frame = rtl(gcs())
    assert relay.down(frame, 40 * S, 40 * S + S // 5) == b""
    handed = relay.release(40 * S + S // 5)
    assert [t for t, _ in handed] == [40 * S + S // 2] * 2 and all(len(f) <= 32 for _, f in handed)
    r = Reassembler(TIMEOUT_NS)
    assert [r.add(f, 0) for _, f in handed][-1] == frame
    # unstamped (a live ground station): from now; 1 s ahead it waits in the outbox until at most 0.5 s ahead
    relay.down(rtl(gcs()), 0, 50 * S)
    assert [t for t, _ in relay.release(50 * S)] == [50 * S + S // 2] * 2
    later = MavlinkRelay(KEY, 32, S, TIMEOUT_NS)
    later.down(rtl(gcs()), 0, 50 * S)
    assert later.release(50 * S) == [] and [t for t, _ in later.release(50 * S + S // 2)] == [51 * S] * 2
    # stamped too long ago: at once, counted
    relay.down(rtl(gcs()), 40 * S, 60 * S)
    assert [t for t, _ in relay.release(60 * S)] == [60 * S] * 2 and relay.all_counters()["relay_late"] == 2
    assert relay.counters["relayed_down"] == 3


def test_the_fragments_go_to_the_modem_one_per_frames_air_time():
    relay = MavlinkRelay(KEY, 32, S, TIMEOUT_NS, fragment_interval_ns=1_024_000_000)  # harsh: 32 B at 250 bit/s
    relay.down(rtl(gcs()), 10 * S, 10 * S)  # two fragments
    relay.down(rtl(gcs(), target=1) + b"", 10 * S + S // 10, 10 * S + S // 10)  # another two, just after
    handed = [t for now in range(100, 160) for t, _ in relay.release(now * S // 10)]
    assert handed == [11 * S + k * 1_024_000_000 for k in range(4)]  # at its due time, then one per air time
    assert relay.all_counters()["relay_late"] == 0


def test_forged_unsigned_or_not_for_the_uuv_frames_cost_no_channel_time():
    relay = MavlinkRelay(KEY, 64, 0, TIMEOUT_NS)
    for data in (rtl(gcs(key=bytes(32))), rtl(gcs(signed=False)), rtl(gcs(), target=2), rtl(gcs(), target=0)):
        assert queued(relay, data, S, S) == 0
    counters = relay.all_counters()
    assert counters["down:bad_signature"] == 1 and counters["down:unsigned"] == 1
    assert counters["relayed_down"] == 0


def test_the_uuvs_answer_comes_up_whole_and_only_from_the_uuv():
    relay = MavlinkRelay(KEY, 32, 0, TIMEOUT_NS)
    uuv, usv = MavlinkCodec(1, 1, KEY, 0), MavlinkCodec(2, 1, KEY, 0)
    ack = uuv.pack(uuv.mav.command_ack_encode(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, SYSID_GCS, COMP_GCS))
    up = Fragmenter(32)
    first, second = up.fragments(ack)
    assert relay.up(second, 10 * S) == b""
    assert relay.up(first, 11 * S) == ack
    impostor = usv.pack(usv.mav.command_ack_encode(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, SYSID_GCS, COMP_GCS))
    assert [relay.up(f, 12 * S) for f in up.fragments(impostor)][-1] == b""  # not the UUV's
    assert relay.counters["relayed_up"] == 1


def test_a_ground_stations_resends_within_resend_min_are_held_back_but_not_a_different_frame():
    relay = MavlinkRelay(KEY, 64, S, TIMEOUT_NS, resend_min_ns=5 * S)
    qgc = gcs()
    item = qgc.mav.mission_item_int_encode(1, 1, 3, 0, 16, 0, 1, 0, 0, 0, 0, 353_000_000, 1_294_000_000, 20.0, 0)
    relayed = [t / S for t in (round(k * 1.5 * S) for k in range(9)) if queued(relay, qgc.pack(item), t, t)]
    assert relayed == [0.0, 6.0, 12.0]  # QGroundControl's 1.5 s resends: one copy per 5 s of hand-over time
    assert relay.counters["relay_resend_held"] == 6

    def command(confirmation: int, param1: float = 0.0) -> bytes:
        return qgc.pack(qgc.mav.command_long_encode(1, 1, mav2.MAV_CMD_DO_PAUSE_CONTINUE, confirmation, param1,
                                                    0, 0, 0, 0, 0, float("nan")))  # fmt: skip

    assert queued(relay, command(0), 20 * S, 20 * S)
    assert queued(relay, command(1), 21 * S, 21 * S) == 0  # a resend (its confirmation counts up): held
    assert queued(relay, command(0, param1=1.0), 22 * S, 22 * S)  # continue after pause: another command
    assert queued(relay, command(2), 26 * S, 26 * S)  # 6 s after the first: goes again
    every = MavlinkRelay(KEY, 64, S, TIMEOUT_NS)  # resend_min 0: every copy
    assert all(queued(every, command(k), k * S, k * S) for k in range(3))


def test_with_parity_a_command_loses_any_one_of_its_fragments_and_the_uuv_answer_any_one_of_its():
    """Both ends with modem_parity: the relay's command in three fragments (two and the parity), each dropped in
    turn, reaches a real autopilot core whole; the core's answer in three, each dropped in turn, reaches the relay."""
    from tests.test_autopilot_return import nav_at
    from tests.test_autopilot_world import KEY as CORE_KEY
    from tests.test_autopilot_world import started_core

    for lost in range(3):
        relay = MavlinkRelay(CORE_KEY, 32, 0, TIMEOUT_NS, parity=True)
        relay.down(rtl(gcs(CORE_KEY)), S, S)
        down = [f for _, f in relay.release(S)]
        assert len(down) == 3 and down[2][1] >> 4 == 15  # the parity last
        core, _ = started_core(modem_frame_bytes=32, modem_parity=True, radio_max_depth_m=0.5)
        core.on_nav(nav_at(1.0, 0.0, 0.0, 20.0))
        for k, f in enumerate(down):
            if k != lost:
                core.acoustic.on_fragment(f, 1.0, None)
        core.on_nav(nav_at(10.0, 0.0, 0.0, 20.0))
        core.control(10.0)  # the command, whole, acted on at its age and answered (denied: no home yet)
        up = core.acoustic.take(10.0)
        assert len(up) == 3  # a 35-byte COMMAND_ACK: two fragments and the parity
        answers = [relay.up(f, 11 * S) for k, f in enumerate(up) if k != lost]
        (ack,) = [m for a in answers if a for m in MavlinkCodec(0, 0, CORE_KEY).parse(a)]
        assert ack.get_type() == "COMMAND_ACK" and ack.command == mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH
