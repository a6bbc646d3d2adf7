"""Compact acoustic payload of the USV's range beacon (AcousticPacket kind "usv_beacon", USV -> UUV).

Where the USV's modem transducer was, and how it was moving, at a data time. A UUV whose modem
clock is synchronized with the USV's (one-way travel time, OWTT) turns each beacon into a range:
the delivered packet's `arrival_ns - emitted_ns` times the sound speed is the distance from the
transducer at its emission (this position carried on by this velocity from `sample_ns` to
`emitted_ns`: the modem may hold a packet while the channel is busy) to the UUV's modem when
the signal reached it. Same conventions as `usbl_fix` (big-endian, CRC-16/CCITT-FALSE).

| off | size | type    | field                                                      |
|-----|------|---------|------------------------------------------------------------|
|  0  |  1   | uint8   | `version << 4 \\| kind` = 0x12 (version 1, kind 2 = beacon) |
|  1  |  4   | uint32  | time of the position, sim time, ms                         |
|  5  |  4   | int32   | transducer north, mm (map frame)                           |
|  9  |  4   | int32   | east, mm                                                   |
| 13  |  4   | int32   | down, mm                                                   |
| 17  |  2   | int16   | velocity north, mm/s                                       |
| 19  |  2   | int16   | velocity east, mm/s                                        |
| 21  |  2   | float16 | horizontal sigma (each axis), m                            |
| 23  |  2   | float16 | vertical sigma, m                                          |
| 25  |  2   | uint16  | CRC of bytes 0..24                                         |

Total 27 bytes (a 32-byte modem frame). Bounds: time ±0.5 ms, position ±0.5 mm, velocity
±0.5 mm/s within ±32.767 m/s, sigma relative error ≤ 2^-11. `decode` raises ValueError on a
wrong length, CRC, version or kind, or a negative / non-finite sigma.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from coopnav.acoustic.usbl_fix import crc16, unpack_frame

KIND = "usv_beacon"
VERSION = 1
KIND_CODE = 2
HEADER_BYTE = (VERSION << 4) | KIND_CODE
_BODY = struct.Struct(">BIiiihhee")
_CRC = struct.Struct(">H")
SIZE = _BODY.size + _CRC.size  # 27 bytes
_MAX_MS = 2**32 - 1
_F16_MAX = 65504.0


@dataclass(frozen=True)
class UsvBeacon:
    sample_ns: int  # time of the position, sim ns
    north_m: float  # modem transducer, map NED, m
    east_m: float
    down_m: float
    velocity_north_mps: float
    velocity_east_mps: float
    horizontal_std_m: float  # 1-sigma of each horizontal axis, m
    vertical_std_m: float

    def position_at(self, t_ns: int) -> tuple[float, float, float]:
        """The transducer carried on at the beacon's velocity to t_ns (map, m)."""
        dt = (t_ns - self.sample_ns) * 1e-9
        return self.north_m + self.velocity_north_mps * dt, self.east_m + self.velocity_east_mps * dt, self.down_m


def encode(b: UsvBeacon) -> bytes:
    """Pack a beacon into SIZE (27) bytes; ValueError on values that cannot be represented."""
    values = (b.north_m, b.east_m, b.down_m, b.velocity_north_mps, b.velocity_east_mps, b.horizontal_std_m,
              b.vertical_std_m)  # fmt: skip
    if not all(v == v and abs(v) != float("inf") for v in values):
        raise ValueError("usv_beacon fields must be finite")
    t_ms = int(round(b.sample_ns / 1e6))
    if not 0 <= t_ms <= _MAX_MS:
        raise ValueError(f"beacon time {b.sample_ns} ns does not fit uint32 ms")
    pos = [int(round(v * 1000.0)) for v in (b.north_m, b.east_m, b.down_m)]
    if any(abs(v) > 2**31 - 1 for v in pos):
        raise ValueError("position beyond ±2147 km does not fit int32 mm")
    vel = [max(-32767, min(32767, int(round(v * 1000.0)))) for v in (b.velocity_north_mps, b.velocity_east_mps)]
    if b.horizontal_std_m < 0 or b.vertical_std_m < 0:
        raise ValueError("sigmas must be >= 0")
    body = _BODY.pack(HEADER_BYTE, t_ms, *pos, *vel, min(b.horizontal_std_m, _F16_MAX), min(b.vertical_std_m, _F16_MAX))
    return body + _CRC.pack(crc16(body))


def decode(data: bytes) -> UsvBeacon:
    _, t_ms, n, e, d, vn, ve, sh, sv = unpack_frame(data, _BODY, "usv_beacon", VERSION, KIND_CODE)
    if not (sh >= 0 and sv >= 0) or sh == float("inf") or sv == float("inf"):
        raise ValueError("usv_beacon payload has an invalid sigma")
    return UsvBeacon(t_ms * 1_000_000, n / 1000.0, e / 1000.0, d / 1000.0, vn / 1000.0, ve / 1000.0, sh, sv)
