"""The plan's own coverage over the real seafloor: what a vehicle flying its lines exactly would sound.

A lawn-mower spaces its lines for a flat seafloor (coopnav/survey.py). Over relief the usable
fan reaches the bottom sooner on the rising side and later on the falling one, so the overlap
between lines varies along them and the outer edges may fall short of the planned area. This
flies the survey (the track after the transit) level, on its lines, at the planned altitude
above the seafloor under it (or at the planned depth), with a ping every SAMPLE_M, and
intersects each usable beam with the seafloor (the simulator's own triangles,
services/sim/terrain.py): the same coverage figures as the recorded pings give (coverage.py),
and per pair of adjacent lines the narrowest overlap of their usable swaths and where it is.
Set beside the achieved coverage it separates what the plan left from what the guidance lost.
"""

from __future__ import annotations

import math

import numpy as np

from coopnav.analysis.coverage import Ping, survey_coverage
from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.path_following import PlannedSurvey

SAMPLE_M = 0.5  # along-track spacing of the predicted pings (half a grid cell: every cell row gets one)
ITERATIONS = 30  # fixed-point steps of the beam / seafloor intersection
CONVERGED_M = 0.01


def flight(survey: PlannedSurvey, depth_at, altitude_m: float | None, depth_m: float | None,
           dvl_beam_angle_rad: float = math.radians(30.0)) -> tuple[np.ndarray, np.ndarray]:
    """flight_along the survey's track after its transit."""
    return flight_along(survey.track[survey.survey_from :], depth_at, altitude_m, depth_m, dvl_beam_angle_rad)


def flight_along(track: np.ndarray, depth_at, altitude_m: float | None, depth_m: float | None,
                 dvl_beam_angle_rad: float = math.radians(30.0)) -> tuple[np.ndarray, np.ndarray]:
    """North/east/down (N, 3) and heading (N,) of a level vehicle on the polyline track (K, 2) every SAMPLE_M
    from each vertex. At an altitude it holds what its DVL measures (services/uuv_autopilot): about the mean
    vertical distance to the seafloor at its four Janus beams' footprints (placed for the planned altitude),
    not the distance straight down."""
    points, headings = [], []
    for a, b in zip(track[:-1], track[1:], strict=True):
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            continue
        u = np.arange(0.0, length, SAMPLE_M) / length
        points.append(a + u[:, None] * (b - a))
        headings.append(np.full(len(u), math.atan2(b[1] - a[1], b[0] - a[0])))
    ne = np.concatenate(points) if points else np.zeros((0, 2))
    heading = np.concatenate(headings) if headings else np.zeros(0)
    if altitude_m:
        radius = altitude_m * math.tan(dvl_beam_angle_rad)  # the beams' footprints, 45 deg off the bow each side
        feet = [np.asarray(depth_at(ne[:, 0] + radius * np.cos(heading + az), ne[:, 1] + radius * np.sin(heading + az)),
                           dtype=float) for az in np.radians([45.0, 135.0, 225.0, 315.0])]
        down = np.mean(feet, axis=0) - altitude_m
    else:
        down = np.full(len(ne), depth_m)
    keep = np.isfinite(down)  # off the seafloor grid: no vehicle depth to fly at
    return np.column_stack([ne, down])[keep], heading[keep]


