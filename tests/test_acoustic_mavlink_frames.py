"""MAVLink frames over the acoustic link (coopnav.acoustic.mavlink_frames): frame boundaries, fragments of a
modem's frame size, reassembly in any order, and what a lost or malformed fragment does."""

import pytest

from coopnav.acoustic.mavlink_frames import (
    HEADER_BYTES,
    TIMEOUT_NS,
    Fragmenter,
    Reassembler,
    fill_frame_bytes,
    modem_frame_bytes,
    split_frames,
)  # fmt: skip
from coopnav.config import ScenarioMeta
from coopnav.mavlink import COMP_GCS, LINK_OPERATOR, SYSID_GCS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2

KEY = bytes(range(32))


def signed_command() -> bytes:
    gcs = MavlinkCodec(SYSID_GCS, COMP_GCS, KEY, LINK_OPERATOR)
    return gcs.pack(gcs.mav.command_long_encode(1, 1, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0))


def signed_ack() -> bytes:
    uuv = MavlinkCodec(1, 1, KEY, 0)
    return uuv.pack(uuv.mav.command_ack_encode(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, SYSID_GCS, COMP_GCS))


def test_frames_packed_together_split_at_their_boundaries():
    cmd, ack = signed_command(), signed_ack()
    assert (len(cmd), len(ack)) == (57, 35)  # 10 header + payload (trailing zeros cut) + 2 CRC + 13 signature
    unsigned = MavlinkCodec(1, 1, None, 0, require_signed=False)
    hb = unsigned.pack(unsigned.mav.heartbeat_encode(12, 0, 0, 0, 4))
    assert split_frames(cmd + hb + ack) == [cmd, hb, ack]
    assert split_frames(cmd + ack[:20]) == [cmd]  # a partial frame at the end
    assert split_frames(b"\x00junk" + cmd) == []  # bytes that are no frame end the list
    assert split_frames(b"") == []


@pytest.mark.parametrize(("frame_bytes", "sizes"), [(64, [59]), (32, [32, 29]), (20, [20, 20, 20, 5])])
def test_a_frame_crosses_in_fragments_of_the_modem_frame_size(frame_bytes, sizes):
    cmd = signed_command()
    fragments = Fragmenter(frame_bytes).fragments(cmd)
    assert [len(f) for f in fragments] == sizes
    assert sum(len(f) - HEADER_BYTES for f in fragments) == len(cmd)
    assert [f[1] for f in fragments] == [i << 4 | len(sizes) for i in range(len(sizes))]


def test_fragments_come_together_in_any_order_and_duplicates_are_ignored():
    cmd, ack = signed_command(), signed_ack()
    frag = Fragmenter(20)
    a, b = frag.fragments(cmd), frag.fragments(ack)
    assert a[0][0] == 0 and b[0][0] == 1  # the sender's frame numbers
    r = Reassembler(TIMEOUT_NS)
    assert (len(a), len(b)) == (4, 2)
    got = [r.add(f, t) for t, f in enumerate([a[3], b[1], a[0], a[0], b[0], a[2], a[1]])]
    assert [g for g in got if g is not None] == [ack, cmd]
    assert got[4] == ack and got[6] == cmd
    assert r.counters["fragment_duplicate"] == 1 and r.counters["frames"] == 2
    assert r.add(a[2], 8) is None and r.add(b[0], 9) is None  # the link's duplicates of completed frames
    assert r.counters["fragment_duplicate"] == 3 and r.counters["frame_incomplete"] == 0


def test_a_lost_fragment_loses_the_frame_and_its_rest_expires():
    cmd = signed_command()
    frag = Fragmenter(32)
    first = frag.fragments(cmd)
    r = Reassembler(timeout_ns=10_000_000_000)
    assert r.add(first[0], 0) is None  # the second is lost
    resent = frag.fragments(cmd)  # the ground station sends again: a new frame number
    assert r.add(resent[1], 11_000_000_000) is None
    assert r.counters["frame_incomplete"] == 1  # the first's fragment was dropped after 10 s
    assert r.add(resent[0], 11_500_000_000) == cmd


