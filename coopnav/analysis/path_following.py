"""How closely the UUV's true path followed its planned survey.

The planned track is the mission's waypoints in order, from where the vehicle starts
(`[scenario.mission]` of the recorded scenario: its lawn-mower, or its QGC WPL file). The
cross-track error of a ground-truth sample is its horizontal distance to the nearest leg of that
track. With guidance on the INS (the paper) the true path is off the plan by about the INS error;
with guidance on the optimized estimate (scenario paper-low-feedback) by the controller's tracking
error plus that estimate's error.
"""

from __future__ import annotations

import math

import numpy as np

SAMPLE_PERIOD_S = 1.0  # truth thinned to one sample per second of sim time


def planned_track(scenario: dict) -> np.ndarray | None:
    """(N, 2) map north/east vertices of the mission's track, its start first; None if the recorded
    scenario has no mission the analysis can rebuild (a mission file not found, an invalid table)."""
    from coopnav.config import Scenario
    from coopnav.geoframe import geo_frame
    from coopnav.mission import CMD_WAYPOINT, GLOBAL_FRAMES, MissionFileError, scenario_items
    from coopnav.survey import MissionSpec

    try:
        meta = Scenario.model_validate({"scenario": scenario.get("scenario", {})}).scenario
        geo = geo_frame(meta)
        items = scenario_items(meta.mission, geo)
        start = MissionSpec.model_validate(meta.mission).start_m
    except (ValueError, OSError, MissionFileError):
        return None
    verts = [tuple(float(v) for v in start)]
    for it in items:
        if it.command != CMD_WAYPOINT or not (math.isfinite(it.x) and math.isfinite(it.y)):
            continue
        verts.append(geo.to_ned(it.x, it.y) if it.frame in GLOBAL_FRAMES else (it.x, it.y))
    return np.array(verts, dtype=float) if len(verts) >= 2 else None


def cross_track(track: np.ndarray, points: np.ndarray, block: int = 4096) -> np.ndarray:
    """Horizontal distance (m) from each of points (M, 2) to the nearest segment of the polyline track (N, 2)
    (block points at a time: a 500-waypoint mission over 10 h would otherwise need gigabytes)."""
    a, b = track[:-1], track[1:]  # (S, 2) segment ends
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    out = np.empty(len(points))
    for i in range(0, len(points), block):
        pts = points[i : i + block]
        rel = pts[:, None, :] - a[None, :, :]  # (m, S, 2)
        u = np.clip(np.einsum("msk,sk->ms", rel, ab) / length2, 0.0, 1.0)
        out[i : i + block] = np.min(np.linalg.norm(rel - u[..., None] * ab[None, :, :], axis=2), axis=1)
    return out


def path_following(scenario: dict, t_s: np.ndarray, p_ned: np.ndarray) -> dict:
    """Cross-track error statistics of the true path (times t_s, positions p_ned (M, 3)); {} without a plan."""
    track = planned_track(scenario)
    if track is None or len(t_s) < 2:
        return {}
    keep = np.r_[True, np.diff(np.floor((t_s - t_s[0]) / SAMPLE_PERIOD_S)) > 0]
    d = cross_track(track, p_ned[keep, :2])
    return {
        "cross_track_rms_m": float(np.sqrt(np.mean(d * d))),
        "cross_track_p95_m": float(np.percentile(d, 95)),
        "cross_track_max_m": float(np.max(d)),
        "track_vertices": len(track),
        "samples": int(len(d)),
    }