def beam_ranges(pos: np.ndarray, heading: np.ndarray, angles: np.ndarray, depth_at, max_range_m: float) -> np.ndarray:
    """(N, B) slant range of each beam to the seafloor (NaN: no return). Beam a of a level vehicle points
    a from nadir towards starboard; its range r solves down + r cos a = seafloor(position + r sin a across),
    by fixed-point steps from the flat-seafloor range (they converge where the slope across is under
    atan(1 / tan a): 40 deg at the 50 deg usable edge); a beam they leave unsettled is marched out to its
    first crossing (first_crossing)."""
    starboard = np.column_stack([-np.sin(heading), np.cos(heading)])
    floor = np.asarray(depth_at(pos[:, 0], pos[:, 1]), dtype=float)
    k, b = np.divmod(np.arange(len(pos) * len(angles)), len(angles))  # (sample, beam) of every beam, flat
    cos_a, sin_a = np.cos(angles)[b], np.sin(angles)[b]
    r = (floor[k] - pos[k, 2]) / cos_a
    converged = np.zeros(len(r), dtype=bool)
    active = np.flatnonzero(np.isfinite(r))
    for _ in range(ITERATIONS):  # only the beams still moving
        ka, reach = k[active], r[active] * sin_a[active]
        floor_hit = np.asarray(depth_at(pos[ka, 0] + reach * starboard[ka, 0], pos[ka, 1] + reach * starboard[ka, 1]),
                               dtype=float)
        r_next = (floor_hit - pos[ka, 2]) / cos_a[active]
        done = np.abs(r_next - r[active]) <= CONVERGED_M
        r[active] = r_next
        converged[active[done]] = True
        active = active[~done & np.isfinite(r_next)]
        if not len(active):
            break
    slow = np.flatnonzero(~converged & np.isfinite(floor[k]))  # steep across: march to the first crossing
    if len(slow):
        r[slow] = first_crossing(pos[k[slow]], starboard[k[slow]], cos_a[slow], sin_a[slow], depth_at, max_range_m)
        converged[slow] = np.isfinite(r[slow])
    bad = ~converged | ~(r > 0) | (r > max_range_m)
    return np.where(bad, np.nan, r).reshape(len(pos), len(angles))


def first_crossing(pos: np.ndarray, starboard: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray, depth_at,
                   max_range_m: float, step_m: float = 0.5) -> np.ndarray:
    """Range (m) at which each beam first reaches the seafloor, marching out in step_m then bisecting;
    NaN if it does not within max_range_m (or leaves the grid first)."""

    def below(r: np.ndarray) -> np.ndarray:  # the beam's point at r is at or under the seafloor
        reach = r * sin_a
        floor = np.asarray(depth_at(pos[:, 0] + reach * starboard[:, 0], pos[:, 1] + reach * starboard[:, 1]), float)
        return pos[:, 2] + r * cos_a >= floor  # NaN floor (off the grid): False

    lo = np.zeros(len(pos))
    hi = np.full(len(pos), np.nan)
    for r in np.arange(step_m, max_range_m + step_m, step_m):
        open_ = np.isnan(hi)
        if not open_.any():
            break
        hit = open_ & below(np.full(len(pos), r))
        hi[hit] = r
        lo[open_ & ~hit] = r
    found = np.isfinite(hi)
    for _ in range(20):  # 0.5 m / 2^20: well under a millimetre
        mid = 0.5 * (lo + np.where(found, hi, lo))
        under = below(mid) & found
        hi = np.where(under, mid, hi)
        lo = np.where(under | ~found, lo, mid)
    return np.where(found, hi, np.nan)


