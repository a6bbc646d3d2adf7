"""Lawn-mower survey planning from the multibeam swath, and the `[scenario.mission]` model.

Swath: a fan of `mbes_beams` beams over +/- `mbes_half_angle_deg` at altitude h covers
2 h tan(half angle) of flat seafloor. The outer `edge_trim_deg` of each side is noisy
and discarded, so the usable swath is w = 2 h tan(half angle - edge trim), and adjacent
track lines are spaced w (1 - overlap) apart to give the requested overlap of usable swaths.
Over relief that overlap varies along the lines: `lines_across_m` places each line explicitly
instead (`coopnav mission plan --line-overlap M` chooses them from the scenario's seafloor,
coopnav/analysis/line_spacing.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from pydantic import Field, model_validator

from coopnav.config import StrictModel
from coopnav.geoframe import GeoFrame
from coopnav.mission import (
    FRAME_RELATIVE_ALT,
    FRAME_TERRAIN_ALT,
    MissionItem,
    change_speed,
    renumber,
    return_to_launch,
    waypoint,
)

Pair = tuple[float, float]
DEFAULT_ALTITUDE_M = 25.0


class MissionSpec(StrictModel):
    """`[scenario.mission]`: a QGC WPL `file`, or a lawn-mower over a rectangle of the map frame."""

    file: str = Field("", description="QGC WPL 110 file; relative paths are looked up next to the scenario")
    area_north_m: Pair = Field((50.0, 470.0), description="north extent of the track lines, m (map)")
    area_east_m: Pair = Field((50.0, 260.0), description="east extent of the track lines, m (map)")
    altitude_m: float | None = Field(None, gt=0, description=f"fixed altitude above the seafloor, m (default {DEFAULT_ALTITUDE_M})")
    depth_m: float | None = Field(None, gt=0, description="fixed depth instead of altitude, m")
    planning_altitude_m: float | None = Field(None, gt=0, description="depth mode: smallest expected altitude, m")
    overlap: float = Field(0.30, ge=0.0, lt=0.95, description="overlap of adjacent usable swaths (-)")
    lines_across_m: list[float] = Field(
        default_factory=list, description="where the track lines are across the legs (m, map: east for legs along "
        "north, north for legs along east), in increasing order, instead of spacing them by overlap; "
        "`coopnav mission plan --line-overlap M` chooses them from the seafloor"
    )
    speed_mps: float = Field(1.0, gt=0, le=3.0, description="survey speed through water, m/s")
    legs_along: Literal["north", "east"] = "north"
    mbes_half_angle_deg: float = Field(60.0, gt=0, lt=89)
    mbes_beams: int = Field(256, ge=2)
    edge_trim_deg: float = Field(10.0, ge=0, description="noisy outer fan discarded on each side, deg")
    acceptance_radius_m: float = Field(5.0, gt=0)
    start_m: Pair = Field((0.0, 0.0), description="where the vehicle starts (for the transit leg), m")
    rally_points_m: list[Pair] = Field(
        default_factory=list, description="points (map north, east, m) a return goes to instead of home when nearer "
        "(MAV_MISSION_TYPE_RALLY, uploaded with the mission; with a mission file too)",
    )
    return_home: bool = Field(
        False, description="end with MAV_CMD_NAV_RETURN_TO_LAUNCH: back home (where the UUV was armed) and surface "
        "there; the mission is complete on arrival",
    )
    surface_hold_s: float = Field(
        0.0, ge=0, le=3600, description="hold at the surface at start_m this long before the survey (a first "
        "waypoint with a hold time): GNSS lets the INS learn its biases before the dive, s"
    )

    @model_validator(mode="after")
    def _check(self):
        if self.file:
            return self
        if self.depth_m is not None and self.altitude_m is not None:
            raise ValueError("set altitude_m or depth_m, not both")
        if self.depth_m is None and self.altitude_m is None:
            self.altitude_m = DEFAULT_ALTITUDE_M
        if self.depth_m is not None and self.planning_altitude_m is None:
            raise ValueError("depth_m needs planning_altitude_m (smallest expected altitude) to size the swath")
        if self.edge_trim_deg >= self.mbes_half_angle_deg:
            raise ValueError("edge_trim_deg must be smaller than mbes_half_angle_deg")
        for name, (lo, hi) in (("area_north_m", self.area_north_m), ("area_east_m", self.area_east_m)):
            if not hi > lo:
                raise ValueError(f"{name}: max must be greater than min")
        lines = self.lines_across_m
        if not all(math.isfinite(c) for c in lines):
            raise ValueError("lines_across_m: every line's position must be a finite number")
        if any(b <= a for a, b in zip(lines, lines[1:], strict=False)):
            raise ValueError("lines_across_m: the lines must be in increasing order, each at its own place")
        return self


@dataclass
class SurveyPlan:
    items: list[MissionItem]
    waypoints_ned: list[Pair]  # track vertices in the map frame (north, east), m
    legs: int
    spacing_m: float  # between adjacent track lines (their mean when placed one by one: lines_across_m)
    usable_swath_m: float
    full_swath_m: float
    survey_length_m: float  # along the track lines and turns
    total_length_m: float  # including the transit from start_m (and back to it, return_home)
    notes: list[str] = field(default_factory=list)

    @property
    def full_swath_overlap(self) -> float:
        """Overlap of the untrimmed swaths of adjacent lines (-)."""
        return 1.0 - self.spacing_m / self.full_swath_m


def swath_width(altitude_m: float, half_angle_deg: float) -> float:
    return 2.0 * altitude_m * math.tan(math.radians(half_angle_deg))


def usable_swath(spec: MissionSpec) -> float:
    """The usable swath (m) over a flat seafloor at the planned altitude (depth mode: the smallest expected)."""
    h = spec.altitude_m if spec.altitude_m is not None else spec.planning_altitude_m
    return swath_width(h, spec.mbes_half_angle_deg - spec.edge_trim_deg)


def area_axes(spec: MissionSpec) -> tuple[Pair, Pair]:
    """The area's (along, across) extents: the lines run along, are spaced across."""
    if spec.legs_along == "east":
        return spec.area_east_m, spec.area_north_m
    return spec.area_north_m, spec.area_east_m


