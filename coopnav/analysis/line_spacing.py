"""Survey lines placed one by one over the seafloor, each keeping a minimum overlap with the last.

A lawn-mower spaces its lines by a fraction of the flat-seafloor swath (coopnav/survey.py), so over
relief the overlap of adjacent swaths varies along them: where the seafloor rises between two lines
they may not meet, where it falls away they overlap more than needed. This puts the first line on
the area's near edge and each next one as far across as keeps at least min_overlap_m of overlap
with the one before along their whole common length, as a level vehicle flying them exactly would
sound it (coverage_predict.py: the altitude its DVL measures, each usable beam to the simulator's
seafloor), but never farther than the flat usable swath (the planned bands stay contiguous). Lines
stop at the area's far edge, as the lawn-mower's do (the last may fall up to a spacing short). The result goes to `[scenario.mission]
lines_across_m`; `coopnav mission plan --line-overlap M` prints it and writes the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav.analysis.coverage_predict import (
    beam_ranges,
    flight_along,
    narrowest_between,
    swath_across,
    usable_beams,
)
from coopnav.survey import MissionSpec, area_axes, usable_swath

TOLERANCE_M = 0.1  # a line's position is found to this
MIN_SPACING_M = 1.0  # closer than this, the overlap asked for is more than two lines can give


class LineSpacingError(ValueError):
    pass


@dataclass
class Fan:
    """The simulator's multibeam as the plan uses it: its usable beams, and the DVL the altitude comes from."""

    angles_rad: np.ndarray  # usable beams, from nadir to starboard (+) and port (-)
    max_range_m: float
    dvl_beam_angle_rad: float

    @classmethod
    def of(cls, spec: MissionSpec, beams: int, half_fov_rad: float, max_range_m: float, dvl_beam_angle_rad: float):
        usable = math.radians(spec.mbes_half_angle_deg - spec.edge_trim_deg)
        return cls(usable_beams(beams, half_fov_rad, usable), max_range_m, dvl_beam_angle_rad)


@dataclass
class Frame:
    """The area's along- and across-track axes in the map (north, east) and the area's extents on them."""

    along_hat: np.ndarray
    across_hat: np.ndarray
    along: tuple[float, float]
    across: tuple[float, float]

    @classmethod
    def of(cls, spec: MissionSpec) -> Frame:
        north, east = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        along_hat, across_hat = (east, north) if spec.legs_along == "east" else (north, east)
        return cls(along_hat, across_hat, *area_axes(spec))

    def line(self, across_m: float, k: int) -> np.ndarray:
        """(2, 2) map ends of line k at across_m, flown as the lawn-mower flies it (back and forth)."""
        a0, a1 = self.along if k % 2 == 0 else self.along[::-1]
        return np.array([a0 * self.along_hat + across_m * self.across_hat, a1 * self.along_hat + across_m * self.across_hat])


def swath_edge(spec: MissionSpec, terrain, fan: Fan, frame: Frame, across_m: float, k: int, upper: bool):
    """Along positions of line k at across_m and how far across its swath reaches (the upper edge, towards
    the next line, or the lower one), casting only the beams on that side."""
    pos, heading = flight_along(frame.line(across_m, k), terrain.depth_at, spec.altitude_m, spec.depth_m,
                                fan.dvl_beam_angle_rad)
    if not len(pos):
        return np.zeros(0), np.zeros(0)
    starboard_up = math.copysign(1.0, -math.sin(heading[0]) * frame.across_hat[0] + math.cos(heading[0]) * frame.across_hat[1])
    side = fan.angles_rad * starboard_up
    angles = fan.angles_rad[side >= 0] if upper else fan.angles_rad[side <= 0]
    ranges = beam_ranges(pos, heading, angles, terrain.depth_at, fan.max_range_m)
    _, lo, hi = swath_across(pos, heading, angles, ranges, np.zeros(2), frame.across_hat)
    return pos[:, :2] @ frame.along_hat, hi if upper else lo


def place_lines(spec: MissionSpec, terrain, fan: Fan, min_overlap_m: float) -> list[float]:
    """Across positions (m, map) of lines over terrain keeping min_overlap_m between each pair (module doc)."""
    frame = Frame.of(spec)
    widest = usable_swath(spec)
    if min_overlap_m >= widest:
        raise LineSpacingError(f"an overlap of {min_overlap_m:g} m is the whole usable swath ({widest:.1f} m) or more")
    lines = [float(frame.across[0])]
    if frame.across[1] - frame.across[0] < MIN_SPACING_M:
        return lines
    previous = swath_edge(spec, terrain, fan, frame, lines[0], 0, upper=True)
    if not len(previous[0]):
        raise LineSpacingError("the first line lies off the seafloor grid")
    while True:
        k = len(lines)

        def overlap_at(c: float, k: int = k, previous: tuple = previous) -> float:
            narrowest = narrowest_between(*previous, *swath_edge(spec, terrain, fan, frame, c, k, upper=False))[0]
            return narrowest if math.isfinite(narrowest) else -math.inf  # off the grid: nothing shared

        c = farthest(overlap_at, min_overlap_m, lines[-1], lines[-1] + widest)
        if c - lines[-1] < MIN_SPACING_M:
            raise LineSpacingError(f"the line after {lines[-1]:.1f} m across cannot keep {min_overlap_m:g} m of overlap "
                                   f"with it over this seafloor, even {MIN_SPACING_M:g} m away")
        if c > frame.across[1] + 1e-9:  # lines stay within the area, as the lawn-mower's
            return lines
        lines.append(math.floor(c * 100.0) / 100.0)  # to the cm, towards the last line: never less overlap
        previous = swath_edge(spec, terrain, fan, frame, lines[-1], k, upper=True)


def farthest(overlap_at, min_overlap_m: float, near: float, far: float) -> float:
    """The position between near (where the overlap is ample) and far, to TOLERANCE_M, at which overlap_at
    still gives min_overlap_m: far itself if it does. Bisection: relief can make the overlap jump (a beam
    that clears a ridge), so the line found keeps the overlap but another farther one might as well."""
    if overlap_at(far) >= min_overlap_m:
        return far
    while far - near > TOLERANCE_M:
        mid = 0.5 * (near + far)
        near, far = (mid, far) if overlap_at(mid) >= min_overlap_m else (near, mid)
    return near
