"""USBL fix payload codec: size, round trip within the documented quantisation bounds, rejection."""

import math

import numpy as np
import pytest

from coopnav.acoustic import usbl_fix
from coopnav.acoustic.usbl_fix import SIZE, UsblFixPayload, decode, encode


def random_cov(rng, scale):
    a = rng.normal(size=(3, 3)) * scale
    return a @ a.T + np.eye(3) * (0.01 * scale) ** 2


def test_size_fits_a_modem_frame():
    assert SIZE == 30 <= 32
    assert len(encode(UsblFixPayload(1_000_000_000, 5, [1.0, 2.0, 3.0], np.eye(3)))) == SIZE


@pytest.mark.parametrize("scale", [0.005, 0.05, 0.5, 5.0])
def test_round_trip_within_quantisation_bounds(scale):
    rng = np.random.default_rng(42)
    for _ in range(200):
        fix = UsblFixPayload(
            sample_ns=int(rng.integers(0, 3_600_000_000_000)),
            ping_id=int(rng.integers(0, 100_000)),
            position=rng.uniform(-3000, 3000, 3) * [1, 1, 0.05],
            covariance=random_cov(rng, scale),
        )
        out = decode(encode(fix))
        assert abs(out.sample_ns - fix.sample_ns) <= 500_000  # ±0.5 ms
        assert out.ping_id == fix.ping_id % 65536
        assert np.all(np.abs(out.position - fix.position) <= 0.0005 + 1e-12)  # ±0.5 mm
        sig_in, sig_out = np.sqrt(np.diag(fix.covariance)), np.sqrt(np.diag(out.covariance))
        assert np.all(np.abs(sig_out - sig_in) <= sig_in * usbl_fix.sigma_relative_bound())
        rho_in = fix.covariance / np.outer(sig_in, sig_in)
        rho_out = out.covariance / np.outer(sig_out, sig_out)
        if np.linalg.eigvalsh(rho_in).min() > 0.02:  # not near-singular: no PD shrinking applies
            assert np.all(np.abs(rho_out - rho_in) <= 0.5 / 127 + 1e-9)
        assert np.linalg.eigvalsh(out.covariance).min() > 0  # always usable as a Gaussian


def test_near_singular_covariance_decodes_positive_definite():
    # A fix whose error is almost all along one direction (range error at a long baseline).
    d = np.array([0.6, 0.7, 0.39])
    d /= np.linalg.norm(d)
    cov = 0.67**2 * np.outer(d, d) + 1e-6 * np.eye(3)
    out = decode(encode(UsblFixPayload(0, 0, [0, 0, 50], cov)))
    assert np.linalg.eigvalsh(out.covariance).min() > 0
    # Variances are kept; only correlations shrink.
    assert np.allclose(np.diag(out.covariance), np.diag(cov), rtol=2e-3)


def test_known_bytes():
    fix = UsblFixPayload(12_345_000_000, 0x1234, [1.0, -2.0, 30.5], np.diag([0.25, 0.25, 1.0]))
    b = encode(fix)
    assert b[0] == 0x11
    assert int.from_bytes(b[1:5], "big") == 12_345
    assert int.from_bytes(b[5:7], "big") == 0x1234
    assert int.from_bytes(b[7:11], "big", signed=True) == 1000
    assert int.from_bytes(b[11:15], "big", signed=True) == -2000
    assert int.from_bytes(b[15:19], "big", signed=True) == 30500
    assert np.frombuffer(b[19:25], dtype=">f2").tolist() == [0.5, 0.5, 1.0]
    assert b[25:28] == b"\x00\x00\x00"
    assert int.from_bytes(b[28:30], "big") == usbl_fix.crc16(b[:28])


def test_decode_rejects_bad_frames():
    good = encode(UsblFixPayload(1_000_000, 1, [1, 2, 3], np.eye(3)))
    with pytest.raises(ValueError, match="bytes"):
        decode(good[:-1])
    with pytest.raises(ValueError, match="bytes"):
        decode(good + b"\x00")
    assert len(good) == SIZE
    assert_every_flipped_byte_is_refused(good, 0x04)
    wrong_version = bytearray(good)
    wrong_version[0] = 0x41  # version 4: none such (0x21 and 0x31 are versions 2 and 3, whose frames are longer)
    wrong_version[28:30] = usbl_fix.crc16(bytes(wrong_version[:28])).to_bytes(2, "big")
    with pytest.raises(ValueError, match="version"):
        decode(bytes(wrong_version))


def assert_every_flipped_byte_is_refused(good: bytes, mask: int) -> None:
    """Any byte of a frame with the bits of `mask` flipped is caught (by the CRC, or the version/kind check)."""
    for i in range(len(good)):
        bad = bytearray(good)
        bad[i] ^= mask
        with pytest.raises(ValueError):
            decode(bytes(bad))


