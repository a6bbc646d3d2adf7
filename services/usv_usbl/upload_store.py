"""The USV relay's store-and-forward mission upload, the ground station's side (pure: no zenoh).

Relayed item by item, a mission upload to a submerged UUV takes one acoustic round trip per item (the UUV's
MISSION_REQUEST_INT up the modem, the item down: 5-12 s each on `typical` and `harsh`), longer than a ground
station waits (QGroundControl resends after about a second and a half and gives up after five). So the relay
takes the upload in the UUV's place, as the UUV's mission server would (services/uuv_autopilot/mission_server.py:
MISSION_COUNT -> MISSION_REQUEST_INT(i) ... MISSION_ITEM_INT(i) -> MISSION_ACK), answering over the radio at once,
signed in the UUV's name (1/1) on the relay's signing link, and hands the stored list on to the UUV through the
modem (upload_delivery.py).

Its MISSION_ACK ACCEPTED means "stored at the USV for the UUV": MAVLink has no "pending" result, and a ground
station waiting for the UUV's own verdict would have given up long before it came. The UUV checks the items
against its limits as ever; its verdict follows as a STATUSTEXT in its name. Only the mission and the rally
points are stored (a fence upload goes through, and the UUV refuses it); MISSION_CLEAR_ALL and downloads are
relayed as they come.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from coopnav import mission as M
from coopnav.mavlink import mavlink2 as mav2

STORED_TYPES = (M.MISSION_TYPE, M.RALLY_TYPE)
STORED_MESSAGES = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM")


@dataclass
class StoredUpload:
    """A ground station's complete upload, waiting to go down to the UUV."""

    items: list[M.MissionItem]
    mission_type: int
    source: tuple[int, int]  # the ground station's (sysid, compid)
    stored_ns: int  # data time the last item came


@dataclass
class _Collecting:
    source: tuple[int, int]
    mission_type: int
    count: int
    items: list[M.MissionItem] = field(default_factory=list)


def is_stored(msg) -> bool:
    """Whether the relay takes `msg` (a ground station's, for the UUV) itself rather than relaying it."""
    return msg.get_type() in STORED_MESSAGES and getattr(msg, "mission_type", M.MISSION_TYPE) in STORED_TYPES


class UploadStore:
    def __init__(self, mav, max_items: int):
        self.mav = mav  # the relay's MAVLink object in the UUV's name, for *_encode only
        self.max_items = max_items
        self._collecting: _Collecting | None = None
        self._last_stored: tuple | None = None  # (source, mission_type, count) of the last complete upload

    def handle(self, msg, t_ns: int) -> tuple[list, StoredUpload | None]:
        """A ground station's upload message (is_stored) at data time t_ns -> (its answers, the upload it
        completes or None)."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", M.MISSION_TYPE)
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if msg.count > self.max_items:
                self._collecting = None
                return [self._ack(src, mav2.MAV_MISSION_NO_SPACE, mission_type)], None
            self._collecting = _Collecting(src, mission_type, msg.count)
            if msg.count == 0:  # a clear by an empty upload: stored at once
                return self._complete(t_ns)
            return [self._request(src, 0, mission_type)], None
        c = self._collecting
        if c is None or (src, mission_type) != (c.source, c.mission_type):
            if kind == "MISSION_ITEM_INT" and self._last_stored == (src, mission_type, msg.seq + 1):
                return [self._ack(src, mav2.MAV_MISSION_ACCEPTED, mission_type)], None  # its ACK was lost: again
            return [], None  # not in an upload with this ground station: ignored (it will time out)
        expected = len(c.items)
        if kind == "MISSION_ITEM" or msg.seq != expected:  # the float form, or a duplicate or skipped item
            return [self._request(src, expected, mission_type)], None
        c.items.append(M.from_item_int(msg))
        if len(c.items) < c.count:
            return [self._request(src, expected + 1, mission_type)], None
        return self._complete(t_ns)

    def _complete(self, t_ns: int) -> tuple[list, StoredUpload]:
        c, self._collecting = self._collecting, None
        self._last_stored = (c.source, c.mission_type, c.count)
        return [self._ack(c.source, mav2.MAV_MISSION_ACCEPTED, c.mission_type)], StoredUpload(
            c.items, c.mission_type, c.source, t_ns)

    def _request(self, src, seq: int, mission_type: int):
        return self.mav.mission_request_int_encode(src[0], src[1], seq, mission_type)

    def _ack(self, src, code: int, mission_type: int):
        return self.mav.mission_ack_encode(src[0], src[1], code, mission_type)
