"""Missions: items, QGroundControl plain-text files (QGC WPL 110), MISSION_ITEM_INT, the scenario spec.

A mission is a list of MAVLink mission items. coopnav's UUV understands:
  MAV_CMD_NAV_WAYPOINT (16)    x/y = latitude/longitude (deg) or north/east (m, LOCAL_NED);
                               param1 = hold time once reached (s: no surge, its depth or altitude);
                               param2 = acceptance radius (m, 0 = the autopilot default)
  MAV_CMD_DO_CHANGE_SPEED (178) param2 = speed through water (m/s)
  MAV_CMD_NAV_RETURN_TO_LAUNCH (20) the last item only: back to the home position (HOME_POSITION), then
                               surface there; the mission is complete on arrival (parameters unused)
and these frames, which also choose the vertical mode:
  GLOBAL (0/5), GLOBAL_RELATIVE_ALT (3/6)  z = altitude above the sea surface (m): depth = -z
  GLOBAL_TERRAIN_ALT (10/11)               z = altitude above the seafloor (m), held with the DVL
  LOCAL_NED (1)                            x north, y east, z down = depth (m)
File format (QGC WPL 110): a header line, then one item per line with 12 tab-separated
fields: index, current, frame, command, param1..param4, x, y, z, autocontinue. Every line
is a mission item (no implicit home item).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from coopnav.geoframe import GeoFrame, geo_frame
from coopnav.mavlink import mavlink2

WPL_HEADER = "QGC WPL 110"
FRAME_GLOBAL = mavlink2.MAV_FRAME_GLOBAL
FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED
FRAME_RELATIVE_ALT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_TERRAIN_ALT = mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT
DEPTH_FRAMES = {FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT, FRAME_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
ALTITUDE_FRAMES = {FRAME_TERRAIN_ALT, mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
GLOBAL_FRAMES = DEPTH_FRAMES | ALTITUDE_FRAMES
SUPPORTED_FRAMES = GLOBAL_FRAMES | {FRAME_LOCAL_NED}
CMD_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
CMD_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
CMD_RETURN = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_RALLY = mavlink2.MAV_CMD_NAV_RALLY_POINT  # a rally list's items (MAV_MISSION_TYPE_RALLY): x/y latitude/longitude
MISSION_TYPE = mavlink2.MAV_MISSION_TYPE_MISSION
RALLY_TYPE = mavlink2.MAV_MISSION_TYPE_RALLY
SUPPORTED_COMMANDS = {CMD_WAYPOINT, CMD_CHANGE_SPEED, CMD_RETURN}


class MissionFileError(Exception):
    """A malformed mission file: one line naming the file and line number."""


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0  # latitude (deg) in global frames, north (m) in LOCAL_NED
    y: float = 0.0  # longitude (deg) / east (m)
    z: float = 0.0  # see the frame table above (m)
    current: int = 0
    autocontinue: int = 1


def waypoint(seq: int, lat: float, lon: float, z: float, frame: int = FRAME_TERRAIN_ALT, radius_m: float = 0.0,
             hold_s: float = 0.0):
    return MissionItem(seq, frame, CMD_WAYPOINT, param1=hold_s, param2=radius_m, x=lat, y=lon, z=z)


def change_speed(seq: int, speed_mps: float) -> MissionItem:
    return MissionItem(seq, FRAME_RELATIVE_ALT, CMD_CHANGE_SPEED, param1=1.0, param2=speed_mps, param3=-1.0)


def return_to_launch(seq: int) -> MissionItem:
    return MissionItem(seq, mavlink2.MAV_FRAME_MISSION, CMD_RETURN)


def rally_point(seq: int, lat: float, lon: float) -> MissionItem:
    """A point to return to instead of home (on the surface), for a MAV_MISSION_TYPE_RALLY list."""
    return MissionItem(seq, FRAME_RELATIVE_ALT, CMD_RALLY, x=lat, y=lon)


def renumber(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(it, seq=i, current=1 if i == 0 else 0) for i, it in enumerate(items)]


# ---------------------------------------------------------------------- QGC WPL 110
def _fmt(v: float) -> str:
    return repr(float(v)) if math.isfinite(v) else "nan"


def format_wpl(items: list[MissionItem]) -> str:
    lines = [WPL_HEADER]
    for it in items:
        fields = [str(it.seq), str(it.current), str(it.frame), str(it.command)]
        fields += [_fmt(v) for v in (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)]
        fields.append(str(it.autocontinue))
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_wpl(path: str | Path, items: list[MissionItem]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_wpl(items))
    return path


def parse_wpl(text: str, name: str = "<mission>") -> list[MissionItem]:
    """Parse QGC WPL 110 text; any problem raises MissionFileError naming the line."""
    items: list[MissionItem] = []
    header_seen = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if not header_seen:
            if line.split() != WPL_HEADER.split():
                raise MissionFileError(f"{name}:{lineno}: expected header {WPL_HEADER!r}, got {line[:40]!r}")
            header_seen = True
            continue
        fields = line.split()
        if len(fields) != 12:
            raise MissionFileError(f"{name}:{lineno}: expected 12 fields, got {len(fields)}")
        try:
            ints = [int(f) for f in (fields[0], fields[1], fields[2], fields[3], fields[11])]
        except ValueError:
            raise MissionFileError(
                f"{name}:{lineno}: index, current, frame, command and autocontinue must be integers"
            ) from None
        try:
            floats = [float(f) for f in fields[4:11]]
        except ValueError as e:
            raise MissionFileError(f"{name}:{lineno}: not a number: {e}") from None
        seq, current, frame, command, autocontinue = ints
        if seq != len(items):
            raise MissionFileError(f"{name}:{lineno}: item index {seq}, expected {len(items)}")
        items.append(MissionItem(seq, frame, command, *floats, current=current, autocontinue=autocontinue))
    if not header_seen:
        raise MissionFileError(f"{name}:1: empty file, expected header {WPL_HEADER!r}")
    if not items:
        raise MissionFileError(f"{name}:{lineno}: no mission items")
    return items


def read_wpl(path: str | Path) -> list[MissionItem]:
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise MissionFileError(f"{path}:0: cannot read mission file: {e}") from None
    return parse_wpl(text, str(path))


# ---------------------------------------------------------------------- MISSION_ITEM_INT
def _scale(frame: int) -> float:
    return 1e7 if frame in GLOBAL_FRAMES else 1e4  # deg * 1e7, or m * 1e4 in local frames


def _to_int32(v: float, scale: float) -> int:
    if not math.isfinite(v):
        return 2**31 - 1  # INT32_MAX: the MAVLink "unset" value, refused by the vehicle
    return max(-(2**31), min(2**31 - 1, round(v * scale)))


def to_item_int(mav, item: MissionItem, target_system: int, target_component: int, mission_type: int = MISSION_TYPE):
    s = _scale(item.frame)
    return mav.mission_item_int_encode(
        target_system, target_component, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4,
        _to_int32(item.x, s), _to_int32(item.y, s), float(item.z), mission_type,
    )  # fmt: skip


def from_item_int(msg) -> MissionItem:
    s = _scale(msg.frame)
    unset = 2**31 - 1
    x = math.nan if msg.x == unset else msg.x / s
    y = math.nan if msg.y == unset else msg.y / s
    return MissionItem(
        msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z,
        current=msg.current, autocontinue=msg.autocontinue,
    )  # fmt: skip


# ---------------------------------------------------------------------- the scenario's mission
def scenario_items(mission: dict, geo: GeoFrame, base_dir: Path | None = None) -> list[MissionItem]:
    """Mission items for a `[scenario.mission]` table: its `file`, or a planned lawn-mower."""
    from coopnav.survey import MissionSpec, plan_lawnmower

    spec = MissionSpec.model_validate(mission)
    if spec.file:
        p = Path(spec.file)
        if not p.is_absolute() and base_dir is not None and not p.exists():
            p = base_dir / p
        return read_wpl(p)
    return plan_lawnmower(spec, geo).items


def rally_from_scenario(scenario) -> list[MissionItem]:
    """The rally points of a loaded Scenario's `[scenario.mission] rally_points_m`, as rally list items."""
    from coopnav.survey import MissionSpec

    meta = scenario.scenario
    if not meta.mission:
        return []
    geo = geo_frame(meta)
    points = MissionSpec.model_validate(meta.mission).rally_points_m
    return renumber([rally_point(0, *geo.to_geodetic(n, e)) for n, e in points])


def items_from_scenario(scenario) -> list[MissionItem]:
    """Mission items of a loaded coopnav.config.Scenario (what `coopnav up` uploads)."""
    meta = scenario.scenario
    base = Path(scenario.path).parent if scenario.path else None
    return scenario_items(meta.mission, geo_frame(meta), base)
