"""The UUV's modes as a ground station names and selects them (coopnav/mavlink_modes.py): its HEARTBEAT custom_mode
is the index in CUSTOM_MODES["uuv"]. Selecting one is the command that enters it: mission is MISSION_START from the
first item (from a return or an abort, from the item it was heading for when the return or the abort began; when
holding, DO_PAUSE_CONTINUE 1: on where it paused), hold DO_PAUSE_CONTINUE 0, return
NAV_RETURN_TO_LAUNCH, abort DO_FLIGHTTERMINATION; idle and complete are entered by the vehicle only (disarmed, the
mission done)."""

from __future__ import annotations

from coopnav.mavlink import CUSTOM_MODES
from coopnav.mavlink import mavlink2 as mav2
from coopnav.mavlink_modes import Mode

_M = CUSTOM_MODES["uuv"].index
MODES = [
    Mode(_M("idle"), "Idle", selectable=False),
    Mode(_M("mission"), "Mission", mav2.MAV_STANDARD_MODE_MISSION),
    Mode(_M("hold"), "Hold", mav2.MAV_STANDARD_MODE_POSITION_HOLD),
    Mode(_M("abort"), "Abort (surface)"),
    Mode(_M("complete"), "Complete", selectable=False),
    Mode(_M("return"), "Return", mav2.MAV_STANDARD_MODE_SAFE_RECOVERY),
]


def entering_command(name: str, mode_now: str, resume_seq: int = -1) -> tuple[int, float]:
    """The (MAV_CMD, param1) that enters mode `name` from mode_now; resume_seq: the item a return or an abort left
    (>= 0), where the mission goes on from, as ArduPilot's AUTO after an RTL."""
    if name == "mission":
        if mode_now == "hold":
            return mav2.MAV_CMD_DO_PAUSE_CONTINUE, 1.0
        return mav2.MAV_CMD_MISSION_START, float(max(resume_seq, 0)) if mode_now in ("return", "abort") else 0.0
    return {"hold": (mav2.MAV_CMD_DO_PAUSE_CONTINUE, 0.0), "return": (mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0),
            "abort": (mav2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)}[name]  # fmt: skip
