"""What a ground station told the follower, on disk, taken up by a restarted usv_follower process.

The follower keeps no estimate worth keeping (it picks up at the next fix), but a ground station's
orders are the operator's: the station it was sent to (MAV_CMD_DO_REPOSITION, or none after
MAV_CMD_DO_FOLLOW), whether it is armed and the parameters it set (MAVLink's PARAM_SET). Before, a restarted follower forgot both and went back
to its config's station_m and auto_arm. The shell writes `<run dir>/state/usv_follower.json`
(coopnav.runstate) after a MAVLink frame that changed either; a restarted process takes it up at its
start.
"""

from __future__ import annotations

import json
from pathlib import Path

from coopnav import runstate
from coopnav.mavlink_params import ParamServer

from .core import FollowerCore


def path_for(node_id: str) -> Path | None:
    return runstate.path_for(node_id, "json")


def orders(core: FollowerCore, params: ParamServer) -> dict:
    """The ground station's orders the core holds now, and the parameters it set."""
    return {"station": list(core.station) if core.station is not None else None, "armed": core.armed,
            "params": params.stored()}  # fmt: skip


def restore(core: FollowerCore, params: ParamServer, state: dict) -> list[str]:
    """Take the orders up; the stored parameters that could not be set again, with why."""
    refused = params.restore(state.get("params", {}))  # older files: none
    params.take_changes()  # not news: the previous process logged them, and the start's config holds them
    station = state["station"]
    core.set_station(None if station is None else (float(station[0]), float(station[1])))
    core.armed = bool(state["armed"])
    return refused


def encode(kept: dict, run_key: str) -> bytes:
    return json.dumps({"run_key": run_key, **kept}).encode()


def decode(data: bytes) -> dict:
    """The kept orders; ValueError / KeyError for a file that does not hold them (runstate.read says so)."""
    state = json.loads(data)
    station, armed = state["station"], state["armed"]
    if station is not None and (not isinstance(station, list) or len(station) != 2):
        raise ValueError(f"station {station}: expected [north, east]")
    if not isinstance(armed, bool):
        raise ValueError(f"armed {armed!r}: expected true or false")
    return state
