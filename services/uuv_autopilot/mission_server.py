"""Vehicle side of the MAVLink mission protocol (upload, download, clear).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(i) ... MISSION_ITEM_INT(i) -> MISSION_ACK.
Items are validated as they arrive; the first invalid one ends the transaction with the
matching MAV_MISSION_* error and the active mission stays as it was. Only a complete,
valid upload replaces it. Timeouts and retries are the ground station's job (the vehicle
runs on simulation time, which may not be running yet while a mission is uploaded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav import mission as M
from coopnav.geoframe import GeoFrame, OutsideFrame
from coopnav.mavlink import mavlink2 as mav2

from .config import MissionLimits

MISSION = mav2.MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True)
class Waypoint:
    """A mission waypoint in the map frame, ready for guidance."""

    seq: int  # index of the mission item
    north_m: float
    east_m: float
    vertical: str  # "depth" | "altitude"
    value_m: float  # depth below the surface or altitude above the seafloor, m
    radius_m: float  # acceptance radius, 0 = autopilot default
    speed_mps: float  # 0 = autopilot default
    hold_s: float = 0.0  # param1: time to hold at the waypoint once reached (no surge, its depth or altitude), s


class MissionRejected(Exception):
    def __init__(self, code: int, why: str):
        super().__init__(why)
        self.code = code


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def to_waypoints(items: list[M.MissionItem], geo: GeoFrame, limits: MissionLimits) -> list[Waypoint]:
    """Validate a whole mission and convert it; raises MissionRejected(code) on the first bad item."""
    out: list[Waypoint] = []
    speed = 0.0
    for k, it in enumerate(items):
        if it.command == M.CMD_RETURN:  # home is the vehicle's (HOME_POSITION): nothing in the item to check
            if k != len(items) - 1:
                raise MissionRejected(mav2.MAV_MISSION_INVALID_SEQUENCE,
                                      f"item {it.seq}: return to launch must be the last item")  # fmt: skip
            continue
        if it.command == M.CMD_CHANGE_SPEED:
            if not (_finite(it.param2) and 0 < it.param2 <= limits.max_speed_mps):
                raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: speed {it.param2}")
            speed = it.param2
            continue
        if it.command != M.CMD_WAYPOINT:
            raise MissionRejected(mav2.MAV_MISSION_UNSUPPORTED, f"item {it.seq}: command {it.command}")
        if it.frame not in M.SUPPORTED_FRAMES:
            raise MissionRejected(mav2.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame}")
        if not _finite(it.param1) or it.param1 < 0:
            raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: hold time {it.param1}")
        if not _finite(it.param2) or it.param2 < 0:
            raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM2, f"item {it.seq}: radius {it.param2}")
        if it.frame in M.GLOBAL_FRAMES:
            if not (_finite(it.x) and abs(it.x) <= 90):
                raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM5_X, f"item {it.seq}: latitude {it.x}")
            if not (_finite(it.y) and abs(it.y) <= 180):
                raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM6_Y, f"item {it.seq}: longitude {it.y}")
            try:
                north, east = geo.to_ned(it.x, it.y)
            except OutsideFrame:  # far outside the map CRS's zone: not a waypoint of this survey
                code = mav2.MAV_MISSION_INVALID_PARAM5_X
                raise MissionRejected(code, f"item {it.seq}: ({it.x}, {it.y}) is not on the map") from None
        else:
            if not _finite(it.x):
                raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM5_X, f"item {it.seq}: north {it.x}")
            if not _finite(it.y):
                raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM6_Y, f"item {it.seq}: east {it.y}")
            north, east = it.x, it.y
        if math.hypot(north, east) > limits.max_range_m:
            code = mav2.MAV_MISSION_INVALID_PARAM5_X
            raise MissionRejected(code, f"item {it.seq}: {math.hypot(north, east):.0f} m from the origin")
        if not _finite(it.z):
            raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: z {it.z}")
        if it.frame in M.ALTITUDE_FRAMES:
            vertical, value = "altitude", it.z
            ok = limits.min_altitude_m <= value <= limits.max_depth_m
        else:
            vertical, value = "depth", (it.z if it.frame == M.FRAME_LOCAL_NED else -it.z)
            ok = 0.0 <= value <= limits.max_depth_m
        if not ok:
            raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: {vertical} {value} m")
        out.append(Waypoint(it.seq, north, east, vertical, value, it.param2, speed, it.param1))
    return out


class MissionServer:
    """Holds the active mission and runs upload/download transactions with one GCS at a time."""

    def __init__(self, mav, geo: GeoFrame, limits: MissionLimits):
        self.mav = mav  # pymavlink MAVLink object used only for *_encode
        self.geo = geo
        self.limits = limits
        self.items: list[M.MissionItem] = []
        self.waypoints: list[Waypoint] = []
        self.return_seq: int | None = None  # the mission ends with MAV_CMD_NAV_RETURN_TO_LAUNCH: its seq
        self.version = 0  # increments on every accepted change of the mission
        self.last_result = ""
        self._pending: list[M.MissionItem] | None = None
        self._count = 0
        self._partner = (0, 0)

    def handle(self, msg) -> list:
        """Replies (pymavlink messages) to one mission-protocol message."""
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", MISSION)
        if kind == "MISSION_REQUEST_LIST" and mission_type != MISSION:  # fence / rally: none (QGC asks)
            return [self.mav.mission_count_encode(src[0], src[1], 0, mission_type)]
        if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL") and mission_type != MISSION:
            return [self._ack(src, mav2.MAV_MISSION_UNSUPPORTED, mission_type)]
        if kind == "MISSION_COUNT":
            return self._on_count(msg, src)
        if kind == "MISSION_ITEM_INT":
            return self._on_item(msg, src)
        if kind == "MISSION_CLEAR_ALL":
            self._commit([])
            return [self._ack(src, mav2.MAV_MISSION_ACCEPTED)]
        if kind == "MISSION_REQUEST_LIST":
            return [self.mav.mission_count_encode(src[0], src[1], len(self.items), MISSION)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if 0 <= msg.seq < len(self.items):
                return [M.to_item_int(self.mav, self.items[msg.seq], src[0], src[1])]
            return [self._ack(src, mav2.MAV_MISSION_INVALID_SEQUENCE)]
        if kind == "MISSION_ITEM":  # deprecated float form: ask for the INT form
            return [self.mav.mission_request_int_encode(src[0], src[1], msg.seq, MISSION)]
        return []  # MISSION_ACK of a download, and anything else, needs no reply

    def _on_count(self, msg, src) -> list:
        if msg.count > self.limits.max_items:
            self._pending = None
            self.last_result = f"refused: {msg.count} items > {self.limits.max_items}"
            return [self._ack(src, mav2.MAV_MISSION_NO_SPACE)]
        if msg.count == 0:
            self._pending = None
            self._commit([])
            return [self._ack(src, mav2.MAV_MISSION_ACCEPTED)]
        self._pending, self._count, self._partner = [], msg.count, src
        return [self.mav.mission_request_int_encode(src[0], src[1], 0, MISSION)]

    def _on_item(self, msg, src) -> list:
        if self._pending is None or src != self._partner:
            return []  # not in an upload with this GCS: ignore (it will time out)
        expected = len(self._pending)
        if msg.seq != expected:  # duplicate or skipped item: ask again for the one we need
            return [self.mav.mission_request_int_encode(src[0], src[1], expected, MISSION)]
        item = M.from_item_int(msg)
        try:
            to_waypoints([item], self.geo, self.limits)
        except MissionRejected as e:
            self._pending = None
            self.last_result = f"refused: {e}"
            return [self._ack(src, e.code)]
        self._pending.append(item)
        if len(self._pending) < self._count:
            return [self.mav.mission_request_int_encode(src[0], src[1], expected + 1, MISSION)]
        items, self._pending = self._pending, None
        try:
            self._commit(items)
        except MissionRejected as e:  # whole-mission checks (e.g. no waypoint at all)
            self.last_result = f"refused: {e}"
            return [self._ack(src, e.code)]
        return [self._ack(src, mav2.MAV_MISSION_ACCEPTED)]

    def _commit(self, items: list[M.MissionItem]) -> None:
        waypoints = to_waypoints(items, self.geo, self.limits)
        if items and not waypoints:
            raise MissionRejected(mav2.MAV_MISSION_INVALID, "mission has no waypoint")
        self.items, self.waypoints = items, waypoints
        self.return_seq = items[-1].seq if items and items[-1].command == M.CMD_RETURN else None
        self.version += 1
        self.last_result = f"accepted {len(items)} items"

    def restore(self, items: list[M.MissionItem]) -> None:
        """The mission a previous process of this autopilot had accepted (from its storage), validated again."""
        try:
            self._commit(items)
        except MissionRejected as e:  # limits changed since: no mission, as after a refused upload
            self.last_result = f"stored mission refused: {e}"

    def _ack(self, src, code: int, mission_type: int = MISSION):
        return self.mav.mission_ack_encode(src[0], src[1], code, mission_type)
