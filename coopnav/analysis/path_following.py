"""How closely the UUV's true path followed its planned survey.

The planned track is the mission's waypoints in order, from where the vehicle starts
(`[scenario.mission]` of the recorded scenario: its lawn-mower, or its QGC WPL file). The
cross-track error of a ground-truth sample is its horizontal distance to the nearest leg of that
track. With guidance on the INS (the paper) the true path is off the plan by about the INS error;
with guidance on the optimized estimate (scenario paper-low-feedback) by the controller's tracking
error plus that estimate's error. Each leg's own figures (the samples nearest to it) separate the
survey lines from the transit and the turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SAMPLE_PERIOD_S = 1.0  # truth thinned to one sample per second of sim time
SAME_PLACE_M = 1.0  # a waypoint this close to the start is still the start (a surface hold there)


@dataclass
class PlannedSurvey:
    track: np.ndarray  # (N, 2) map north/east vertices: the start, then the waypoints in order
    survey_from: int  # the first vertex of the survey proper: track[:survey_from + 1] is the transit
    usable_swath_m: float | None  # the lawn-mower's usable swath (its line spacing's basis); None: a file
    usable_half_angle_rad: float  # beams within this angle of nadir make the usable swath
    plan_lines: int = 0  # the lawn-mower's track lines: every other leg from survey_from on; 0: a mission file

    def lines(self, swath_m: float) -> list[np.ndarray]:
        """The survey's lines ((2, 2) ends each): the lawn-mower's own; for a file, its legs at least a swath
        long (the shorter ones are the turns between them; all legs when none is that long)."""
        s = self.survey_from
        if self.plan_lines:
            return [self.track[s + 2 * k : s + 2 * k + 2] for k in range(self.plan_lines)]
        legs = [self.track[k : k + 2] for k in range(s, len(self.track) - 1)]
        lines = [seg for seg in legs if np.linalg.norm(seg[1] - seg[0]) >= swath_m]
        return lines or [seg for seg in legs if np.linalg.norm(seg[1] - seg[0]) > 1e-9]


def planned_survey(scenario: dict) -> PlannedSurvey | None:
    """The mission's track and swath, rebuilt from the recorded scenario; None if the recording has no
    mission the analysis can rebuild (a mission file not found, an invalid table)."""
    from coopnav.config import Scenario
    from coopnav.geoframe import geo_frame
    from coopnav.mission import CMD_WAYPOINT, GLOBAL_FRAMES, MissionFileError, read_wpl
    from coopnav.survey import MissionSpec, plan_lawnmower

    try:
        meta = Scenario.model_validate({"scenario": scenario.get("scenario", {})}).scenario
        geo = geo_frame(meta)
        spec = MissionSpec.model_validate(meta.mission)
        plan = None if spec.file else plan_lawnmower(spec, geo)
        items = read_wpl(spec.file) if spec.file else plan.items
    except (ValueError, OSError, MissionFileError):
        return None
    verts = [tuple(float(v) for v in spec.start_m)]
    for it in items:
        if it.command != CMD_WAYPOINT or not (math.isfinite(it.x) and math.isfinite(it.y)):
            continue
        verts.append(geo.to_ned(it.x, it.y) if it.frame in GLOBAL_FRAMES else (it.x, it.y))
    if len(verts) < 2:
        return None
    track = np.array(verts, dtype=float)
    if plan is not None:  # the lawn-mower's own lines; everything before them is the transit
        survey_from = len(track) - len(plan.waypoints_ned)
    else:  # a file: the transit runs to the first waypoint away from the start
        away = np.flatnonzero(np.linalg.norm(track[1:] - track[0], axis=1) >= SAME_PLACE_M)
        survey_from = int(away[0]) + 1 if len(away) else len(track) - 1
    half = math.radians(spec.mbes_half_angle_deg - spec.edge_trim_deg)
    if plan is None:
        return PlannedSurvey(track, survey_from, None, half)
    return PlannedSurvey(track, survey_from, plan.usable_swath_m, half, plan_lines=plan.legs)


def planned_track(scenario: dict) -> np.ndarray | None:
    """(N, 2) map north/east vertices of the mission's track, its start first; None without a mission."""
    survey = planned_survey(scenario)
    return None if survey is None else survey.track


def nearest_leg(track: np.ndarray, points: np.ndarray, block: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance (m) from each of points (M, 2) to the nearest segment of the polyline track
    (N, 2), and that segment's index (block points at a time: a 500-waypoint mission over 10 h would
    otherwise need gigabytes)."""
    a, b = track[:-1], track[1:]  # (S, 2) segment ends
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    dist = np.empty(len(points))
    leg = np.empty(len(points), dtype=np.int64)
    for i in range(0, len(points), block):
        pts = points[i : i + block]
        rel = pts[:, None, :] - a[None, :, :]  # (m, S, 2)
        u = np.clip(np.einsum("msk,sk->ms", rel, ab) / length2, 0.0, 1.0)
        d = np.linalg.norm(rel - u[..., None] * ab[None, :, :], axis=2)
        leg[i : i + block] = np.argmin(d, axis=1)
        dist[i : i + block] = d[np.arange(len(pts)), leg[i : i + block]]
    return dist, leg


def cross_track(track: np.ndarray, points: np.ndarray, block: int = 4096) -> np.ndarray:
    """Horizontal distance (m) from each of points (M, 2) to the nearest segment of the polyline track (N, 2)."""
    return nearest_leg(track, points, block)[0]


def _stats(d: np.ndarray) -> dict:
    return {"rms_m": float(np.sqrt(np.mean(d * d))), "p95_m": float(np.percentile(d, 95)), "max_m": float(np.max(d))}


def path_following(scenario: dict, t_s: np.ndarray, p_ned: np.ndarray) -> dict:
    """Cross-track error statistics of the true path (times t_s, positions p_ned (M, 3)); {} without a plan.
    Overall, over the survey legs alone (transit left out), and per leg of the track."""
    survey = planned_survey(scenario)
    if survey is None or len(t_s) < 2:
        return {}
    track = survey.track
    keep = np.r_[True, np.diff(np.floor((t_s - t_s[0]) / SAMPLE_PERIOD_S)) > 0]
    d, leg = nearest_leg(track, p_ned[keep, :2])
    whole = _stats(d)
    out = {
        "cross_track_rms_m": whole["rms_m"],
        "cross_track_p95_m": whole["p95_m"],
        "cross_track_max_m": whole["max_m"],
        "track_vertices": len(track),
        "samples": int(len(d)),
    }
    on_survey = leg >= survey.survey_from
    if on_survey.any():
        s = _stats(d[on_survey])
        out.update(survey_cross_track_rms_m=s["rms_m"], survey_cross_track_p95_m=s["p95_m"],
                   survey_cross_track_max_m=s["max_m"], survey_samples=int(on_survey.sum()))
    legs = []
    for k in range(len(track) - 1):
        mine = d[leg == k]
        row = {"leg": k, "kind": "survey" if k >= survey.survey_from else "transit",
               "from_m": track[k].tolist(), "to_m": track[k + 1].tolist(),
               "length_m": float(np.linalg.norm(track[k + 1] - track[k])), "samples": int(len(mine))}
        legs.append(row | (_stats(mine) if len(mine) else {}))
    out["legs"] = legs
    return out
