"""The UUV's periodic acoustic status packet (kind "uuv_status", UUV -> USV, 26 bytes).

Little-endian layout (struct "<BBHHIiiHHHH"):
  offset size field
   0     1    version (1)
   1     1    flags: bit0 armed, bit1 mission running, bit2 holding, bit3 aborted/surfacing,
              bit4 mission complete, bit5 DVL bottom lock, bit6 returning home
   2     2    current mission item (uint16, 0xFFFF = none)
   4     2    mission item count (uint16)
   6     4    sim time of the estimate, ms (uint32, wraps after ~49 days)
  10     4    north, cm (int32, map frame, from the UUV's navigation estimate)
  14     4    east, cm (int32)
  18     2    depth, cm (uint16, 0..655 m)
  20     2    altitude above the seafloor, cm (uint16, 0xFFFF = no bottom lock)
  22     2    heading, 0..65535 = 0..2 pi (uint16)
  24     2    speed through water, mm/s (uint16)
Fits a 32-byte modem frame with room to spare.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

KIND = "uuv_status"
VERSION = 1
_FMT = struct.Struct("<BBHHIiiHHHH")
SIZE = _FMT.size
FLAG_ARMED, FLAG_MISSION, FLAG_HOLD, FLAG_ABORT, FLAG_COMPLETE, FLAG_BOTTOM_LOCK, FLAG_RETURN = (1 << i for i in range(7))
NO_ITEM = 0xFFFF


@dataclass(frozen=True)
class UuvStatus:
    flags: int
    mission_current: int  # -1 = none
    mission_count: int
    time_ms: int
    north_m: float
    east_m: float
    depth_m: float
    altitude_m: float | None
    heading_rad: float
    speed_mps: float


def _clamp(v: float, lo: int, hi: int) -> int:
    return int(max(lo, min(hi, round(v)))) if math.isfinite(v) else lo


def pack(s: UuvStatus) -> bytes:
    alt = NO_ITEM if s.altitude_m is None or not math.isfinite(s.altitude_m) else _clamp(s.altitude_m * 100, 0, 0xFFFE)
    cur = NO_ITEM if s.mission_current < 0 else _clamp(s.mission_current, 0, 0xFFFE)
    heading = _clamp((s.heading_rad % (2 * math.pi)) / (2 * math.pi) * 65536, 0, 65535 * 2) % 65536
    return _FMT.pack(
        VERSION, s.flags & 0xFF, cur, _clamp(s.mission_count, 0, 0xFFFF), int(s.time_ms) & 0xFFFFFFFF,
        _clamp(s.north_m * 100, -(2**31), 2**31 - 1), _clamp(s.east_m * 100, -(2**31), 2**31 - 1),
        _clamp(s.depth_m * 100, 0, 0xFFFF), alt, heading, _clamp(s.speed_mps * 1000, 0, 0xFFFF),
    )  # fmt: skip


def unpack(data: bytes) -> UuvStatus:
    """Raises ValueError on a payload of the wrong size or version."""
    if len(data) != SIZE:
        raise ValueError(f"uuv_status payload is {len(data)} bytes, expected {SIZE}")
    ver, flags, cur, count, t, n, e, d, alt, hdg, spd = _FMT.unpack(data)
    if ver != VERSION:
        raise ValueError(f"uuv_status version {ver}, expected {VERSION}")
    return UuvStatus(
        flags, -1 if cur == NO_ITEM else cur, count, t, n / 100, e / 100, d / 100,
        None if alt == NO_ITEM else alt / 100, hdg / 65536 * 2 * math.pi, spd / 1000,
    )  # fmt: skip


def of_packet(packet, malformed: Callable[[], None]) -> UuvStatus | None:
    """The status an AcousticPacket carries; None for another kind, or for a malformed one (then malformed())."""
    if packet.kind != KIND:
        return None
    try:
        return unpack(packet.payload)
    except ValueError:
        malformed()
        return None
