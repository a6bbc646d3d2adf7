"""The USV relay hands a stored mission upload on to the submerged UUV (pure: no zenoh), as a ground station
would, through the modem: MISSION_COUNT, then the items the UUV asks for (MISSION_REQUEST_INT), until its
MISSION_ACK (coopnav.mission_upload.MissionUpload, signed by the relay, 2/191, so the UUV answers the relay).

A window of `window` items: the UUV's request for item k says it has every item before k, and the relay then sends
the items up to k + window - 1 it has not sent, so up to `window` items cross at once instead of one per round
trip (window 1: stop and wait, the protocol as a ground station runs it). An item that comes early (its
predecessor lost) is kept by the UUV's mission server, which asks again for the one it lacks. Only a request for a
later item than any before moves the delivery on; a repeated one is not answered (it is the echo of an item that
came twice or out of turn, and answering each would send the items after it twice, TFTP's "sorcerer's
apprentice"), but the FAST_REPEATS-th repeat of a request, with later items sent, tells that those came and it did
not: that item goes again at once, once per item (TCP's fast retransmit, on duplicate acknowledgements; the UUV's
mission server keeps the items that came early);
only repeats that come at least RTT_SHARE of the shortest round trip seen after the next item was sent count (an
earlier one answers a copy of an item the UUV had, sent again after a silence, not the next item).
When nothing moves it on for `retry_ns` (or RTO_ROUND_TRIPS of the shortest round trip seen, if longer: on
`harsh` ~15 s, so 30 s), the delivery goes back to the first item the UUV lacks and sends the
window from there again (go-back-N), up to `tries` times in a row; then it has failed. Stopping and waiting
(window 1), every other silence's resend is the same bytes as the copy before (the same fragments, for an item in
several: the UUV's reassembler completes the frame from the fragments of both copies, where on `harsh` a fresh
copy of a three-fragment item is lost again more often than not; relay.py), the others fresh copies (a new signature): the same bytes
draw no answer from a UUV that has the item already (its answer was what got lost: the copy is refused as a
replay). With a window every resend is fresh: the UUV has accepted later items of the relay's signing stream, so
an old copy would be refused as a replay (MAVLink signing takes a stream's timestamps in order only). Times are data
times: the relay acts on a reply at a fixed age after its delivery, and on a silence at its deadline (relay.py).
A MISSION_ACK that comes before any request of this upload, sooner after its count than RTT_SHARE of the shortest
round trip the relay has seen (`rtt_hint_ns`: the superseded delivery's), cannot answer that count: it is the
verdict on the upload before, which was on its way (counted `stale_acks`, not taken as this one's verdict).
"""

from __future__ import annotations

from dataclasses import dataclass

from coopnav import mission as M
from coopnav.mavlink import SYSID_USV, SYSID_UUV
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mission_upload import (
    MISSION_RESULT_NAMES,
    RELAY_NOT_DELIVERED,
    RELAY_REFUSED,
    RELAY_TOOK,
    MissionUpload,
)
from services.usv_usbl.upload_store import StoredUpload

REPLIES = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")


@dataclass(frozen=True)
class Send:
    """A message for the UUV: item `seq` (-1: the count); not fresh: the bytes (fragments) of its last copy again."""

    seq: int
    msg: object
    fresh: bool = True


FAST_REPEATS = 2  # repeated requests for an item, with later ones sent, that send the window again from it
RTT_SHARE = 0.75  # a repeat counts if it came this share of the shortest round trip after the next item was sent
RTO_ROUND_TRIPS = 2  # a silence: no progress for retry_ns or this many of the shortest round trip, the longer