def test_version_2_carries_the_line_of_sight_within_5_cm():
    rng = np.random.default_rng(3)
    for _ in range(200):
        los = rng.uniform(-3000, 3000, 3)
        fix = UsblFixPayload(int(rng.integers(0, 10**12)), 7, rng.uniform(-500, 500, 3), random_cov(rng, 0.1), los)
        b = encode(fix)
        assert len(b) == usbl_fix.SIZE_LOS == 36 <= 64  # the typical link's frame, not harsh's 32 B
        assert b[0] == 0x21
        out = decode(b)
        assert np.all(np.abs(out.line_of_sight - los) <= 0.05 + 1e-9)
        v1 = decode(encode(UsblFixPayload(fix.sample_ns, 7, fix.position, fix.covariance)))
        # The rest decodes exactly as version 1 does.
        assert out.sample_ns == v1.sample_ns and np.array_equal(out.position, v1.position)
        assert np.array_equal(out.covariance, v1.covariance) and v1.line_of_sight is None
    good = encode(UsblFixPayload(1_000_000, 1, [1, 2, 3], np.eye(3), [30.0, -40.0, 20.0]))
    assert int.from_bytes(good[28:30], "big", signed=True) == 300
    assert int.from_bytes(good[30:32], "big", signed=True) == -400
    assert int.from_bytes(good[34:36], "big") == usbl_fix.crc16(good[:34])
    assert_every_flipped_byte_is_refused(good, 0x04)
    with pytest.raises(ValueError, match="bytes"):
        decode(good[:30])
    with pytest.raises(ValueError, match="line of sight"):
        encode(UsblFixPayload(0, 0, [0, 0, 0], np.eye(3), [3300.0, 0, 0]))
    with pytest.raises(ValueError, match="line of sight"):
        encode(UsblFixPayload(0, 0, [0, 0, 0], np.eye(3), [np.nan, 0, 0]))


def test_version_3_carries_the_transceiver_attitude_within_0_05_mrad():
    rng = np.random.default_rng(4)
    for _ in range(200):
        los, rpy = rng.uniform(-3000, 3000, 3), rng.uniform([-0.5, -0.5, -9.0], [0.5, 0.5, 9.0])
        fix = UsblFixPayload(int(rng.integers(0, 10**12)), 9, rng.uniform(-500, 500, 3), random_cov(rng, 0.1), los, rpy)
        b = encode(fix)
        assert len(b) == usbl_fix.SIZE_ATTITUDE == 42 <= 64  # still the typical link's frame
        assert b[0] == 0x31
        out = decode(b)
        assert np.all(np.abs(out.transceiver_rpy[:2] - rpy[:2]) <= 0.5e-4 + 1e-12)
        assert abs(math.remainder(out.transceiver_rpy[2] - rpy[2], 2 * math.pi)) <= 0.5e-4 + 1e-12  # yaw wrapped
        v2 = decode(encode(UsblFixPayload(fix.sample_ns, 9, fix.position, fix.covariance, los)))
        assert np.array_equal(out.line_of_sight, v2.line_of_sight) and np.array_equal(out.position, v2.position)
        assert np.array_equal(out.covariance, v2.covariance) and v2.transceiver_rpy is None
    good = encode(UsblFixPayload(1_000_000, 1, [1, 2, 3], np.eye(3), [30.0, -40.0, 20.0], [0.01, -0.02, 3.0]))
    assert [int.from_bytes(good[i:i + 2], "big", signed=True) for i in (34, 36, 38)] == [100, -200, 30000]
    assert int.from_bytes(good[40:42], "big") == usbl_fix.crc16(good[:40])
    assert_every_flipped_byte_is_refused(good, 0x10)
    with pytest.raises(ValueError, match="bytes"):
        decode(good[:36])
    with pytest.raises(ValueError, match="transceiver"):
        encode(UsblFixPayload(0, 0, [0, 0, 0], np.eye(3), [1.0, 0, 0], [np.nan, 0, 0]))
    with pytest.raises(ValueError, match="line of sight"):
        UsblFixPayload(0, 0, [0, 0, 0], np.eye(3), None, [0.0, 0, 0])


def test_encode_rejects_unrepresentable():
    with pytest.raises(ValueError):
        encode(UsblFixPayload(0, 0, [np.nan, 0, 0], np.eye(3)))
    with pytest.raises(ValueError):
        encode(UsblFixPayload(2**32 * 1_000_000, 0, [0, 0, 0], np.eye(3)))
    with pytest.raises(ValueError):
        encode(UsblFixPayload(0, 0, [0, 0, 0], np.diag([1.0, -1.0, 1.0])))
