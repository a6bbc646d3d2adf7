"""Compact binary acoustic payload of one USBL fix (AcousticPacket kind "usbl_fix").

A USBL fix is the UUV *transponder* position in the map frame (local NED) with
its 3x3 covariance, measured by the USV at the ping time. It crosses the
acoustic link in 30 bytes — the size of a real modem frame (COLA2's surface
packet is 37 bytes; an EvoLogics/WHOI micro-modem frame is 32).

Byte layout (version 1; big-endian / network order; offsets in bytes):

| off | size | type     | field                                                   |
|-----|------|----------|---------------------------------------------------------|
|  0  |  1   | uint8    | `version << 4 \\| kind` = 0x11 (version 1, kind 1 = fix) |
|  1  |  4   | uint32   | measurement (ping) time, sim time, ms                   |
|  5  |  2   | uint16   | ping id, modulo 65536                                   |
|  7  |  4   | int32    | north, mm (map frame)                                   |
| 11  |  4   | int32    | east, mm                                                |
| 15  |  4   | int32    | down, mm                                                |
| 19  |  2   | float16  | sigma north, m (IEEE 754 binary16)                      |
| 21  |  2   | float16  | sigma east, m                                           |
| 23  |  2   | float16  | sigma down, m                                           |
| 25  |  1   | int8     | correlation north-east x 127                            |
| 26  |  1   | int8     | correlation north-down x 127                            |
| 27  |  1   | int8     | correlation east-down x 127                             |
| 28  |  2   | uint16   | CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of 0..27   |

Total 30 bytes. Quantisation bounds (tested): time ±0.5 ms; position ±0.5 mm
per axis (range ±2147 km); sigma relative error ≤ 2^-11 (binary16 has an
11-bit significand; valid for 6.1e-5 m ≤ sigma ≤ 65504 m); correlation ±1/254.

Version 2 (header byte 0x21, 36 bytes) adds the fix's line of sight, the vector from the USV's
transceiver to the fix (map NED), after byte 27, and the CRC covers 0..33:

| off | size | type     | field                                                   |
|-----|------|----------|---------------------------------------------------------|
| 28  |  2   | int16    | line of sight north, dm (±3276.7 m)                     |
| 30  |  2   | int16    | line of sight east, dm                                  |
| 32  |  2   | int16    | line of sight down, dm                                  |
| 34  |  2   | uint16   | CRC-16/CCITT-FALSE of 0..33                             |

With it the UUV knows where the ranging started, so it can estimate the USBL's range scale
(its sound-speed error, services/uuv_nav/range_scale.py): a fix is transceiver + scale × the
true vector, and the scale's correction is (1 - 1/scale) × this vector, so ±5 cm of
quantisation moves it by 0.05 mm per percent of scale error. It fits the `typical` link's 64 B
frames, not `harsh`'s 32 B.
Version 3 (header byte 0x31, 42 bytes) adds, after the line of sight, the attitude of the USBL
transceiver's frame (its mount turned by the USV's attitude at the pose the fix used), and the CRC
covers 0..39:

| off | size | type     | field                                                   |
|-----|------|----------|---------------------------------------------------------|
| 34  |  2   | int16    | transceiver roll, 1e-4 rad (map NED; ±3.2767 rad)       |
| 36  |  2   | int16    | transceiver pitch, 1e-4 rad                             |
| 38  |  2   | int16    | transceiver yaw, 1e-4 rad                               |
| 40  |  2   | uint16   | CRC-16/CCITT-FALSE of 0..39                             |

With it the UUV can estimate the transceiver's mounting error (services/uuv_nav/usbl_mounting.py):
a fix's error from a mounting error m is (R_map_transceiver m) x line of sight, so it needs the
frame m is measured in; ±0.05 mrad of quantisation moves that error by 5e-5 of itself. It fits
the `typical` link's 64 B frames.
The encoder shrinks the correlations, if needed, so that the decoded matrix is
positive definite (strongly correlated fixes stay usable as Gaussian factors).
Time is limited to 2^32 ms (49.7 days) of simulation; encode raises beyond.

`decode` raises ValueError on a wrong length, a CRC mismatch, an unknown
version/kind, or invalid fields (negative / non-finite sigma, correlation -128).
The navigation must add the transponder lever arm (UuvGeometry.usbl_transponder)
itself: this is the transponder's position, not the UUV body origin.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass, field

import numpy as np

KIND = "usbl_fix"  # AcousticPacket.kind
VERSION = 1
VERSION_LOS = 2  # with the line of sight
VERSION_ATTITUDE = 3  # with the line of sight and the transceiver's attitude
KIND_CODE = 1
HEADER_BYTE = (VERSION << 4) | KIND_CODE
_BODY = struct.Struct(">BIHiiieeebbb")
_BODY_LOS = struct.Struct(">BIHiiieeebbbhhh")
_BODY_ATTITUDE = struct.Struct(">BIHiiieeebbbhhhhhh")
_CRC = struct.Struct(">H")
SIZE = _BODY.size + _CRC.size  # 30 bytes
SIZE_LOS = _BODY_LOS.size + _CRC.size  # 36 bytes
SIZE_ATTITUDE = _BODY_ATTITUDE.size + _CRC.size  # 42 bytes
LOS_SCALE = 10.0  # line of sight units per metre (dm)
ANGLE_SCALE = 1e4  # transceiver attitude units per radian
_I16 = 2**15 - 1
CORR_SCALE = 127
_MAX_MS = 2**32 - 1
_F16_MAX = 65504.0


@dataclass
class UsblFixPayload:
    """One USBL fix of the UUV transponder in the map frame (NED)."""

    sample_ns: int  # measurement (ping) time, sim ns
    ping_id: int  # ping counter (only the low 16 bits cross the link)
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # north, east, down, m
    covariance: np.ndarray = field(default_factory=lambda: np.eye(3))  # 3x3, m^2
    line_of_sight: np.ndarray | None = None  # USV transceiver -> fix, map NED, m (version 2 and 3)
    transceiver_rpy: np.ndarray | None = None  # the transceiver frame's roll, pitch, yaw in map NED, rad (version 3)

    def __post_init__(self):
        self.position = np.asarray(self.position, dtype=float).reshape(3)
        self.covariance = np.asarray(self.covariance, dtype=float).reshape(3, 3)
        if self.line_of_sight is not None:
            self.line_of_sight = np.asarray(self.line_of_sight, dtype=float).reshape(3)
        if self.transceiver_rpy is not None:
            if self.line_of_sight is None:
                raise ValueError("a fix with the transceiver's attitude needs its line of sight (version 3)")
            self.transceiver_rpy = np.asarray(self.transceiver_rpy, dtype=float).reshape(3)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (binascii.crc_hqx is CCITT with a given initial value)."""
    return binascii.crc_hqx(data, 0xFFFF)


