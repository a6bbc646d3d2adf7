"""MAVLink frames over the acoustic link (AcousticPacket kind "mavlink"): fragments of a modem's frame size.

A ground station's command to the submerged UUV goes by radio to the USV, whose modem relays it; the
UUV's answer (COMMAND_ACK, ...) comes back the same way. Each MAVLink v2 frame crosses byte for byte,
signature included (the acoustic channel is open water: the UUV checks the ground station's signature
itself), split into fragments that each fit one modem frame:

| off | size | field                                                                |
|-----|------|----------------------------------------------------------------------|
|  0  |  1   | frame number, modulo 256 (the sender's count of frames)              |
|  1  |  1   | `index << 4 \\| count`: this fragment's index and the frame's count (1..15) |
|  2  |  n   | the frame's bytes from index × (frame_bytes − 2)                      |

A signed COMMAND_LONG is 57 bytes at most and a COMMAND_ACK 35: one fragment in the `typical` link's
64-byte frames, two in `harsh`'s 32. A frame is whole only when every fragment has come (any order,
duplicates ignored, also those of a frame completed within `timeout_ns`); without a parity fragment (below) one lost
fragment loses the frame (the ground station sends again). Fragments of a frame not completed within `timeout_ns`
(TIMEOUT_NS: 60 s) of its first are dropped.

A sender may add a **parity fragment** to a frame of two fragments or more (Fragmenter `parity`): index 15 (no
data fragment has it: a frame has at most 15, indices 0..14), the frame's count, and the XOR of its data fragments,
each padded with zeros to the fragment size. Any `count` of the `count + 1` then make the frame: the receiver XORs
the parity with the others to rebuild the one missing (a missing last fragment is cut to the MAVLink frame's own
length, from its header). On `harsh`, where about three in four fragments arrive, a three-fragment frame arrives
whole ~42 % of the time without and ~74 % with it (independent losses; bursts make both less), for a third more air
time. Every receiver reads parity fragments; one with none is reassembled as before.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

KIND = "mavlink"  # AcousticPacket.kind
HEADER_BYTES = 2
MAX_FRAGMENTS = 15
PARITY_INDEX = 15  # a parity fragment's index: never a data fragment's (at most 15 of them: 0..14)
PARITY_DESCRIPTION = ("a parity fragment after the fragments of every frame of two or more (their XOR; "
                      "coopnav/acoustic/mavlink_frames.py): any one of them may be lost, for one fragment more of air "
                      "time")  # the modem_parity option of both ends (uuv_autopilot, usv_usbl)
TIMEOUT_NS = 60_000_000_000  # an incomplete frame's fragments are dropped this long after its first
_STX_V2, _STX_V1 = 0xFD, 0xFE
_SIGNED = 0x01  # MAVLink 2 incompat flag: a 13-byte signature follows the checksum


def split_frames(data: bytes) -> list[bytes]:
    """The MAVLink frames packed one after another in `data` (as MavlinkCodec.pack_all writes them); a
    trailing partial frame or bytes that are no frame end the list."""
    frames, i = [], 0
    while i + 3 <= len(data):
        if data[i] not in (_STX_V2, _STX_V1):
            break
        n = frame_length(data[i : i + 3])
        if i + n > len(data):
            break
        frames.append(data[i : i + n])
        i += n
    return frames


def modem_frame_bytes(link_profile: str) -> int:
    """The frame size of a link profile's modem (services/acoustic_link/params.py), bytes."""
    return _modem(link_profile).max_payload_bytes


def _modem(link_profile: str):
    from services.acoustic_link.params import link_profile as profile  # the emulator's table of modems

    return profile(link_profile)


def _scenario_modem(context: dict | None):
    """The modem of the scenario's link profile (a pydantic validation context's "scenario"; none: ideal)."""
    return _modem(getattr((context or {}).get("scenario"), "link_profile", "ideal"))


def fill_frame_bytes(data: dict, context: dict | None, key: str = "modem_frame_bytes") -> dict:
    """A service config's raw data with `key` defaulted to the scenario's link profile's frame size (a
    pydantic before-validator's helper: the validated config holds the effective number)."""
    if isinstance(data, dict) and data.get(key) is None:
        data = {**data, key: _scenario_modem(context).max_payload_bytes}
    return data


def fill_bitrate(data: dict, context: dict | None, key: str = "modem_bitrate_bps") -> dict:
    """The same for the modem's bit rate, bit/s (None for `ideal`: no serialization time; an explicit value, 0 for
    no pacing, is kept)."""
    if isinstance(data, dict) and key not in data:
        data = {**data, key: _scenario_modem(context).bitrate_bps}
    return data


