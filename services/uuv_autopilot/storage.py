"""The autopilot's mission and progress on disk, taken up by a restarted uuv_autopilot process.

A real vehicle keeps its mission in storage (PX4's dataman, ArduPilot's EEPROM): a restarted
controller does not forget it. Before, a restarted autopilot here had no mission and left the UUV
idle where it was. The shell writes `<run dir>/state/uuv_autopilot.json` (coopnav.runstate) after
every MAVLink frame it handles (an upload, arm, start, pause, abort), after every control step that
reached an item and every `storage_period_s` of sim time; a restarted process reads it at its start
and the core takes it up at its first control step (AutopilotCore.restore): the mission, armed and
mode, the item it was heading for and the leg it was on, the items already reported reached, and the
controller's state (its integrators, depth setpoint, crab angle; UuvController.state). What starts
again: the first commands act `sim.command_startup_s` after the first one, as for any commander
that came back.
"""

from __future__ import annotations

import json
from pathlib import Path

from coopnav import runstate


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "json")


def encode(stored: dict, run_key: str) -> bytes:
    """A storage file of AutopilotCore.storage(), for the run run_key (runstate.run_key)."""
    return json.dumps({"run_key": run_key, **stored}).encode()


def decode(data: bytes) -> dict:
    return json.loads(data)
