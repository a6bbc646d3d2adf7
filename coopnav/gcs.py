"""Ground-station client over the Zenoh bus (signed MAVLink): mission upload, commands, status.

The GCS is outside the simulation, so its timeouts are wall-clock (uploads happen
before the simulation clock starts). Frames go to `<vehicle>/mavlink/in/gcs` and come
back on `<vehicle>/mavlink/out`; with via_usv (a submerged UUV) they go to the USV
(`usv/mavlink/in/gcs`), whose acoustic modem relays them, and the UUV's answers come back
through it (`usv/mavlink/relayed`), seconds of sim time later: resends are spaced at least
ACOUSTIC_RETRY_S apart. Retries re-send the last unanswered message; the
vehicle side is idempotent (it re-requests the item it still needs).

    with bus.open_session(router) as session:
        upload_and_start(session, "uuv", items, "default", timeout_s=20)
"""

from __future__ import annotations

import queue
import time

from coopnav import bus, high_latency, mavlink, schemas
from coopnav import mission as M
from coopnav.mavlink import COMP_AUTOPILOT, COMP_GCS, LINK_GCS_CLIENT, SYSID_GCS, VEHICLE_SYSIDS, MavlinkCodec
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mission_upload import MISSION_RESULT_NAMES, MissionUpload, relay_verdict

