"""The USV's states as a ground station names them (coopnav/mavlink_modes.py): its HEARTBEAT custom_mode is the index
in CUSTOM_MODES["usv"]. The follower chooses its state itself from what it hears of the UUV; a ground station can ask
only for Follow (as MAV_CMD_DO_FOLLOW: no station), the station comes with a point (MAV_CMD_DO_REPOSITION)."""

from __future__ import annotations

from coopnav.mavlink import CUSTOM_MODES
from coopnav.mavlink_modes import Mode

_M = CUSTOM_MODES["usv"].index
MODES = [
    Mode(_M("wait"), "Wait", selectable=False),  # no fix of the UUV yet
    Mode(_M("follow"), "Follow"),
    Mode(_M("hold"), "Hold", selectable=False),  # fixes stopped: holding where it is
    Mode(_M("seek"), "Seek", selectable=False),  # heading for the UUV's reported position
    Mode(_M("station"), "Station", selectable=False),  # keeping the station a ground station gave
]
