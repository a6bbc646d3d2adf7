"""The USV modem's MAVLink relay (pure: no zenoh): the ground station's frames for the UUV go down the acoustic
link, the UUV's answers come up (coopnav.acoustic.mavlink_frames).

Down: of the frames on usv/mavlink/in/* only those addressed to the UUV (target_system 1) whose signature
verifies with the deployment key are relayed (a forged or unsigned frame never costs channel time), byte for
byte, due at the modem `latency_ns` after the ground station's stamp (data time), one fragment per modem frame's
air time (modem_outbox.py; a frame that comes later than its due time goes at once, counted `relay_late`). A
ground station's resend of a frame it relayed less than `resend_min_ns` before (the same message from the same
sender, its content equal but for MAVLink's sequence number, signature and a command's confirmation count) is
not relayed again (counted `relay_resend_held`): a ground station that resends every second or two
(QGroundControl) would fill the channel with copies of what is still on its way. Up: fragments from the UUV are
put together and its signed frames passed on as they came.

With `store_uploads`, a ground station's mission (or rally point) upload for the UUV is not relayed item by item:
the relay takes it in the UUV's place at once (upload_store.py) and hands it on to the UUV itself
(upload_delivery.py); the UUV's answers to the relay stay here. The relay acts on them, and on a silence, at
data times (a reply `reply_age_ns` after its delivery, a silence at its deadline), at the first `tick` that
reaches them, so a run decides the same way whatever the machine's load; the UUV's verdict goes up as a
STATUSTEXT in its name.
"""

from __future__ import annotations

import bisect
import itertools
from collections import Counter

from coopnav.acoustic.mavlink_frames import Fragmenter, Reassembler
from coopnav.mavlink import COMP_AUTOPILOT, COMP_RELAY, LINK_RELAY, SYSID_USV, SYSID_UUV, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mission_upload import RELAY_STORED
from services.usv_usbl.modem_outbox import ModemOutbox
from services.usv_usbl.upload_delivery import Send, UploadDelivery
from services.usv_usbl.upload_store import StoredUpload, UploadStore, is_stored


