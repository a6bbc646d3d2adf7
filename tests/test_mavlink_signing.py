"""MAVLink 2 signing: accepted, unsigned, wrong key, replayed, tampered, stale; malformed bytes."""

import os
import stat

import numpy as np
import pytest

from coopnav import mavlink
from coopnav.mavlink import MavlinkCodec, SigningKeyError, mavlink2

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def gcs(key=KEY, link_id=1, ts=None):
    return MavlinkCodec(255, 190, key, link_id, initial_timestamp=ts)


def vehicle():
    return MavlinkCodec(1, 1, KEY, 0)


def arm(codec):
    return codec.pack(codec.mav.command_long_encode(1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))


def test_signed_frame_is_accepted_and_decoded():
    rx = vehicle()
    (msg,) = rx.parse(arm(gcs()))
    assert msg.get_type() == "COMMAND_LONG" and msg.param1 == 1.0 and msg.get_srcSystem() == 255
    assert rx.counters["accepted"] == 1


def test_unsigned_frame_is_rejected_and_counted():
    rx = vehicle()
    plain = MavlinkCodec(255, 190, None, require_signed=False)
    assert rx.parse(arm(plain)) == []
    assert rx.counters["unsigned"] == 1 and rx.counters["accepted"] == 0


def test_wrong_key_is_rejected():
    rx = vehicle()
    assert rx.parse(arm(gcs(key=OTHER))) == []
    assert rx.counters["bad_signature"] == 1


def test_replayed_frame_is_rejected_but_fresh_frames_pass():
    rx, tx = vehicle(), gcs()
    frame = arm(tx)
    assert len(rx.parse(frame)) == 1
    assert rx.parse(frame) == []
    assert rx.counters["replayed"] == 1
    assert len(rx.parse(arm(tx))) == 1  # the next genuine frame has a newer timestamp


def _recompute_crc(buf: bytearray, msg_cls) -> None:
    """Rewrite the CRC after tampering, as a careful attacker would."""
    plen = buf[1]
    crc = mavlink2.x25crc(bytes(buf[1 : 10 + plen]) + bytes([msg_cls.crc_extra]))
    buf[10 + plen : 12 + plen] = crc.crc.to_bytes(2, "little")


def test_tampered_frames_are_rejected():
    rx, tx = vehicle(), gcs()
    frame = bytearray(arm(tx))
    frame[14] ^= 0x40  # a payload byte (param1)
    assert rx.parse(bytes(frame)) == []
    assert rx.counters["bad_data"] == 1  # CRC catches naive tampering
    _recompute_crc(frame, mavlink2.MAVLink_command_long_message)
    assert rx.parse(bytes(frame)) == []
    assert rx.counters["bad_signature"] == 1  # the signature catches the rest


def test_forged_future_timestamp_does_not_block_the_genuine_stream():
    rx, tx = vehicle(), gcs(ts=1000)
    forged = bytearray(arm(gcs(key=OTHER, ts=10**12)))  # same stream (link 1, 255/190), huge timestamp
    assert rx.parse(bytes(forged)) == []
    assert len(rx.parse(arm(tx))) == 1


def test_new_stream_far_behind_the_newest_is_stale():
    rx = vehicle()
    assert len(rx.parse(arm(gcs(link_id=1, ts=100_000_000)))) == 1
    assert rx.parse(arm(gcs(link_id=2, ts=100_000_000 - 7_000_000))) == []  # 70 s older
    assert rx.counters["stale"] == 1


def test_malformed_bytes_never_raise_and_parsing_recovers():
    rx, tx = vehicle(), gcs()
    rng = np.random.default_rng(3)
    good = arm(tx)
    for i in range(600):
        junk = rng.integers(0, 256, int(rng.integers(0, 120)), dtype=np.uint8).tobytes()
        if i % 3 == 0:
            junk = bytes([0xFD]) + junk  # looks like a v2 frame start
        if i % 5 == 0:
            junk = good[: int(rng.integers(1, len(good)))]  # truncated frame
        assert rx.parse(junk) == []
    assert sum(rx.counters[k] for k in ("bad_data", "truncated", "unknown", "unsigned")) > 0
    assert len(rx.parse(b"\x00\x01garbage" + arm(tx))) == 1  # garbage before a frame is skipped


def test_key_files(tmp_path):
    path = mavlink.write_key(tmp_path / "k.key", KEY)
    assert mavlink.load_key(str(path)) == KEY
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    with pytest.raises(SigningKeyError, match="already exists"):
        mavlink.write_key(path)
    (tmp_path / "bad.key").write_text("# comment\nzz\n")
    with pytest.raises(SigningKeyError, match="not hexadecimal"):
        mavlink.load_key(str(tmp_path / "bad.key"))
    (tmp_path / "short.key").write_text("abcd\n")
    with pytest.raises(SigningKeyError, match="2 bytes"):
        mavlink.load_key(str(tmp_path / "short.key"))
    with pytest.raises(SigningKeyError, match="keygen"):
        mavlink.load_key(str(tmp_path / "missing.key"))


def test_default_deployment_key_exists():
    assert len(mavlink.load_key("default")) == 32