def test_malformed_fragments_are_counted_and_frame_numbers_wrap():
    r = Reassembler(TIMEOUT_NS)
    for bad in (b"", b"\x00", b"\x00\x10", b"\x00\x00abc", b"\x00\x22abc"):  # too short, count 0, index >= count
        assert r.add(bad, 0) is None
    assert r.counters["fragment_malformed"] == 5
    frag = Fragmenter(64)
    frag.number = 255
    assert frag.fragments(b"x" * 10)[0][0] == 255 and frag.fragments(b"y")[0][0] == 0
    with pytest.raises(ValueError, match="16 fragments"):
        Fragmenter(4).fragments(b"z" * 31)  # two bytes a fragment: 16 of them
    with pytest.raises(ValueError):
        Fragmenter(HEADER_BYTES)


def test_the_frame_size_defaults_to_the_scenario_link_profiles():
    assert [modem_frame_bytes(p) for p in ("ideal", "typical", "harsh")] == [1024, 64, 32]
    harsh = {"scenario": ScenarioMeta(link_profile="harsh")}
    assert fill_frame_bytes({}, harsh) == {"modem_frame_bytes": 32}
    assert fill_frame_bytes({"modem_frame_bytes": 48}, harsh) == {"modem_frame_bytes": 48}
    assert fill_frame_bytes({}, None) == {"modem_frame_bytes": 1024}


def signed_frame(payload_bytes: int) -> bytes:
    """A signed frame of a STATUSTEXT whose text fills payload_bytes - 1 (its trailing zeros are cut)."""
    uuv = MavlinkCodec(1, 1, KEY, 0)
    return uuv.pack(uuv.mav.statustext_encode(6, b"x" * (payload_bytes - 1)))


@pytest.mark.parametrize("frame_bytes", [20, 32, 64])
@pytest.mark.parametrize("payload_bytes", [9, 18, 30, 41, 43])
def test_with_a_parity_fragment_any_one_fragment_may_be_lost(frame_bytes, payload_bytes):
    frame = signed_frame(payload_bytes)
    fragments = Fragmenter(frame_bytes, parity=True).fragments(frame)
    plain = Fragmenter(frame_bytes).fragments(frame)
    if len(plain) == 1:
        assert fragments == plain  # nothing to protect: one fragment is sent once
        return
    assert fragments[:-1] == plain and len(fragments[-1]) == frame_bytes  # the parity last, a whole fragment
    assert fragments[-1][1] == 15 << 4 | len(plain)
    for lost in range(len(fragments)):  # each one lost in turn, the rest in reverse order
        r = Reassembler(TIMEOUT_NS)
        got = [r.add(f, 0) for k, f in reversed(list(enumerate(fragments))) if k != lost]
        assert [g for g in got if g is not None] == [frame], lost
        assert r.counters["frames_rebuilt"] == (0 if lost == len(fragments) - 1 else 1)
    r = Reassembler(TIMEOUT_NS)  # two lost: the frame is lost
    assert [r.add(f, 0) for f in fragments[2:]] == [None] * (len(fragments) - 2)


def test_a_parity_fragment_after_its_frame_is_counted_unneeded_and_a_lone_one_is_malformed():
    frame = signed_frame(41)  # 66 bytes: three 32-byte fragments and the parity
    fragments = Fragmenter(32, parity=True).fragments(frame)
    r = Reassembler(TIMEOUT_NS)
    assert [r.add(f, 0) for f in fragments] == [None, None, frame, None]
    assert r.counters["parity_unneeded"] == 1 and r.counters["fragment_duplicate"] == 0
    assert r.add(bytes((9, 15 << 4 | 1)) + b"abc", 0) is None  # parity of a one-fragment frame: none is sent
    assert r.counters["fragment_malformed"] == 1
    twice = Reassembler(TIMEOUT_NS)
    assert twice.add(fragments[3], 0) is None and twice.add(fragments[3], 1) is None
    assert twice.counters["fragment_duplicate"] == 1 and twice.add(fragments[0], 2) is None
    assert twice.add(fragments[2], 3) == frame  # fragment 1 rebuilt