def frame_air_time_s(frame_bytes: int, bitrate_bps: float | None) -> float:
    """Air time of one modem frame of frame_bytes at bitrate_bps, s (0 without a bit rate: no pacing)."""
    return 8.0 * frame_bytes / bitrate_bps if bitrate_bps else 0.0


def _xor(chunks, size: int) -> bytes:
    """The XOR of byte strings, each padded with zeros to `size`."""
    acc = 0
    for c in chunks:
        acc ^= int.from_bytes(c.ljust(size, b"\0"))
    return acc.to_bytes(size)


def frame_length(data: bytes) -> int:
    """The length of the MAVLink frame that `data` begins with, from its header (len(data) if it is none)."""
    if len(data) >= 3 and data[0] == _STX_V2:
        return 12 + data[1] + (13 if data[2] & _SIGNED else 0)
    if len(data) >= 2 and data[0] == _STX_V1:
        return 8 + data[1]
    return len(data)


class Fragmenter:
    def __init__(self, frame_bytes: int, parity: bool = False):
        if frame_bytes <= HEADER_BYTES:
            raise ValueError(f"a modem frame of {frame_bytes} bytes cannot carry a fragment")
        self.chunk = frame_bytes - HEADER_BYTES
        self.parity = parity
        self.number = 0

    def fragments(self, frame: bytes) -> list[bytes]:
        """One MAVLink frame as its fragments (and, with parity and two or more, its parity fragment last);
        ValueError if it needs more than 15."""
        count = max(1, -(-len(frame) // self.chunk))
        if count > MAX_FRAGMENTS:
            raise ValueError(f"a {len(frame)}-byte frame needs {count} fragments of {self.chunk} bytes (at most 15)")
        number = self.number
        self.number = (self.number + 1) % 256
        chunks = [frame[i * self.chunk : (i + 1) * self.chunk] for i in range(count)]
        out = [bytes((number, i << 4 | count)) + c for i, c in enumerate(chunks)]
        if self.parity and count >= 2:
            out.append(bytes((number, PARITY_INDEX << 4 | count)) + _xor(chunks, self.chunk))
        return out


@dataclass
class _Partial:
    first_ns: int
    count: int
    parts: dict[int, bytes] = field(default_factory=dict)
    parity: bytes | None = None


class Reassembler:
    def __init__(self, timeout_ns: int):
        self.timeout_ns = timeout_ns
        self._partial: dict[int, _Partial] = {}
        self._done: dict[int, int] = {}  # frame number -> when it was completed
        self.counters: Counter[str] = Counter()

    def add(self, fragment: bytes, t_ns: int) -> bytes | None:
        """A fragment received at t_ns; the frame's bytes once this completes it, else None."""
        self._expire(t_ns)
        if len(fragment) <= HEADER_BYTES or not 1 <= fragment[1] & 0x0F <= MAX_FRAGMENTS:
            self.counters["fragment_malformed"] += 1
            return None
        number, index, count = fragment[0], fragment[1] >> 4, fragment[1] & 0x0F
        parity = index == PARITY_INDEX
        if index >= count and not (parity and count >= 2):
            self.counters["fragment_malformed"] += 1
            return None
        p = self._partial.get(number)
        if p is None and t_ns - self._done.get(number, -self.timeout_ns - 1) <= self.timeout_ns:
            # of a frame just completed: the link's duplicates, or a parity fragment it did not need
            self.counters["parity_unneeded" if parity else "fragment_duplicate"] += 1
            return None
        if p is None or p.count != count:  # a new frame (a number reused after 256 frames, say)
            p = self._partial[number] = _Partial(t_ns, count)
        if index in p.parts or (parity and p.parity is not None):
            self.counters["fragment_duplicate"] += 1
            return None
        if parity:
            p.parity = fragment[HEADER_BYTES:]
        else:
            p.parts[index] = fragment[HEADER_BYTES:]
        missing = [i for i in range(count) if i not in p.parts]
        if len(missing) > 1 or (missing and p.parity is None):
            return None
        del self._partial[number]
        self._done[number] = t_ns
        self.counters["frames"] += 1
        if not missing:
            return b"".join(p.parts[i] for i in range(count))
        chunk = len(p.parity)
        p.parts[missing[0]] = _xor([p.parity, *p.parts.values()], chunk)  # every other part is in the XOR twice
        self.counters["frames_rebuilt"] += 1
        data = b"".join(p.parts[i] for i in range(count))
        return data[: frame_length(data)] if missing[0] == count - 1 else data

    def _expire(self, t_ns: int) -> None:
        for number in [n for n, p in self._partial.items() if t_ns - p.first_ns > self.timeout_ns]:
            del self._partial[number]
            self.counters["frame_incomplete"] += 1
