"""The USV relay hands a stored mission upload on to the submerged UUV (pure: no zenoh), as a ground station
would, through the modem: MISSION_COUNT, then each item the UUV asks for, until its MISSION_ACK
(coopnav.mission_upload.MissionUpload, signed by the relay, 2/191, so the UUV answers the relay).

Stop and wait: only a request for a later item than any before moves the delivery on. A repeated request is the
UUV's echo of an item that came twice (a duplicate on the link, or our resend): answering it too would send every
later item twice (TFTP's "sorcerer's apprentice"). When nothing moves it on for `retry_ns` after a send, the last
message goes again, up to `tries` sends of it; then the delivery has failed. Times are data times: the relay acts
on a reply at a fixed age after its delivery, and on a silence at its deadline (relay.py).
"""

from __future__ import annotations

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


class UploadDelivery:
    def __init__(self, mav, upload: StoredUpload, start_ns: int, retry_ns: int, tries: int):
        self.upload = upload
        self._up = MissionUpload(mav, SYSID_UUV, upload.items, upload.mission_type, own_sysid=SYSID_USV)
        self.retry_ns, self.max_tries = retry_ns, tries
        self.sent_ns, self.tries = start_ns, 1
        self._asked = -1  # the latest item the UUV asked for
        self.failed = False
        self.resends = 0
        self.repeated_requests = 0
        self.stale_requests = 0

    @property
    def result(self) -> int | None:
        """The UUV's MAV_MISSION_* verdict (None: none yet)."""
        return self._up.result

    @property
    def done(self) -> bool:
        return self.failed or self.result is not None

    def first(self):
        """The message that starts it (MISSION_COUNT), to send at start_ns."""
        return self._up.last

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
                return []
            self._asked = msg.seq
        nxt = self._up.on_message(msg)
        if nxt is None:
            return []
        self.sent_ns, self.tries = t_ns, 1
        return [nxt]

    @property
    def deadline_ns(self) -> int | None:
        """When silence sends the last message again (or fails the delivery); None once done."""
        return None if self.done else self.sent_ns + self.retry_ns

    def on_silence(self, t_ns: int) -> list:
        """At the deadline t_ns: the last message again, or nothing (failed) after its tries."""
        if self.done:
            return []
        if self.tries >= self.max_tries:
            self.failed = True
            return []
        self.sent_ns, self.tries = t_ns, self.tries + 1
        self.resends += 1
        return [self._up.last]

    def verdict(self, elapsed_s: float) -> str:
        """The ground station's STATUSTEXT on the outcome (at most 50 characters)."""
        what = "mission" if self.upload.mission_type == M.MISSION_TYPE else "rally points"
        n = len(self.upload.items)
        if self.result == mav2.MAV_MISSION_ACCEPTED:
            return f"{RELAY_TOOK} {what}: {n} items, {elapsed_s:.0f} s via modem"
        if self.result is not None:
            name = MISSION_RESULT_NAMES.get(self.result, str(self.result)).removeprefix("MAV_MISSION_")
            return f"{RELAY_REFUSED} {what}: {name}"
        step = "count" if self._asked < 0 else f"item {self._asked}"
        return f"{what} {RELAY_NOT_DELIVERED} after {step}"
