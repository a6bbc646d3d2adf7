"""A stand-in for QGroundControl: a plain pymavlink UDP GCS in its own process (for test_gateway).

    python tests/gcs_udp_peer.py PORT   -> prints one JSON line with what it saw and did

Listens on 127.0.0.1:PORT like QGroundControl (udpin), unsigned like a default QGC, waits for
both vehicles' heartbeats, reads both vehicles' AUTOPILOT_VERSION and parameters and the UUV's mode names, uploads a 3-waypoint mission to the UUV, arms it, starts
the mission and waits until the UUV's heartbeat reports mission mode.
"""

from __future__ import annotations

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

UUV, USV = 1, 2


def main(port: int, timeout_s: float = 30.0) -> dict:
    # the development dialect: common and the messages in progress QGroundControl knows (AVAILABLE_MODES)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                      dialect="development")  # fmt: skip
    m2 = mavutil.mavlink
    deadline = time.monotonic() + timeout_s
    out = {"heartbeats": {}, "capabilities": {}, "modes": [], "params": {}, "mission_ack": None, "arm_ack": None,
           "start_ack": None, "uuv_mode": None}  # fmt: skip

    def ask_mode(index: int):
        conn.mav.command_long_send(UUV, 1, m2.MAV_CMD_REQUEST_MESSAGE, 0, m2.MAVLINK_MSG_ID_AVAILABLE_MODES, index,
                                   0, 0, 0, 0, 0)  # fmt: skip
        return recv("AVAILABLE_MODES", lambda m: m.get_srcSystem() == UUV and m.mode_index == index)

    def recv(types, cond=lambda m: True):
        while time.monotonic() < deadline:
            m = conn.recv_match(type=types, blocking=True, timeout=0.5)
            if m is not None and cond(m):
                return m
        return None

    while len(out["heartbeats"]) < 2 and time.monotonic() < deadline:
        hb = recv("HEARTBEAT")
        if hb is not None and hb.get_srcSystem() in (UUV, USV):
            out["heartbeats"][str(hb.get_srcSystem())] = hb.type
    if len(out["heartbeats"]) < 2:
        return out
    for vehicle in (UUV, USV):  # what QGroundControl asks for when it connects: the protocols, then the parameters
        conn.mav.command_long_send(vehicle, 1, m2.MAV_CMD_REQUEST_MESSAGE, 0, m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                   0, 0, 0, 0, 0, 0)  # fmt: skip
        version = recv("AUTOPILOT_VERSION", lambda m, v=vehicle: m.get_srcSystem() == v)
        out["capabilities"][str(vehicle)] = None if version is None else version.capabilities
        if vehicle == UUV:  # its mode names, one by one from index 1 (QGroundControl's StandardModes)
            index = 1
            while index and (mode := ask_mode(index)) is not None:
                out["modes"].append(mode.mode_name)
                index = mode.mode_index + 1 if mode.mode_index < mode.number_modes else 0
        conn.mav.param_request_list_send(vehicle, 0)
        params: dict[int, str] = {}
        while (p := recv("PARAM_VALUE", lambda m, v=vehicle: m.get_srcSystem() == v)) is not None:
            params[p.param_index] = p.param_id
            if len(params) == p.param_count:
                break
        out["params"][str(vehicle)] = [params[i] for i in sorted(params)]
    # mission upload, the way QGroundControl does it
    lat0, lon0 = 37.5, 129.5
    wps = [(lat0 + 0.0005, lon0), (lat0 + 0.0005, lon0 + 0.0004), (lat0, lon0 + 0.0004)]
    conn.mav.mission_count_send(UUV, 1, len(wps), m2.MAV_MISSION_TYPE_MISSION)
    while time.monotonic() < deadline:
        m = recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], lambda m: m.get_srcSystem() == UUV)
        if m is None or m.get_type() == "MISSION_ACK":
            out["mission_ack"] = None if m is None else m.type
            break
        lat, lon = wps[m.seq]
        conn.mav.mission_item_int_send(UUV, 1, m.seq, m2.MAV_FRAME_GLOBAL_TERRAIN_ALT, m2.MAV_CMD_NAV_WAYPOINT,
                                       int(m.seq == 0), 1, 0, 5, 0, 0, int(lat * 1e7), int(lon * 1e7), 20.0,
                                       m2.MAV_MISSION_TYPE_MISSION)  # fmt: skip
    for name, cmd, p1 in (("arm_ack", m2.MAV_CMD_COMPONENT_ARM_DISARM, 1), ("start_ack", m2.MAV_CMD_MISSION_START, 0)):
        conn.mav.command_long_send(UUV, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0)
        ack = recv("COMMAND_ACK", lambda m, cmd=cmd: m.get_srcSystem() == UUV and m.command == cmd)
        out[name] = None if ack is None else ack.result
    hb = recv("HEARTBEAT", lambda m: m.get_srcSystem() == UUV and m.custom_mode == 1)
    if hb is not None:
        out["uuv_mode"] = {"custom_mode": hb.custom_mode, "armed": bool(hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED)}
    return out


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]))), flush=True)