FRAME_TYPE = "coopnav.v1.MavlinkFrame"
ACOUSTIC_RETRY_S = 10.0  # wall s between resends through the USV's modem (a round trip is seconds of sim time)
RESULT_NAMES = {v: k for k, v in vars(mav2).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


class GcsError(Exception):
    """A ground-station operation failed (timeout, refusal): one readable line."""


class GcsClient:
    def __init__(self, session, vehicle: str, key: str | bytes = mavlink.DEFAULT_KEY, link_id: int = LINK_GCS_CLIENT,
                 via_usv: bool = False):  # fmt: skip
        if vehicle not in VEHICLE_SYSIDS:
            raise GcsError(f"unknown vehicle {vehicle!r} (expected one of {', '.join(VEHICLE_SYSIDS)})")
        if via_usv and vehicle != "uuv":
            raise GcsError(f"only the UUV is reached through the USV's modem, not the {vehicle}")
        secret = key if isinstance(key, bytes) else mavlink.load_key(key)
        self.vehicle, self.target = vehicle, VEHICLE_SYSIDS[vehicle]
        self.codec = MavlinkCodec(SYSID_GCS, COMP_GCS, secret, link_id)
        self.mav = self.codec.mav
        self._rx: queue.SimpleQueue = queue.SimpleQueue()
        self._pub = session.declare_publisher(
            f"{'usv' if via_usv else vehicle}/mavlink/in/gcs", encoding=bus.encoding_for(FRAME_TYPE)
        )
        self._sub = session.declare_subscriber(
            "usv/mavlink/relayed" if via_usv else f"{vehicle}/mavlink/out", lambda s: self._rx.put(s.payload.to_bytes())
        )
        self.retry_min_s = ACOUSTIC_RETRY_S if via_usv else 0.0
        self._version = schemas.versions().get(FRAME_TYPE, 1)

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ I/O
    def send(self, *msgs) -> None:
        frame = schemas.msgs.MavlinkFrame(data=self.codec.pack_all(msgs), source="gcs")
        frame.header.version = self._version
        self._pub.put(frame.SerializeToString())

    def receive(self, timeout_s: float) -> list:
        """Accepted messages from the vehicle arriving within timeout_s (at least one batch)."""
        try:
            payload = self._rx.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return []
        out = []
        while True:
            try:
                data = schemas.decode(FRAME_TYPE, payload).data
            except Exception:
                data = b""
            out += [m for m in self.codec.parse(data) if m.get_srcSystem() == self.target]
            try:
                payload = self._rx.get_nowait()
            except queue.Empty:
                return out

    def _exchange(self, first, handle, timeout_s: float, retry_s: float, what: str):
        """Send `first`, feed replies to handle(msg) -> (done, value, next_msg); retry on silence."""
        retry_s = max(retry_s, self.retry_min_s)
        deadline = time.monotonic() + timeout_s
        last, next_retry = first, time.monotonic() + retry_s
        self.send(last)
        while time.monotonic() < deadline:
            for msg in self.receive(min(retry_s, deadline - time.monotonic())):
                done, value, nxt = handle(msg)
                if done:
                    return value
                if nxt is not None:
                    last, next_retry = nxt, time.monotonic() + retry_s
                    self.send(nxt)
            if time.monotonic() >= next_retry:
                self.send(last)
                next_retry = time.monotonic() + retry_s
        raise GcsError(f"{self.vehicle}: no answer to {what} within {timeout_s:g} s (is the vehicle running?)")

    # ------------------------------------------------------------------ operations
    def upload(self, items: list[M.MissionItem], timeout_s: float = 20.0, retry_s: float = 0.5,
               mission_type: int = M.MISSION_TYPE) -> None:  # fmt: skip
        """The mission (or, mission_type RALLY, the rally points) onto the vehicle; GcsError if refused."""
        up = MissionUpload(self.mav, self.target, items, mission_type)
        what = "mission" if mission_type == M.MISSION_TYPE else "rally point list"

        def handle(msg):
            nxt = up.on_message(msg)
            return up.result is not None, up.result, nxt

        result = self._exchange(up.last, handle, timeout_s, retry_s, f"the {what} upload ({len(items)} items)")
        if result != mav2.MAV_MISSION_ACCEPTED:
            name = MISSION_RESULT_NAMES.get(result, str(result))
            raise GcsError(f"{self.vehicle}: {what} refused with {name} after {up.sent_items} items")

    def await_delivery(self, timeout_s: float) -> str:
        """Through the USV: the relay's word on the upload it stored for the UUV (the STATUSTEXT it sends in the
        UUV's name once the UUV has answered through the modem); GcsError on a refusal, a failed delivery or no
        word within timeout_s (wall clock)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            for msg in self.receive(left):
                if msg.get_type() != "STATUSTEXT" or msg.get_srcSystem() != self.target:
                    continue
                took = relay_verdict(msg.text)
                if took:
                    return msg.text
                if took is not None:
                    raise GcsError(f"{self.vehicle}: {msg.text}")
        raise GcsError(f"{self.vehicle}: no word of the delivery through the modem within {timeout_s:g} s")

    def command(self, command: int, *params: float, timeout_s: float = 5.0, retry_s: float = 0.5) -> int:
        p = (list(params) + [0.0] * 7)[:7]
        msg = self.mav.command_long_encode(self.target, COMP_AUTOPILOT, command, 0, *p)
        return self._exchange(msg, self._ack_of(command), timeout_s, retry_s, f"command {command}")

    def _ack_of(self, command: int):
        def handle(m):
            if m.get_type() == "COMMAND_ACK" and m.command == command and m.target_system in (0, SYSID_GCS):
                return True, m.result, None
            return False, None, None

        return handle

    def reposition(self, lat_deg: float, lon_deg: float, timeout_s: float = 5.0) -> None:
        """Keep station at a latitude/longitude (the USV; MAV_CMD_DO_REPOSITION as COMMAND_INT, 1e-7 deg)."""
        cmd = mav2.MAV_CMD_DO_REPOSITION
        msg = self.mav.command_int_encode(self.target, COMP_AUTOPILOT, mav2.MAV_FRAME_GLOBAL, cmd, 0, 0, -1.0, 0.0,
                                          0.0, float("nan"), round(lat_deg * 1e7), round(lon_deg * 1e7), 0.0)  # fmt: skip
        result = self._exchange(msg, self._ack_of(cmd), timeout_s, 0.5, "reposition")
        if result != mav2.MAV_RESULT_ACCEPTED:
            raise GcsError(f"{self.vehicle}: reposition refused ({RESULT_NAMES.get(result, result)})")

    def set_home(self, lat_deg: float | None, lon_deg: float | None, timeout_s: float = 5.0):
        """Move the UUV's home (MAV_CMD_DO_SET_HOME as COMMAND_INT, 1e-7 deg; None: where it is now); returns
        the vehicle's HOME_POSITION."""
        cmd, here = mav2.MAV_CMD_DO_SET_HOME, lat_deg is None
        x, y = (0, 0) if here else (round(lat_deg * 1e7), round(lon_deg * 1e7))
        msg = self.mav.command_int_encode(self.target, COMP_AUTOPILOT, mav2.MAV_FRAME_GLOBAL, cmd, 0, 0,
                                          1.0 if here else 0.0, 0.0, 0.0, 0.0, x, y, 0.0)  # fmt: skip
        result = self._exchange(msg, self._ack_of(cmd), timeout_s, 0.5, "set home")
        if result != mav2.MAV_RESULT_ACCEPTED:
            raise GcsError(f"{self.vehicle}: set home refused ({RESULT_NAMES.get(result, result)})")
        return self.request(mav2.MAVLINK_MSG_ID_HOME_POSITION, timeout_s)

    def return_to_launch(self) -> None:
        self.command_ok(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, what="return to launch")

    def command_ok(self, command: int, *params: float, what: str, timeout_s: float = 5.0) -> None:
        result = self.command(command, *params, timeout_s=timeout_s)
        if result != mav2.MAV_RESULT_ACCEPTED:
            raise GcsError(f"{self.vehicle}: {what} refused ({RESULT_NAMES.get(result, result)})")

    def arm(self, armed: bool = True) -> None:
        self.command_ok(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if armed else 0.0, what="arm" if armed else "disarm")

    def start(self, first_item: int = 0) -> None:
        self.command_ok(mav2.MAV_CMD_MISSION_START, float(first_item), 0.0, what="mission start")

    def abort(self) -> None:
        self.command_ok(mav2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, what="abort")

    def request(self, msg_id: int, timeout_s: float = 5.0):
        """The vehicle's current `msg_id` message (MAV_CMD_REQUEST_MESSAGE)."""
        got = {}

        def handle(m):
            if m.get_msgId() == msg_id:
                got["msg"] = m
            if m.get_type() == "COMMAND_ACK" and m.command == mav2.MAV_CMD_REQUEST_MESSAGE:
                if m.result != mav2.MAV_RESULT_ACCEPTED:
                    return True, None, None
            return "msg" in got, got.get("msg"), None

        msg = self.mav.command_long_encode(self.target, COMP_AUTOPILOT, mav2.MAV_CMD_REQUEST_MESSAGE, 0,
                                           float(msg_id), 0, 0, 0, 0, 0, 0)  # fmt: skip
        return self._exchange(msg, handle, timeout_s, 0.5, f"a request for message {msg_id}")

    def download(self, timeout_s: float = 10.0, mission_type: int = M.MISSION_TYPE) -> list[M.MissionItem]:
        """The vehicle's mission (or, mission_type RALLY, its rally points)."""
        items: list[M.MissionItem] = []
        state = {"count": None}
        ty = mission_type

        def handle(m):
            kind = m.get_type()
            if getattr(m, "mission_type", ty) != ty:
                return False, None, None
            if kind == "MISSION_COUNT" and state["count"] is None:
                state["count"] = m.count
                if m.count == 0:
                    return True, [], None
                return False, None, self.mav.mission_request_int_encode(self.target, COMP_AUTOPILOT, 0, ty)
            if kind == "MISSION_ITEM_INT" and state["count"] is not None and m.seq == len(items):
                items.append(M.from_item_int(m))
                if len(items) == state["count"]:
                    self.send(self.mav.mission_ack_encode(self.target, COMP_AUTOPILOT, 0, ty))
                    return True, items, None
                return False, None, self.mav.mission_request_int_encode(self.target, COMP_AUTOPILOT, len(items), ty)
            return False, None, None

        first = self.mav.mission_request_list_encode(self.target, COMP_AUTOPILOT, ty)
        return self._exchange(first, handle, timeout_s, 0.5, "the mission download")

    def report(self, timeout_s: float = 5.0) -> dict:
        """Through the USV: the UUV's HIGH_LATENCY2, its periodic report up the modem or the answer to asking for
        one (MAV_CMD_REQUEST_MESSAGE), whichever comes first, as report_status() reads it."""
        return dict(vehicle=self.vehicle, **report_status(self.request(mav2.MAVLINK_MSG_ID_HIGH_LATENCY2, timeout_s)))

    def status(self, timeout_s: float = 5.0) -> dict:
        hb = self.request(mav2.MAVLINK_MSG_ID_HEARTBEAT, timeout_s)
        cur = self.request(mav2.MAVLINK_MSG_ID_MISSION_CURRENT, timeout_s)
        out = dict(
            vehicle=self.vehicle, sysid=self.target, mav_type=hb.type,
            armed=bool(hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED), custom_mode=hb.custom_mode,
            system_status=hb.system_status, mission_current=cur.seq, mission_total=cur.total,
            mission_state=cur.mission_state,
        )  # fmt: skip
        try:
            pos = self.request(mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, min(timeout_s, 2.0))
        except GcsError:
            pos = None
        if pos is not None:
            out.update(lat=pos.lat / 1e7, lon=pos.lon / 1e7, depth_m=-pos.relative_alt / 1000)
        return out


def report_status(m) -> dict:
    """status()'s fields from a UUV's HIGH_LATENCY2 (coopnav/high_latency.py): what it says of itself under water."""
    beat = high_latency.heartbeat_fields(m)
    t_s, lat, lon, depth = high_latency.position(m)
    return dict(
        sysid=m.get_srcSystem(), mav_type=beat.type, armed=bool(beat.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED),
        custom_mode=beat.custom_mode, system_status=beat.system_status, mission_current=m.wp_num, lat=lat, lon=lon,
        depth_m=depth, battery_pct=None if m.battery < 0 else m.battery, estimate_s=t_s,
        failures=[name for bit, name in high_latency.FAILURE_NAMES.items() if m.failure_flags & bit],
    )  # fmt: skip


def upload_and_start(
    session, vehicle: str, items: list[M.MissionItem], keyfile: str | None, timeout_s: float,
    rally: list[M.MissionItem] = (),
) -> None:  # fmt: skip
    """Upload `items` (and the rally points `rally`, if any) to `vehicle`, arm it and start the mission; GcsError
    on any failure.

    keyfile: key name or path (None = the default deployment key, deploy/keys/default.key).
    """
    deadline = time.monotonic() + timeout_s
    with GcsClient(session, vehicle, keyfile or mavlink.DEFAULT_KEY) as gcs:
        if rally:
            gcs.upload(list(rally), timeout_s=timeout_s, mission_type=M.RALLY_TYPE)
        gcs.upload(items, timeout_s=timeout_s)
        remaining = max(1.0, deadline - time.monotonic())
        gcs.command_ok(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, what="arm", timeout_s=remaining)
        gcs.command_ok(mav2.MAV_CMD_MISSION_START, 0.0, 0.0, what="mission start",
                       timeout_s=max(1.0, deadline - time.monotonic()))  # fmt: skip
