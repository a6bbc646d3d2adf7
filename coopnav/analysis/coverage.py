"""Multibeam coverage of the planned survey, from the true path.

Each recorded ping's usable beams (within the plan's half angle minus its edge trim of nadir: the
part of the fan a lawn-mower spaces its lines by, coopnav/survey.py) are put on the seafloor with
the ground-truth pose at the ping time and the echosounder's true mounting (config/sim), and
binned on a square grid. The planned area is every cell within half the usable swath of the
survey lines, beside each line between its ends (the lawn-mower's lines; of a mission file, the
legs after the transit at least a swath long, the shorter ones being the turns; a file, which
says nothing of the swath, takes the median usable swath the pings achieved). Of that area:
- coverage_pct: cells with at least one sounding;
- overlap_pct: cells sounded from two or more lines (a ping belongs to the line nearest the
  vehicle), beside planned_overlap_pct, the same count for the plan itself (cells within half a
  swath of two lines): a path that wanders off its lines moves soundings out of the overlaps;
- holes: 4-connected groups of unsounded cells of at least MIN_HOLE_M2, and the total and largest
  area of every gap.
What the pings measured is judged, not what the navigation believed: it is the survey the vehicle
actually flew, the map a perfect post-processing would have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from coopnav.analysis.metrics import Trajectory, interp_positions, slerp_quats
from coopnav.analysis.path_following import PlannedSurvey, nearest_leg
from coopnav.geometry import quat_to_rot

MAX_CELLS = 4_000_000  # the grid's cell grows past CELL_M beyond this many cells (a wide survey)
CELL_M = 1.0
MIN_HOLE_M2 = 4.0  # a gap counts as a hole from this size (smaller: single cells between sparse outer beams)
PING_BLOCK = 2000  # pings placed on the seafloor at a time (bounded memory on long missions)


@dataclass
class Ping:
    t_s: float
    angles_rad: np.ndarray  # float32, finite returns only
    ranges_m: np.ndarray


def seafloor_hits(pings: list[Ping], truth: Trajectory, R_mount: np.ndarray, t_mount: np.ndarray,
                  half_angle_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map north/east (M, 2) of every usable beam's return, the index of its ping, and each ping's true
    north/east (P, 2). Beam i of a ping is [0, r sin a, r cos a] in the sensor frame (x fwd, y starboard,
    z down), as the navigation's submaps take it."""
    t = np.array([p.t_s for p in pings])
    pos = interp_positions(truth, t)
    q = slerp_quats(truth, t)
    hits, owner = [], []
    for k, p in enumerate(pings):
        use = np.abs(p.angles_rad) <= half_angle_rad
        a, r = p.angles_rad[use].astype(float), p.ranges_m[use].astype(float)
        s = np.column_stack([np.zeros(len(a)), r * np.sin(a), r * np.cos(a)]) @ R_mount.T + t_mount
        hits.append(s @ quat_to_rot(q[k]).T + pos[k])
        owner.append(np.full(len(a), k))
    if not hits:
        return np.zeros((0, 2)), np.zeros(0, int), pos[:, :2]
    return np.concatenate(hits)[:, :2], np.concatenate(owner), pos[:, :2]


def usable_swath(pings: list[Ping], half_angle_rad: float) -> float:
    """Median across-track width (m) of the pings' usable returns (a mission file's planned swath)."""
    widths = []
    for p in pings:
        use = np.abs(p.angles_rad) <= half_angle_rad
        if np.count_nonzero(use) >= 2:
            y = p.ranges_m[use] * np.sin(p.angles_rad[use])
            widths.append(float(y.max() - y.min()))
    return float(np.median(widths)) if widths else 0.0


@dataclass
class Grid:
    origin: np.ndarray  # (2,) north/east of cell (0, 0)'s corner, m
    cell_m: float
    shape: tuple[int, int]

    @classmethod
    def around(cls, lo: np.ndarray, hi: np.ndarray) -> Grid:
        area = float(np.prod(np.maximum(hi - lo, 1.0)))
        cell = max(CELL_M, math.ceil(math.sqrt(area / MAX_CELLS) * 2.0) / 2.0)
        origin = np.floor(lo / cell) * cell  # on the map's own lattice: the cells do not move with the data's extent
        shape = tuple(int(math.ceil((hi[k] - origin[k]) / cell)) + 1 for k in range(2))
        return cls(origin, cell, shape)

    def index(self, ne: np.ndarray) -> np.ndarray:
        """Flat cell index of each north/east point; -1 outside."""
        ij = np.floor((ne - self.origin) / self.cell_m).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[1])
        return np.where(inside, ij[:, 0] * self.shape[1] + ij[:, 1], -1)

    def centres(self) -> np.ndarray:
        i, j = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        return self.origin + (np.column_stack([i.ravel(), j.ravel()]) + 0.5) * self.cell_m


def in_band(seg: np.ndarray, points: np.ndarray, half_width_m: float) -> np.ndarray:
    """Points beside the segment, within half_width_m of it across (not beyond its ends: a line's swath
    stops where the line does)."""
    ab = seg[1] - seg[0]
    rel = points - seg[0]
    u = rel @ ab / float(ab @ ab)
    across = np.abs(rel[:, 0] * ab[1] - rel[:, 1] * ab[0]) / float(np.linalg.norm(ab))
    return (u >= 0.0) & (u <= 1.0) & (across <= half_width_m)