def swath_across(pos: np.ndarray, heading: np.ndarray, angles: np.ndarray, ranges: np.ndarray, origin: np.ndarray,
                 across_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each sample's usable swath across: its own across coordinate (m from origin along across_hat) and the
    lowest and highest across coordinate its returns reach (a sample without returns reaches nowhere: its own)."""
    starboard = np.column_stack([-np.sin(heading), np.cos(heading)])
    centre = (pos[:, :2] - origin) @ across_hat
    y = np.where(np.isfinite(ranges), ranges * np.sin(angles)[None, :], np.nan)  # starboard offsets
    hits = centre[:, None] + (starboard @ across_hat)[:, None] * y
    with np.errstate(all="ignore"):
        lo, hi = np.nanmin(hits, axis=1), np.nanmax(hits, axis=1)
    return centre, np.where(np.isfinite(lo), lo, centre), np.where(np.isfinite(hi), hi, centre)


def narrowest_between(s0: np.ndarray, hi0: np.ndarray, s1: np.ndarray, lo1: np.ndarray) -> tuple[float, float, float]:
    """Narrowest and mean overlap (m) of a line whose swath reaches hi0 across at along positions s0 with the
    next one, reaching down to lo1 at s1, every metre where both are flown; and where along (NaN: nowhere)."""
    if len(s0) < 2 or len(s1) < 2:
        return math.nan, math.nan, math.nan
    o0, o1 = np.argsort(s0), np.argsort(s1)
    s = np.arange(max(s0.min(), s1.min()), min(s0.max(), s1.max()), 1.0)
    if not len(s):
        return math.nan, math.nan, math.nan
    overlap = np.interp(s, s0[o0], hi0[o0]) - np.interp(s, s1[o1], lo1[o1])
    k = int(np.argmin(overlap))
    return float(overlap[k]), float(np.mean(overlap)), float(s[k])


def line_overlaps(lines: list[np.ndarray], pos: np.ndarray, heading: np.ndarray, angles: np.ndarray,
                  ranges: np.ndarray) -> list[dict]:
    """Per pair of adjacent parallel lines: the narrowest overlap (m, negative: a gap) of their usable
    swaths along them, where it is, and the flat-seafloor plan's overlap."""
    if len(lines) < 2:
        return []
    d = lines[0][1] - lines[0][0]
    along_hat = d / np.linalg.norm(d)
    across_hat = np.array([-along_hat[1], along_hat[0]])  # to the right of the first line
    origin = lines[0][0]
    across_pos, lo, hi = swath_across(pos, heading, angles, ranges, origin, across_hat)
    along_pos = (pos[:, :2] - origin) @ along_hat
    offsets = sorted(((float((seg[0] - origin) @ across_hat), seg) for seg in lines), key=lambda t: t[0])
    edges = []  # per line: along positions, its swath's low and high across coordinate
    for c, seg in offsets:
        line_heading = math.atan2(seg[1][1] - seg[0][1], seg[1][0] - seg[0][0])
        on = (np.abs(across_pos - c) < 1e-6) & (np.cos(heading - line_heading) > 0.999)  # not the turns' samples
        edges.append((along_pos[on], lo[on], hi[on], c))
    out = []
    for (s0, _, hi0, c0), (s1, lo1, _, c1) in zip(edges[:-1], edges[1:], strict=True):
        narrowest, mean, at = narrowest_between(s0, hi0, s1, lo1)
        if not math.isfinite(narrowest):
            continue
        where = origin + at * along_hat + 0.5 * (c0 + c1) * across_hat
        out.append({"across_m": [c0, c1], "min_overlap_m": narrowest, "at_m": where.tolist(), "mean_overlap_m": mean})
    return out


def usable_beams(beams: int, half_fov_rad: float, usable_half_angle_rad: float) -> np.ndarray:
    """Angles (rad from nadir, + starboard) of the simulator's fan (services/sim/sensors/mbes.py) within the
    usable half angle."""
    angles = np.linspace(-half_fov_rad, half_fov_rad, beams)
    return angles[np.abs(angles) <= usable_half_angle_rad + 1e-12]


def fly(survey: PlannedSurvey, terrain, altitude_m: float | None, depth_m: float | None, beams: int,
        half_fov_rad: float, max_range_m: float, dvl_beam_angle_rad: float):
    """The flight (positions, headings), the fan's usable beam angles and each sample's (N, B) ranges."""
    pos, heading = flight(survey, terrain.depth_at, altitude_m, depth_m, dvl_beam_angle_rad)
    angles = usable_beams(beams, half_fov_rad, survey.usable_half_angle_rad)
    ranges = beam_ranges(pos, heading, angles, terrain.depth_at, max_range_m) if len(pos) else np.zeros((0, len(angles)))
    return pos, heading, angles, ranges


def predicted_coverage(survey: PlannedSurvey, terrain, altitude_m: float | None, depth_m: float | None,
                       beams: int, half_fov_rad: float, max_range_m: float,
                       dvl_beam_angle_rad: float = math.radians(30.0)) -> dict:
    """Coverage figures of the plan flown exactly over `terrain` (anything with depth_at(north, east)), and
    its adjacent lines' overlaps; {} when the survey leaves the seafloor grid entirely."""
    pos, heading, angles, ranges = fly(survey, terrain, altitude_m, depth_m, beams, half_fov_rad, max_range_m,
                                       dvl_beam_angle_rad)
    if not len(pos):
        return {}
    t = np.arange(len(pos), dtype=float)  # one "second" per sample: a path, not a timing
    q = np.column_stack([np.cos(heading / 2), np.zeros((len(pos), 2)), np.sin(heading / 2)])
    ok = np.isfinite(ranges)
    pings = [Ping(float(k), angles[ok[k]].astype(np.float32), ranges[k, ok[k]].astype(np.float32)) for k in range(len(pos))]
    figures, _ = survey_coverage(survey, pings, Trajectory(t, pos, q), np.eye(3), np.zeros(3))
    if not figures:
        return {}
    figures.pop("soundings_per_m2_median", None)  # the predicted pings are SAMPLE_M apart, not the sonar's rate
    figures.pop("pings", None)
    swath = figures["usable_swath_m"]
    lines = survey.lines(swath)
    pairs = line_overlaps(lines, pos, heading, angles, ranges)
    for pair in pairs:  # what the plan counted on: a flat seafloor
        pair["flat_overlap_m"] = swath - (pair["across_m"][1] - pair["across_m"][0])
    figures["line_pairs"] = pairs
    if pairs:
        worst = min(pairs, key=lambda p: p["min_overlap_m"])
        figures.update(min_line_overlap_m=worst["min_overlap_m"], min_line_overlap_at_m=worst["at_m"],
                       flat_line_overlap_m=worst["flat_overlap_m"])
    return figures


def run_predicted(run) -> dict:
    """predicted_coverage of a recording: its plan over its own recorded seafloor (sim/terrain), with the
    simulator's multibeam and DVL as configured; {} without a plan or a seafloor."""
    from coopnav.analysis.path_following import planned_survey
    from coopnav.survey import MissionSpec
    from services.sim.config import SensorModels
    from services.sim.terrain import Terrain

    g = run.terrain
    survey = planned_survey(run.scenario)
    if survey is None or g is None or g.rows < 2 or g.cols < 2:
        return {}
    try:
        spec = MissionSpec.model_validate(run.scenario.get("scenario", {}).get("mission", {}))
        sensors = SensorModels.model_validate(run.node_config("sim").get("sensors", {}))
    except ValueError:
        return {}
    altitude = spec.altitude_m if not spec.file else None
    depth = spec.depth_m if not spec.file else None
    if altitude is None and depth is None:  # a mission file: its vertical plan is per waypoint
        return {}
    terrain = Terrain(np.asarray(g.depth_m, dtype=float).reshape(g.rows, g.cols), g.cell_size_m, g.origin_north_m,
                      g.origin_east_m)
    from coopnav.analysis.prediction_cache import cached

    return cached(predicted_coverage, survey, terrain, altitude, depth, sensors.mbes_beams, sensors.mbes_half_fov_rad,
                  sensors.mbes_max_range_m, sensors.dvl_beam_angle_rad)


def narrowest_overlap(survey: PlannedSurvey, terrain, altitude_m: float | None, depth_m: float | None, beams: int,
                      half_fov_rad: float, max_range_m: float, dvl_beam_angle_rad: float = math.radians(30.0)) -> float:
    """The narrowest overlap (m) of any two adjacent lines of the plan flown over terrain; inf with one line."""
    lines = survey.lines(survey.usable_swath_m or 0.0)
    if len(lines) < 2:
        return math.inf
    pos, heading, angles, ranges = fly(survey, terrain, altitude_m, depth_m, beams, half_fov_rad, max_range_m,
                                       dvl_beam_angle_rad)
    if not len(pos):
        return math.inf
    pairs = line_overlaps(lines, pos, heading, angles, ranges)
    return min((p["min_overlap_m"] for p in pairs), default=math.inf)


def overlap_for(min_overlap_m: float, narrowest_at, start: float, highest: float = 0.9,
                tolerance: float = 0.005) -> tuple[float, float] | None:
    """The least planned overlap fraction, from start up to highest, at which narrowest_at(overlap) (the
    narrowest predicted overlap of adjacent lines, m) is at least min_overlap_m, and that overlap; None if
    even highest falls short. Bisection: the narrowest overlap grows with the planned one (closer lines),
    which relief can break by a line more or less, so the answer is checked, never assumed."""
    found = narrowest_at(start)
    if found >= min_overlap_m:
        return start, found
    if start >= highest:
        return None
    top = narrowest_at(highest)
    if top < min_overlap_m:
        return None
    lo, hi, at_hi = start, highest, top
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        w = narrowest_at(mid)
        if w >= min_overlap_m:
            hi, at_hi = mid, w
        else:
            lo = mid
    return hi, at_hi