def line_positions(spec: MissionSpec, usable_swath_m: float, across: Pair) -> list[float]:
    """Across-track positions of the lines: the spec's own, or from across[0] every usable swath x (1 - overlap)
    while within the area."""
    if spec.lines_across_m:
        return list(spec.lines_across_m)
    spacing = usable_swath_m * (1.0 - spec.overlap)
    legs = int(math.floor((across[1] - across[0]) / spacing + 1e-9)) + 1
    return [across[0] + k * spacing for k in range(legs)]


def plan_lawnmower(spec: MissionSpec, geo: GeoFrame) -> SurveyPlan:
    """Boustrophedon track lines over the spec's rectangle, as mission items (lat/lon by the map frame)."""
    h = spec.altitude_m if spec.altitude_m is not None else spec.planning_altitude_m
    usable, full = usable_swath(spec), swath_width(h, spec.mbes_half_angle_deg)
    along, across = area_axes(spec)
    lines = line_positions(spec, usable, across)
    legs = len(lines)
    spacing = (lines[-1] - lines[0]) / (legs - 1) if legs > 1 else usable * (1.0 - spec.overlap)
    verts: list[Pair] = []
    for k, c in enumerate(lines):
        a0, a1 = (along[0], along[1]) if k % 2 == 0 else (along[1], along[0])
        verts += [(a0, c), (a1, c)]
    if spec.legs_along == "east":
        verts = [(c, a) for a, c in verts]
    survey = sum(math.dist(p, q) for p, q in zip(verts, verts[1:], strict=False))
    back = math.dist(verts[-1], spec.start_m) if spec.return_home else 0.0  # home: where it was armed, start_m
    total = survey + math.dist(spec.start_m, verts[0]) + back
    if spec.altitude_m is not None:
        frame, z = FRAME_TERRAIN_ALT, spec.altitude_m
    else:
        frame, z = FRAME_RELATIVE_ALT, -spec.depth_m
    items = [change_speed(0, spec.speed_mps)]
    if spec.surface_hold_s > 0:
        lat, lon = geo.to_geodetic(*spec.start_m)
        items.append(waypoint(0, lat, lon, 0.0, FRAME_RELATIVE_ALT, spec.acceptance_radius_m, hold_s=spec.surface_hold_s))
    for n, e in verts:
        lat, lon = geo.to_geodetic(n, e)
        items.append(waypoint(0, lat, lon, z, frame, spec.acceptance_radius_m))
    if spec.return_home:
        items.append(return_to_launch(0))
    notes = []
    if legs < 2:
        why = "one line in lines_across_m" if spec.lines_across_m else "area narrower than one line spacing"
        notes.append(f"{why}: a single track line, no swath overlap")
    return SurveyPlan(renumber(items), verts, legs, spacing, usable, full, survey, total, notes)