class MavlinkRelay:
    def __init__(self, key: bytes, frame_bytes: int, latency_ns: int, timeout_ns: int, resend_min_ns: int = 0,
                 fragment_interval_ns: int = 0, store_uploads: bool = False, max_items: int = 500,
                 reply_age_ns: int = 2_000_000_000, retry_ns: int = 20_000_000_000, tries: int = 5,
                 window: int = 1, parity: bool = False):  # fmt: skip
        self.latency_ns = latency_ns
        self.resend_min_ns = resend_min_ns
        self._relayed: dict[tuple, int] = {}  # a frame's content -> when it was last handed to the modem
        self._down = MavlinkCodec(0, 0, key, require_signed=True)  # verifies only
        self._up = MavlinkCodec(0, 0, key, require_signed=True)
        self._fragmenter = Fragmenter(frame_bytes, parity)
        self._reassembler = Reassembler(timeout_ns)
        self.outbox = ModemOutbox(fragment_interval_ns)
        self.counters: Counter[str] = Counter()
        # store and forward: in the UUV's name to the ground station, in the relay's to the UUV
        self._as_uuv = MavlinkCodec(SYSID_UUV, COMP_AUTOPILOT, key, LINK_RELAY)
        self._as_relay = MavlinkCodec(SYSID_USV, COMP_RELAY, key, LINK_RELAY)
        self.store = UploadStore(self._as_uuv.mav, max_items) if store_uploads else None
        self.reply_age_ns, self.retry_ns, self.tries, self.window = reply_age_ns, retry_ns, tries, window
        self.delivery: UploadDelivery | None = None
        self._replies: list[tuple[int, int, object]] = []  # (due, arrival, message): the UUV's answers to the relay
        self._arrivals = itertools.count()
        self._copies: dict[int, list[bytes]] = {}  # the delivery's last copy of each item (-1: the count), fragments
        self.notes: list[str] = []  # what the shell logs
        self.stored_changed = False  # an upload was stored or its delivery ended: the shell keeps it on disk
        self.answers_ns = 0  # the data time of down()'s last answers

    # ------------------------------------------------------------------ down
    def down(self, data: bytes, stamp_ns: int, now_ns: int) -> bytes:
        """The ground station's frames (stamped stamp_ns; 0 = unstamped): those for the UUV into the outbox;
        returns the relay's own answers for the ground station (a stored upload's), made at data time
        `answers_ns` (the frames' stamp plus the latency: the same every run, ahead of a clock that is not late)."""
        answers = []
        due = (stamp_ns or now_ns) + self.latency_ns
        self.answers_ns = t_ns = max(due, now_ns)
        for m in self._down.parse(data):
            if getattr(m, "target_system", None) != SYSID_UUV:
                continue  # the USV's own, or a broadcast: not the modem's
            if self.store is not None and is_stored(m):
                answers += self._store(m, t_ns)
                continue
            if self._resent(m, t_ns):
                self.counters["relay_resend_held"] += 1
                continue
            if self._send_down(bytes(m.get_msgbuf()), due):
                self.counters["relayed_down"] += 1
        return self._as_uuv.pack_all(answers)

    def _send_down(self, frame: bytes, due_ns: int) -> bool:
        try:
            self.outbox.put(self._fragmenter.fragments(frame), due_ns)
        except ValueError:
            self.counters["relay_too_long"] += 1
            return False
        return True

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

    @property
    def idle(self) -> bool:
        """Nothing waits for a tick: no fragment in the outbox, no delivery, no answer."""
        return not self.outbox and self.delivery is None and not self._replies

    def release(self, now_ns: int) -> list[tuple[int, bytes]]:
        """The fragments for the modem now: (hand-over time, fragment)."""
        return self.outbox.release(now_ns)

    # ------------------------------------------------------------------ store and forward
    def _store(self, m, t_ns: int) -> list:
        answers, upload = self.store.handle(m, t_ns)
        if upload is not None:
            self._deliver(upload, t_ns)
            answers.append(self._text(mav2.MAV_SEVERITY_INFO, f"{RELAY_STORED}: {len(upload.items)} items"))
        return answers

    def _deliver(self, upload: StoredUpload, t_ns: int) -> None:
        if self.delivery is not None and not self.delivery.done:
            self.counters["upload_superseded"] += 1
            self._count(self.delivery)
            self.notes.append("a new upload replaces the one still on its way to the UUV")
        self.counters["upload_stored"] += 1
        self.resume(upload, t_ns)

    def resume(self, upload: StoredUpload, t_ns: int) -> None:
        """Hand `upload` on to the UUV from its start (MISSION_COUNT) at t_ns (also: a stored upload that a
        previous process of this relay had not delivered, relay_storage.py)."""
        hint = self.delivery.shortest_round_trip_ns if self.delivery is not None else None  # one it supersedes
        self.delivery = UploadDelivery(self._as_relay.mav, upload, t_ns, self.retry_ns, self.tries, self.window, hint)
        self._copies = {}
        self._send_delivery([self.delivery.first()], t_ns)
        self.stored_changed = True

    def _send_delivery(self, sends: list[Send], t_ns: int) -> None:
        """The delivery's messages into the outbox: packed and fragmented afresh, or a copy's fragments again (of one
        in several fragments: a copy of a one-fragment frame completes nothing, and draws no answer from a UUV that
        has it)."""
        for send in sends:
            fragments = self._copies.get(send.seq) if not send.fresh else None
            if fragments is None or len(fragments) == 1:  # one fragment: nothing to complete, a fresh copy
                fragments = self._copies[send.seq] = self._fragmenter.fragments(self._as_relay.pack(send.msg))
            self.outbox.put(fragments, t_ns)

    @property
    def pending_upload(self) -> StoredUpload | None:
        """The upload on its way to the UUV (None: none)."""
        return self.delivery.upload if self.delivery is not None else None

    def tick(self, now_ns: int) -> tuple[bytes, int]:
        """At the clock's now_ns: the UUV's answers to the relay and a silence's deadline that are due (at most the
        outbox's lead ahead), acted on in time order (their sends into the outbox); returns the verdict for the
        ground station, if one came, and its data time (b"", 0 if none)."""
        horizon, t = now_ns + self.outbox.lead_ns, now_ns
        d = self.delivery
        while d is not None and not d.done:
            reply_ns = self._replies[0][0] if self._replies else None
            deadline = d.deadline_ns
            if reply_ns is not None and reply_ns <= min(deadline, horizon):
                t, _, m = self._replies.pop(0)
                sends = d.on_reply(m, t)
            elif deadline <= horizon:
                t, sends = deadline, d.on_silence(deadline)
            else:
                break
            self._send_delivery(sends, t)
        while self._replies and self._replies[0][0] <= horizon:  # for no delivery (any longer): not ours to act on
            self._replies.pop(0)
            self.counters["relay_replies_unwanted"] += 1
        if d is None or not d.done:
            return b"", 0
        self.delivery, self.stored_changed = None, True
        outcome = "failed" if d.failed else "delivered" if d.result == mav2.MAV_MISSION_ACCEPTED else "refused"
        self.counters[f"upload_{outcome}"] += 1
        self._count(d)
        text = d.verdict((t - d.upload.stored_ns) / 1e9)
        self.notes.append(text)
        severity = mav2.MAV_SEVERITY_INFO if outcome == "delivered" else mav2.MAV_SEVERITY_WARNING
        return self._as_uuv.pack(self._text(severity, text)), t

    def _count(self, d: UploadDelivery) -> None:
        """A delivery's figures into the relay's counters, once it ended or was superseded."""
        for name in ("resends", "repeated_requests", "fast_resends", "stale_requests", "stale_acks"):
            self.counters[f"upload_{name}"] += getattr(d, name)

    def _text(self, severity: int, text: str):
        return self._as_uuv.mav.statustext_encode(severity, text.encode()[:50])

    # ------------------------------------------------------------------ up
    def up(self, fragment: bytes, rx_ns: int) -> bytes:
        """A fragment from the UUV delivered at rx_ns -> the UUV's verified frames it completes for the ground
        station (or b""); its answers to the relay wait for their tick."""
        frame = self._reassembler.add(fragment, rx_ns)
        if frame is None:
            return b""
        out = []
        for m in self._up.parse(frame):
            if m.get_srcSystem() != SYSID_UUV:
                continue
            if (getattr(m, "target_system", None), getattr(m, "target_component", None)) == (SYSID_USV, COMP_RELAY):
                bisect.insort(self._replies, (rx_ns + self.reply_age_ns, next(self._arrivals), m))
                self.counters["relay_replies"] += 1
                continue
            out.append(bytes(m.get_msgbuf()))
        self.counters["relayed_up"] += len(out)
        return b"".join(out)

    def all_counters(self) -> Counter:
        total = Counter(self.counters)
        total.update(self._reassembler.counters)
        total["relay_late"] = self.outbox.late
        total["relay_outbox_drop"] = self.outbox.dropped
        for direction, codec in (("down", self._down), ("up", self._up)):
            total.update({f"{direction}:{k}": v for k, v in codec.counters.items() if k not in ("accepted", "sent")})
        return total
