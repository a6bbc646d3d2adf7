"""MAVLink's standard modes protocol: AVAILABLE_MODES (message 435) names a vehicle's custom modes (its HEARTBEAT
custom_mode) for a ground station, with the standard mode each one is, if any, and whether a user may select it
(MAV_CMD_DO_SET_MODE with that custom mode, or MAV_CMD_DO_SET_STANDARD_MODE).

QGroundControl asks for them one by one when it connects (its StandardModes: REQUEST_MESSAGE 435, param2 the mode
index from 1, until mode_index reaches number_modes); a generic autopilot that does not answer shows no mode names
and no mode menu. AVAILABLE_MODES itself is defined in coopnav/mavlink_extra.py (this pymavlink's common dialect
lacks it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coopnav.mavlink import mavlink2
from coopnav.mavlink_extra import MAVLINK_MSG_ID_AVAILABLE_MODES, MAVLink_available_modes_message

NON_STANDARD = mavlink2.MAV_STANDARD_MODE_NON_STANDARD
NOT_USER_SELECTABLE = 2  # MAV_MODE_PROPERTY_NOT_USER_SELECTABLE (development.xml's MAV_MODE_PROPERTY)
__all__ = ["MAVLINK_MSG_ID_AVAILABLE_MODES", "NON_STANDARD", "NOT_USER_SELECTABLE", "Mode", "available_modes",
           "mode_asked"]  # fmt: skip


@dataclass(frozen=True)
class Mode:
    custom_mode: int  # the HEARTBEAT's custom_mode
    name: str  # what a ground station shows (at most 35 characters)
    standard_mode: int = NON_STANDARD  # MAV_STANDARD_MODE_*
    selectable: bool = True  # a user may ask for it (else it is entered by the vehicle itself)


def available_modes(modes: list[Mode], index: int) -> list | None:
    """The AVAILABLE_MODES of mode `index` (1-based), or all of them for index 0; None for an index out of range."""
    if not 0 <= index <= len(modes):
        return None
    chosen = range(1, len(modes) + 1) if index == 0 else [index]
    return [MAVLink_available_modes_message(len(modes), i, m.standard_mode, m.custom_mode,
                                            0 if m.selectable else NOT_USER_SELECTABLE, m.name.encode())
            for i, m in ((i, modes[i - 1]) for i in chosen)]  # fmt: skip


def mode_asked(modes: list[Mode], msg) -> Mode | None:
    """The selectable mode a DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED, param2 custom mode) or a
    DO_SET_STANDARD_MODE (param1 standard mode) asks for; None if it names none."""
    if msg.command == mavlink2.MAV_CMD_DO_SET_MODE:
        if not math.isfinite(msg.param1) or not int(msg.param1) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        found = [m for m in modes if m.custom_mode == msg.param2]
    else:
        found = [m for m in modes if m.standard_mode != NON_STANDARD and m.standard_mode == msg.param1]
    return found[0] if found and found[0].selectable else None
