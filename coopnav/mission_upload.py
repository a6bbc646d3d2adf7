"""The ground station's side of MAVLink's mission upload (pure: no bus): MISSION_COUNT, then each item the
vehicle asks for (MISSION_REQUEST_INT), until its MISSION_ACK. Used by the GCS client (coopnav.gcs), and by the
USV's relay, which hands a stored upload on to the submerged UUV in the ground station's place
(services/usv_usbl/upload_delivery.py)."""

from __future__ import annotations

from coopnav import mission as M
from coopnav.mavlink import COMP_AUTOPILOT, SYSID_GCS
from coopnav.mavlink import mavlink2 as mav2

# The USV relay's STATUSTEXTs on an upload it stored for the UUV (in the UUV's name): stored, then one verdict.
RELAY_STORED = "stored at the USV for the UUV"
RELAY_TOOK = "UUV took the"
RELAY_REFUSED = "UUV refused the"
RELAY_NOT_DELIVERED = "not delivered: UUV silent"


def relay_verdict(text: str) -> bool | None:
    """A STATUSTEXT's word on an upload the relay stored: True the UUV took it, False it refused it or was not
    reached, None no verdict (another text)."""
    if text.startswith(RELAY_TOOK):
        return True
    if text.startswith(RELAY_REFUSED) or RELAY_NOT_DELIVERED in text:
        return False
    return None


MISSION_RESULT_NAMES = {
    v: k for k, v in vars(mav2).items()
    if k.startswith("MAV_MISSION_") and not k.startswith("MAV_MISSION_TYPE") and isinstance(v, int)
}  # fmt: skip


class MissionUpload:
    """Feed it the vehicle's messages; `last` is the message to send (again, on silence)."""

    def __init__(self, mav, target: int, items: list[M.MissionItem], mission_type: int = M.MISSION_TYPE,
                 own_sysid: int = SYSID_GCS):  # fmt: skip
        self.mav, self.target, self.items, self.mission_type = mav, target, M.renumber(items), mission_type
        self.own_sysid = own_sysid  # the vehicle's answers are addressed to it
        self.last = mav.mission_count_encode(target, COMP_AUTOPILOT, len(self.items), mission_type)
        self.result: int | None = None  # MAV_MISSION_* once the vehicle has acknowledged
        self.sent_items = 0

    def on_message(self, msg):
        """The next message to send, or None."""
        kind = msg.get_type()
        if msg.get_srcSystem() != self.target or getattr(msg, "target_system", self.own_sysid) != self.own_sysid:
            return None
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self.result is None:
            if not 0 <= msg.seq < len(self.items) or getattr(msg, "mission_type", self.mission_type) != self.mission_type:
                return None
            self.last = self.item(msg.seq)
            return self.last
        if kind == "MISSION_ACK" and self.result is None and msg.mission_type == self.mission_type:
            if msg.type != mav2.MAV_MISSION_ACCEPTED or self.sent_items == len(self.items):
                self.result = msg.type
        return None

    def item(self, seq: int):
        """The item `seq` (counted as sent)."""
        self.sent_items = max(self.sent_items, seq + 1)
        return M.to_item_int(self.mav, self.items[seq], self.target, COMP_AUTOPILOT, self.mission_type)