class UploadDelivery:
    def __init__(self, mav, upload: StoredUpload, start_ns: int, retry_ns: int, tries: int, window: int = 1,
                 rtt_hint_ns: int | None = None):  # fmt: skip
        self.upload = upload
        self._up = MissionUpload(mav, SYSID_UUV, upload.items, upload.mission_type, own_sysid=SYSID_USV)
        self.retry_ns, self.max_tries, self.window = retry_ns, tries, window
        self.start_ns, self.sent_ns, self.tries = start_ns, start_ns, 1
        self._asked = -1  # the latest item the UUV asked for
        self._next = 0  # the first item not sent yet (since the last go-back)
        self.failed = False
        self.resends = 0
        self.repeated_requests = 0
        self.fast_resends = 0
        self._repeats = 0  # repeated requests for the item asked for
        self._fast_from = -1  # the item the window last went again from on repeated requests
        self._sent_at: dict[int, int] = {-1: start_ns}  # item (-1: the count) -> when it was last sent
        self._sent_again: set[int] = set()  # items sent more than once: no round trip measured on their answers
        self._rtt_ns: int | None = None  # the shortest time from a send to the UUV's answer to it
        self._rtt_hint_ns = rtt_hint_ns  # the same, of the delivery this one superseded (None: none)
        self.stale_requests = 0
        self.stale_acks = 0

    @property
    def result(self) -> int | None:
        """The UUV's MAV_MISSION_* verdict (None: none yet)."""
        return self._up.result

    @property
    def done(self) -> bool:
        return self.failed or self.result is not None

    def first(self) -> Send:
        """The message that starts it (MISSION_COUNT), to send at start_ns."""
        return Send(-1, self._up.last)

    def on_reply(self, msg, t_ns: int) -> list:
        """A mission-protocol message from the UUV for the relay, acted on at data time t_ns -> what to send."""
        if self.done or msg.get_type() not in REPLIES:
            return []
        if msg.get_type() != "MISSION_ACK":
            if self._asked < 0 and msg.seq != 0:  # the UUV's answer to an upload before this one
                self.stale_requests += 1
                return []
            if msg.seq <= self._asked:
                self.repeated_requests += 1
                return self._repeated(msg.seq, t_ns)
            if not 0 <= msg.seq < len(self.upload.items) or msg.mission_type != self.upload.mission_type:
                return []
            if msg.seq - 1 not in self._sent_again:  # a round trip: the item (or count) it answers went once
                rtt = t_ns - self._sent_at[msg.seq - 1]
                self._rtt_ns = rtt if self._rtt_ns is None else min(self._rtt_ns, rtt)
            self._asked, self._repeats = msg.seq, 0
            self.sent_ns, self.tries = t_ns, 1
            return self._window_from(max(self._next, msg.seq), t_ns)
        if self._asked < 0 and self.upload.items and self._too_soon(t_ns):
            self.stale_acks += 1  # the verdict on the upload before, on its way when this one's count went
            return []
        self._up.on_message(msg)  # its MISSION_ACK: the verdict
        return []

    @property
    def shortest_round_trip_ns(self) -> int | None:
        return self._rtt_ns if self._rtt_ns is not None else self._rtt_hint_ns

    def _too_soon(self, t_ns: int) -> bool:
        rtt = self.shortest_round_trip_ns
        return rtt is not None and t_ns - self.start_ns < RTT_SHARE * rtt  # since the count first went

    def _repeated(self, seq: int, t_ns: int) -> list:
        """A request for the item asked for before: the FAST_REPEATS-th for it, with later items sent, says those
        came and it did not: that item again at once, once per item (the UUV keeps the later ones)."""
        if seq != self._asked or self.window == 1 or seq >= self._next or seq == self._fast_from:
            return []
        if self._rtt_ns is None or t_ns - self._sent_at.get(seq + 1, t_ns) < RTT_SHARE * self._rtt_ns:
            return []  # too soon to be an answer to a later item: the echo of one sent again
        self._repeats += 1
        if self._repeats < FAST_REPEATS:
            return []
        self._fast_from = seq
        self.sent_ns, self.fast_resends = t_ns, self.fast_resends + 1
        self._sent_again.add(seq)
        self._sent_at[seq] = t_ns
        return [Send(seq, self._up.item(seq))]  # the later ones came: the UUV keeps them until this one fills the gap

    def _window_from(self, first: int, t_ns: int, fresh: bool = True) -> list:
        """The items from `first` up to the window's end past the UUV's last request."""
        end = min(self._asked + self.window, len(self.upload.items))
        self._next = max(self._next, end)
        self._sent_again.update(seq for seq in range(first, end) if seq in self._sent_at)
        self._sent_at.update(dict.fromkeys(range(first, end), t_ns))
        return [Send(seq, self._up.item(seq), fresh) for seq in range(first, end)]

    @property
    def deadline_ns(self) -> int | None:
        """When silence sends the last message again (or fails the delivery); None once done."""
        if self.done:
            return None
        return self.sent_ns + max(self.retry_ns, RTO_ROUND_TRIPS * (self._rtt_ns or 0))

    def on_silence(self, t_ns: int) -> list:
        """At the deadline t_ns: the last message again, or nothing (failed) after its tries."""
        if self.done:
            return []
        if self.tries >= self.max_tries:
            self.failed = True
            return []
        self.sent_ns, self.tries = t_ns, self.tries + 1
        self.resends += 1
        fresh = self.window > 1 or self.tries % 2 == 1  # stop and wait: every other time the same bytes again
        if self._asked < 0:
            self._sent_at[-1] = t_ns
            self._sent_again.add(-1)
            return [Send(-1, self._up.last, fresh)]  # the count
        self._next = self._asked  # go back to the first item the UUV lacks
        return self._window_from(self._asked, t_ns, fresh)

    def verdict(self, elapsed_s: float) -> str:
        """The ground station's STATUSTEXT on the outcome (at most 50 characters)."""
        what = "mission" if self.upload.mission_type == M.MISSION_TYPE else "rally list"
        n = len(self.upload.items)
        if self.result == mav2.MAV_MISSION_ACCEPTED:
            return f"{RELAY_TOOK} {what}: {n} items, {elapsed_s:.0f} s"  # since it was stored
        if self.result is not None:
            name = MISSION_RESULT_NAMES.get(self.result, str(self.result)).removeprefix("MAV_MISSION_")
            return f"{RELAY_REFUSED} {what}: {name}"
        step = "count" if self._asked < 0 else f"item {self._asked}"
        return f"{what} {RELAY_NOT_DELIVERED} after {step}"
