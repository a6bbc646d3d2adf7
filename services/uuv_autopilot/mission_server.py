"""Vehicle side of the MAVLink mission protocol (upload, download, clear), for the mission and the rally points.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(i) ... MISSION_ITEM_INT(i) -> MISSION_ACK.
Items are validated as they arrive; the first invalid one ends the transaction with the
matching MAV_MISSION_* error and the active mission stays as it was. Only a complete,
valid upload replaces it. An item that comes before the one asked for (a sender with a window of items
in flight, the USV's relay, whose first copy of an earlier item was lost) is kept until the gap is filled;
the answer asks for the one still needed, as for a duplicate. The last item sent again after the upload ended is answered with the
same MISSION_ACK again (its first was lost: through the USV's modem, a real possibility), as PX4 does. Timeouts and retries are the ground station's job (the vehicle
runs on simulation time, which may not be running yet while a mission is uploaded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav import mission as M
from coopnav.geoframe import GeoFrame, OutsideFrame, map_point
from coopnav.mavlink import mavlink2 as mav2

from .config import MissionLimits

MISSION, RALLY = M.MISSION_TYPE, M.RALLY_TYPE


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


def to_rally_points(items: list[M.MissionItem], geo: GeoFrame, limits: MissionLimits) -> list[tuple[float, float]]:
    """Validate a rally list (MAV_CMD_NAV_RALLY_POINT items at latitude/longitude) into map (north, east) points on
    the surface; raises MissionRejected(code) on the first bad item."""
    if len(items) > limits.max_rally_points:
        raise MissionRejected(mav2.MAV_MISSION_NO_SPACE, f"{len(items)} rally points > {limits.max_rally_points}")
    out = []
    for it in items:
        if it.command != M.CMD_RALLY:
            raise MissionRejected(mav2.MAV_MISSION_UNSUPPORTED, f"rally item {it.seq}: command {it.command}")
        if it.frame not in M.GLOBAL_FRAMES:
            raise MissionRejected(mav2.MAV_MISSION_UNSUPPORTED_FRAME, f"rally item {it.seq}: frame {it.frame}")
        ne = map_point(geo, it.x, it.y)
        if ne is None:
            raise MissionRejected(mav2.MAV_MISSION_INVALID_PARAM5_X, f"rally item {it.seq}: ({it.x}, {it.y}) is not "
                                  "on the map")  # fmt: skip
        north, east = ne
        if math.hypot(north, east) > limits.max_range_m:
            code = mav2.MAV_MISSION_INVALID_PARAM5_X
            raise MissionRejected(code, f"rally item {it.seq}: {math.hypot(north, east):.0f} m from the origin")
        out.append((north, east))
    return out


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
    """Holds the active mission and the rally points, and runs upload/download transactions with one GCS at a time
    (MAV_MISSION_TYPE_MISSION and _RALLY; a fence list is always empty)."""

    def __init__(self, mav, geo: GeoFrame, limits: MissionLimits):
        """`version` counts the changes of the mission: an upload of the mission it has already is none (the
        vehicle goes on with it)."""
        self.mav = mav  # pymavlink MAVLink object used only for *_encode
        self.geo = geo
        self.limits = limits
        self.items: list[M.MissionItem] = []
        self.waypoints: list[Waypoint] = []
        self.return_seq: int | None = None  # the mission ends with MAV_CMD_NAV_RETURN_TO_LAUNCH: its seq
        self.rally_items: list[M.MissionItem] = []
        self.rally_ne: list[tuple[float, float]] = []  # the rally points on the map (north, east), m
        self.version = 0  # increments on every accepted change of the mission (not of the rally points)
        self.last_result = ""
        self._pending: list[M.MissionItem] | None = None
        self._pending_type = MISSION
        self._count = 0
        self._partner = (0, 0)
        self._finished: tuple | None = None  # (partner, mission type, count, MAV_MISSION_*) of the last whole upload
        self._early: dict[int, M.MissionItem] = {}  # items of the upload that came before the one asked for

    def handle(self, msg) -> list:
        """Replies (pymavlink messages) to one mission-protocol message."""
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type not in (MISSION, RALLY):  # the fence: none (QGC asks)
            if kind == "MISSION_REQUEST_LIST":
                return [self.mav.mission_count_encode(src[0], src[1], 0, mission_type)]
            if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
                return [self._ack(src, mav2.MAV_MISSION_UNSUPPORTED, mission_type)]
            return []
        if kind == "MISSION_COUNT":
            return self._on_count(msg, src, mission_type)
        if kind == "MISSION_ITEM_INT":
            return self._on_item(msg, src, mission_type)
        if kind == "MISSION_CLEAR_ALL":
            self._commit([], mission_type)
            return [self._ack(src, mav2.MAV_MISSION_ACCEPTED, mission_type)]
        stored = self.items if mission_type == MISSION else self.rally_items
        if kind == "MISSION_REQUEST_LIST":
            return [self.mav.mission_count_encode(src[0], src[1], len(stored), mission_type)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if 0 <= msg.seq < len(stored):
                return [M.to_item_int(self.mav, stored[msg.seq], src[0], src[1], mission_type)]
            return [self._ack(src, mav2.MAV_MISSION_INVALID_SEQUENCE, mission_type)]
        if kind == "MISSION_ITEM":  # deprecated float form: ask for the INT form
            return [self.mav.mission_request_int_encode(src[0], src[1], msg.seq, mission_type)]
        return []  # MISSION_ACK of a download, and anything else, needs no reply

    def _check(self, items: list[M.MissionItem], mission_type: int):
        if mission_type == RALLY:
            return to_rally_points(items, self.geo, self.limits)
        return to_waypoints(items, self.geo, self.limits)

    def _on_count(self, msg, src, mission_type: int) -> list:
        most = self.limits.max_items if mission_type == MISSION else self.limits.max_rally_points
        if msg.count > most:
            self._pending = None
            self.last_result = f"refused: {msg.count} items > {most}"
            return [self._ack(src, mav2.MAV_MISSION_NO_SPACE, mission_type)]
        if msg.count == 0:
            self._pending = None
            self._commit([], mission_type)
            return [self._ack(src, mav2.MAV_MISSION_ACCEPTED, mission_type)]
        self._pending, self._pending_type, self._count, self._partner = [], mission_type, msg.count, src
        self._early = {}
        return [self.mav.mission_request_int_encode(src[0], src[1], 0, mission_type)]

    def _on_item(self, msg, src, mission_type: int) -> list:
        if self._pending is None or src != self._partner or mission_type != self._pending_type:
            if self._finished is not None and self._finished[:3] == (src, mission_type, msg.seq + 1):
                return [self._ack(src, self._finished[3], mission_type)]  # the last item again: its ACK was lost
            return []  # not in an upload of this list with this GCS: ignore (it will time out)
        expected = len(self._pending)
        if not expected <= msg.seq < self._count:  # a duplicate, or no item of this list: ask for the one we need
            return [self.mav.mission_request_int_encode(src[0], src[1], expected, mission_type)]
        item = M.from_item_int(msg)
        try:
            self._check([item], mission_type)
        except MissionRejected as e:
            self._pending = None
            self.last_result = f"refused: {e}"
            return [self._ack(src, e.code, mission_type)]
        self._early[msg.seq] = item  # one that came before the one we need waits for it (a window through the modem)
        while len(self._pending) in self._early:
            self._pending.append(self._early.pop(len(self._pending)))
        if len(self._pending) < self._count:
            return [self.mav.mission_request_int_encode(src[0], src[1], len(self._pending), mission_type)]
        items, self._pending = self._pending, None
        code = mav2.MAV_MISSION_ACCEPTED
        try:
            self._commit(items, mission_type)
        except MissionRejected as e:  # whole-mission checks (e.g. no waypoint at all)
            self.last_result, code = f"refused: {e}", e.code
        self._finished = (src, mission_type, len(items), code)
        return [self._ack(src, code, mission_type)]

    def _commit(self, items: list[M.MissionItem], mission_type: int = MISSION) -> None:
        if mission_type == RALLY:
            self.rally_items, self.rally_ne = items, to_rally_points(items, self.geo, self.limits)
            self.last_result = f"accepted {len(items)} rally points"
            return
        waypoints = to_waypoints(items, self.geo, self.limits)
        if items and not waypoints:
            raise MissionRejected(mav2.MAV_MISSION_INVALID, "mission has no waypoint")
        if items == self.items and self.version:  # the mission it runs, again (a relay's resend): no change
            self.last_result = f"accepted {len(items)} items (the same mission)"
            return
        self.items, self.waypoints = items, waypoints
        self.return_seq = items[-1].seq if items and items[-1].command == M.CMD_RETURN else None
        self.version += 1
        self.last_result = f"accepted {len(items)} items"

    def restore(self, items: list[M.MissionItem], rally: list[M.MissionItem] = ()) -> None:
        """The mission and rally points a previous process of this autopilot had accepted (from its storage),
        validated again."""
        try:
            self._commit(list(rally), RALLY)
        except MissionRejected as e:  # limits changed since: none, as after a refused upload
            self.last_result = f"stored rally points refused: {e}"
        try:
            self._commit(items)
        except MissionRejected as e:
            self.last_result = f"stored mission refused: {e}"

    def _ack(self, src, code: int, mission_type: int = MISSION):
        return self.mav.mission_ack_encode(src[0], src[1], code, mission_type)
