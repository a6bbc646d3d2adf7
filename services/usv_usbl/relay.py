"""The USV modem's MAVLink relay (pure: no zenoh): the ground station's frames for the UUV go down the acoustic
link, the UUV's answers come up (coopnav.acoustic.mavlink_frames).

Down: of the frames on usv/mavlink/in/* only those addressed to the UUV (target_system 1) whose signature
verifies with the deployment key are relayed (a forged or unsigned frame never costs channel time), byte for
byte, each handed to the modem `latency_ns` after the ground station's stamp (data time; a frame that comes
later than that goes at once, counted `relay_late`). A ground station's resend of a frame it relayed less than
`resend_min_ns` before (the same message from the same sender, its content equal but for MAVLink's sequence
number, signature and a command's confirmation count) is not relayed again (counted `relay_resend_held`): a
ground station that resends every second or two (QGroundControl) would fill the channel with copies of what is
still on its way. Up: fragments from the UUV are put together and its signed frames passed on as they came.
"""

from __future__ import annotations

from collections import Counter

from coopnav.acoustic.mavlink_frames import Fragmenter, Reassembler
from coopnav.mavlink import SYSID_UUV, MavlinkCodec


class MavlinkRelay:
    def __init__(self, key: bytes, frame_bytes: int, latency_ns: int, timeout_ns: int, resend_min_ns: int = 0):
        self.latency_ns = latency_ns
        self.resend_min_ns = resend_min_ns
        self._relayed: dict[tuple, int] = {}  # a frame's content -> when it was last handed to the modem
        self._down = MavlinkCodec(0, 0, key, require_signed=True)  # verifies only
        self._up = MavlinkCodec(0, 0, key, require_signed=True)
        self._fragmenter = Fragmenter(frame_bytes)
        self._reassembler = Reassembler(timeout_ns)
        self.counters: Counter[str] = Counter()

    def down(self, data: bytes, stamp_ns: int, now_ns: int) -> tuple[int, list[bytes]]:
        """The ground station's frames (stamped stamp_ns; 0 = unstamped) -> (hand-over time, fragments for
        the UUV)."""
        fragments = []
        due = (stamp_ns or now_ns) + self.latency_ns
        for m in self._down.parse(data):
            if getattr(m, "target_system", None) != SYSID_UUV:
                continue  # the USV's own, or a broadcast: not the modem's
            if self._resent(m, max(due, now_ns)):
                self.counters["relay_resend_held"] += 1
                continue
            try:
                fragments += self._fragmenter.fragments(bytes(m.get_msgbuf()))
            except ValueError:
                self.counters["relay_too_long"] += 1
                continue
            self.counters["relayed_down"] += 1
        if fragments and due < now_ns:
            self.counters["relay_late"] += 1
        return max(due, now_ns), fragments

    def _resent(self, m, t_ns: int) -> bool:
        """Whether `m` repeats a frame handed to the modem less than resend_min_ns before t_ns (else it is noted)."""
        if not self.resend_min_ns:
            return False
        fields = sorted((k, repr(v)) for k, v in m.to_dict().items() if k not in ("mavpackettype", "confirmation"))
        key = (m.get_srcSystem(), m.get_srcComponent(), m.get_type(), tuple(fields))
        last = self._relayed.get(key)
        if last is not None and t_ns - last < self.resend_min_ns:
            return True
        self._relayed = {k: t for k, t in self._relayed.items() if t_ns - t < self.resend_min_ns}
        self._relayed[key] = t_ns
        return False

    def up(self, fragment: bytes, rx_ns: int) -> bytes:
        """A fragment from the UUV delivered at rx_ns -> the UUV's verified frames it completes (or b"")."""
        frame = self._reassembler.add(fragment, rx_ns)
        if frame is None:
            return b""
        out = [bytes(m.get_msgbuf()) for m in self._up.parse(frame) if m.get_srcSystem() == SYSID_UUV]
        self.counters["relayed_up"] += len(out)
        return b"".join(out)

    def all_counters(self) -> Counter:
        total = Counter(self.counters)
        total.update(self._reassembler.counters)
        for direction, codec in (("down", self._down), ("up", self._up)):
            total.update({f"{direction}:{k}": v for k, v in codec.counters.items() if k not in ("accepted", "sent")})
        return total