def _sigmas_and_correlations(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cov = 0.5 * (cov + cov.T)
    var = np.diag(cov)
    if not np.all(np.isfinite(cov)) or np.any(var < 0):
        raise ValueError("covariance must be finite with non-negative variances")
    sig = np.sqrt(var)
    rho = np.zeros(3)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        if sig[i] > 0 and sig[j] > 0:
            rho[k] = np.clip(cov[i, j] / (sig[i] * sig[j]), -1.0, 1.0)
    return sig, rho


def _corr_matrix(rho: np.ndarray) -> np.ndarray:
    return np.array([[1.0, rho[0], rho[1]], [rho[0], 1.0, rho[2]], [rho[1], rho[2], 1.0]])


def _quantise_rho(rho: np.ndarray) -> np.ndarray:
    """int8 correlations whose decoded correlation matrix is positive definite."""
    q = np.clip(np.round(rho * CORR_SCALE), -127, 127).astype(int)
    shrink = 1.0
    while np.linalg.eigvalsh(_corr_matrix(q / CORR_SCALE)).min() <= 1e-6 and shrink > 0:
        shrink -= 0.01  # pull correlations towards zero until the matrix is usable
        q = np.clip(np.round(rho * shrink * CORR_SCALE), -127, 127).astype(int)
    return q


def encode(fix: UsblFixPayload) -> bytes:
    """Pack a fix into SIZE (30) bytes, SIZE_LOS (36, version 2) with its line of sight, or SIZE_ATTITUDE (42,
    version 3) with the transceiver's attitude too; ValueError on values that cannot be represented."""
    if not np.all(np.isfinite(fix.position)):
        raise ValueError("position must be finite")
    t_ms = int(round(fix.sample_ns / 1e6))
    if not 0 <= t_ms <= _MAX_MS:
        raise ValueError(f"measurement time {fix.sample_ns} ns does not fit uint32 ms")
    pos_mm = np.round(fix.position * 1000.0)
    if np.any(np.abs(pos_mm) > 2**31 - 1):
        raise ValueError("position beyond ±2147 km does not fit int32 mm")
    sig, rho = _sigmas_and_correlations(fix.covariance)
    sig = np.minimum(sig, _F16_MAX)
    q = _quantise_rho(rho)
    fields = [t_ms, int(fix.ping_id) & 0xFFFF, *(int(v) for v in pos_mm), *(float(s) for s in sig), *(int(v) for v in q)]
    if fix.line_of_sight is None:
        body = _BODY.pack(HEADER_BYTE, *fields)
    else:
        los_dm = np.round(fix.line_of_sight * LOS_SCALE)
        if not np.all(np.isfinite(los_dm)) or np.any(np.abs(los_dm) > _I16):
            raise ValueError("line of sight must be finite and within ±3276.7 m per axis")
        fields += [int(v) for v in los_dm]
        if fix.transceiver_rpy is None:
            body = _BODY_LOS.pack((VERSION_LOS << 4) | KIND_CODE, *fields)
        else:
            r, p, y = fix.transceiver_rpy
            rpy = np.round(np.array([r, p, math.remainder(y, 2 * math.pi)]) * ANGLE_SCALE)
            if not np.all(np.isfinite(rpy)) or np.any(np.abs(rpy) > _I16):
                raise ValueError("transceiver roll and pitch must be finite and within ±3.2767 rad")
            body = _BODY_ATTITUDE.pack((VERSION_ATTITUDE << 4) | KIND_CODE, *fields, *(int(v) for v in rpy))
    return body + _CRC.pack(crc16(body))


def unpack_frame(data: bytes, body: struct.Struct, name: str, version: int, kind_code: int) -> tuple:
    """The fields of a `version << 4 | kind` + body + CRC-16 frame; ValueError on length, CRC, version or kind."""
    data = bytes(data)
    size = body.size + _CRC.size
    if len(data) != size:
        raise ValueError(f"{name} payload must be {size} bytes, got {len(data)}")
    head, (crc,) = data[: body.size], _CRC.unpack(data[body.size :])
    if crc16(head) != crc:
        raise ValueError(f"{name} payload CRC mismatch")
    fields = body.unpack(head)
    if fields[0] >> 4 != version:
        raise ValueError(f"{name} payload version {fields[0] >> 4} unsupported (want {version})")
    if fields[0] & 0x0F != kind_code:
        raise ValueError(f"payload kind code {fields[0] & 0x0F} is not a {name}")
    return fields


def decode(data: bytes) -> UsblFixPayload:
    """Unpack a fix (version 1, 2 with its line of sight, or 3 with the transceiver's attitude too); ValueError on
    bad length, CRC, version/kind or field values."""
    data = bytes(data)
    los = rpy = None
    if data and data[0] >> 4 == VERSION_ATTITUDE:
        _, t_ms, ping, n, e, d, sn, se, sd, r_ne, r_nd, r_ed, *rest = unpack_frame(
            data, _BODY_ATTITUDE, "usbl_fix", VERSION_ATTITUDE, KIND_CODE)
        los, rpy = np.array(rest[:3], dtype=float) / LOS_SCALE, np.array(rest[3:], dtype=float) / ANGLE_SCALE
    elif data and data[0] >> 4 == VERSION_LOS:
        _, t_ms, ping, n, e, d, sn, se, sd, r_ne, r_nd, r_ed, *los_dm = unpack_frame(
            data, _BODY_LOS, "usbl_fix", VERSION_LOS, KIND_CODE)
        los = np.array(los_dm, dtype=float) / LOS_SCALE
    else:
        _, t_ms, ping, n, e, d, sn, se, sd, r_ne, r_nd, r_ed = unpack_frame(data, _BODY, "usbl_fix", VERSION, KIND_CODE)
    sig = np.array([sn, se, sd])
    if not np.all(np.isfinite(sig)) or np.any(sig < 0):
        raise ValueError("usbl_fix payload has an invalid sigma")
    if -128 in (r_ne, r_nd, r_ed):
        raise ValueError("usbl_fix payload has an invalid correlation")
    corr = _corr_matrix(np.array([r_ne, r_nd, r_ed]) / CORR_SCALE)
    cov = corr * np.outer(sig, sig)
    return UsblFixPayload(
        sample_ns=t_ms * 1_000_000,
        ping_id=ping,
        position=np.array([n, e, d], dtype=float) / 1000.0,
        covariance=cov,
        line_of_sight=los,
        transceiver_rpy=rpy,
    )


def sigma_relative_bound() -> float:
    """Largest relative error of a sigma in the normal binary16 range."""
    return math.ldexp(1.0, -11)