def planned_lines_per_cell(grid: Grid, lines: list[np.ndarray], half_width_m: float) -> np.ndarray:
    """How many survey lines' planned usable swaths cover each cell's centre (the plan's own coverage)."""
    centres = grid.centres()
    count = np.zeros(len(centres), dtype=np.int32)
    for seg in lines:
        count += in_band(seg, centres, half_width_m)
    return count


def survey_coverage(survey: PlannedSurvey, pings: list[Ping], truth: Trajectory, R_mount: np.ndarray,
                    t_mount: np.ndarray) -> tuple[dict, dict]:
    """(report figures, arrays for the plot); ({}, {}) without pings inside the true path's time span."""
    if len(truth) < 2:
        return {}, {}
    pings = [p for p in pings if truth.t[0] <= p.t_s <= truth.t[-1]]
    if not pings:
        return {}, {}
    half = survey.usable_half_angle_rad
    swath = survey.usable_swath_m if survey.usable_swath_m is not None else usable_swath(pings, half)
    lines = survey.lines(swath)
    if not lines:
        return {}, {}
    # the grid spans the plan and every return: no return lies farther across than its slant range
    ends = np.vstack(lines)
    where = interp_positions(truth, np.array([p.t_s for p in pings]))[:, :2]
    reach = max((float(p.ranges_m.max()) for p in pings if len(p.ranges_m)), default=0.0) + float(np.abs(t_mount).sum())
    lo = np.minimum(ends.min(axis=0) - swath / 2, where.min(axis=0) - reach)
    hi = np.maximum(ends.max(axis=0) + swath / 2, where.max(axis=0) + reach)
    grid = Grid.around(lo, hi)
    cells = grid.shape[0] * grid.shape[1]
    soundings = np.zeros(cells, dtype=np.int64)
    cell_line: list[np.ndarray] = []  # unique (cell, line) keys of each block
    polyline_of = [np.array(seg) for seg in lines]
    for i in range(0, len(pings), PING_BLOCK):
        ne, owner, ping_ne = seafloor_hits(pings[i : i + PING_BLOCK], truth, R_mount, t_mount, half)
        c = grid.index(ne)
        # each ping belongs to the survey line nearest the vehicle (a turn's pings to one of its two lines)
        ping_line = np.argmin(np.column_stack([nearest_leg(seg, ping_ne)[0] for seg in polyline_of]), axis=1)
        soundings += np.bincount(c[c >= 0], minlength=cells)
        cell_line.append(np.unique(c[c >= 0] * len(lines) + ping_line[owner[c >= 0]]))
    keys = np.unique(np.concatenate(cell_line)) if cell_line else np.zeros(0, np.int64)
    lines_seen = np.bincount(keys // len(lines), minlength=cells)
    planned = planned_lines_per_cell(grid, lines, swath / 2)
    area = planned > 0
    covered = area & (soundings > 0)
    holes, n_gaps = ndimage.label((area & ~covered).reshape(grid.shape))
    gap_cells = np.bincount(holes.ravel())[1:] if n_gaps else np.zeros(0, int)
    cell_area = grid.cell_m**2
    n_area = int(area.sum())
    figures = {
        "cell_m": grid.cell_m,
        "usable_swath_m": swath,
        "usable_swath_source": "plan" if survey.usable_swath_m is not None else "median of the pings",
        "pings": len(pings),
        "planned_area_m2": n_area * cell_area,
        "coverage_pct": 100.0 * covered.sum() / max(n_area, 1),
        "overlap_pct": 100.0 * (area & (lines_seen >= 2)).sum() / max(n_area, 1),
        "planned_overlap_pct": 100.0 * (planned >= 2).sum() / max(n_area, 1),
        "min_hole_m2": MIN_HOLE_M2,
        "holes": int(np.count_nonzero(gap_cells * cell_area >= MIN_HOLE_M2)),
        "hole_area_m2": float(gap_cells.sum() * cell_area),
        "largest_hole_m2": float(gap_cells.max() * cell_area) if n_gaps else 0.0,
        "soundings_per_m2_median": float(np.median(soundings[covered]) / cell_area) if covered.any() else 0.0,
    }
    arrays = {"grid": grid, "planned": planned.reshape(grid.shape), "soundings": soundings.reshape(grid.shape),
              "lines_seen": lines_seen.reshape(grid.shape), "lines": lines}
    return figures, arrays


def run_coverage(run) -> tuple[dict, dict]:
    """survey_coverage of a RunData (computed once: the report and the plot share it)."""
    if "coverage" not in run.derived:
        from coopnav.analysis.path_following import planned_survey
        from coopnav.geometry import euler_to_rot
        from coopnav.vehicles import UuvGeometry

        survey = planned_survey(run.scenario)
        result: tuple[dict, dict] = ({}, {})
        if survey is not None and run.mbes:
            try:  # the echosounder where the simulator had it
                mbes = UuvGeometry.model_validate(run.node_config("sim").get("uuv_geometry", {})).mbes
            except ValueError:
                mbes = UuvGeometry().mbes
            result = survey_coverage(survey, run.mbes, run.truth, euler_to_rot(*mbes.rpy_rad),
                                     np.array(mbes.position_m, dtype=float))
        run.derived["coverage"] = result
    return run.derived["coverage"]
