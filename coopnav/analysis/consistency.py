"""Map consistency of submaps, in the spirit of auvlib's benchmark.

The submaps' points (map frame, z = depth down) are binned into a square grid;
each submap contributes its mean depth per cell. Where two or more submaps hit
the same cell their heights should agree: the consistency error is the RMS of
the pairwise height differences over every such cell and pair (m). Misplaced
submaps (bad poses) disagree where they overlap, so this measures the map the
navigation produced without needing ground truth. When the true terrain is in
the recording the RMS of (point depth - true depth) is reported too.
"""

from __future__ import annotations

import numpy as np

from coopnav.geometry import quat_to_rot
from coopnav.unique_rows import unique_rows


def transform(points: np.ndarray, position, orientation) -> np.ndarray:
    """Points (N,3) from a frame into its parent, given the frame's pose in the parent."""
    return np.asarray(points) @ quat_to_rot(orientation).T + np.asarray(position)


def inverse_transform(points: np.ndarray, position, orientation) -> np.ndarray:
    return (np.asarray(points) - np.asarray(position)) @ quat_to_rot(orientation)


def cell_means(points: np.ndarray, origin: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One submap's cells (K,2 int: north, east index) and its mean depth in each (K,)."""
    if len(points) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    ij = np.floor((points[:, :2] - origin) / cell_m).astype(np.int64)
    cells, inverse, _ = unique_rows(ij)
    return cells, np.bincount(inverse, weights=points[:, 2]) / np.bincount(inverse)


def consistency_error(submaps: list[np.ndarray], cell_m: float = 1.0) -> dict:
    """RMS pairwise height disagreement where >= 2 submaps overlap (see module doc)."""
    submaps = [np.asarray(s, dtype=float).reshape(-1, 3) for s in submaps]
    submaps = [s[np.all(np.isfinite(s), axis=1)] for s in submaps]
    nonempty = [s for s in submaps if len(s)]
    out = {
        "cell_m": cell_m,
        "submaps": len(nonempty),
        "overlap_cells": 0,
        "pairs": 0,
        "rms_m": float("nan"),
        "mean_abs_m": float("nan"),
    }
    if len(nonempty) < 2:
        return out
    origin = np.min(np.vstack([s[:, :2].min(axis=0) for s in nonempty]), axis=0)
    per_submap = [cell_means(s, origin, cell_m) for s in nonempty]
    cells = np.vstack([c for c, _ in per_submap])
    h = np.concatenate([m for _, m in per_submap])
    _, group, _ = unique_rows(cells)
    # within each cell, sorted by height: sum over pairs of d^2 = n*sum(h^2) - sum(h)^2, of |d| = sum h_k (2k - n + 1)
    order = np.lexsort((h, group))
    g, hs = group[order], h[order]
    n = np.bincount(g)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    rank = np.arange(len(g)) - start[g]
    sq = n * np.bincount(g, weights=hs**2) - np.bincount(g, weights=hs) ** 2
    ab = np.bincount(g, weights=hs * (2 * rank - n[g] + 1))
    multi = n >= 2
    pairs = int(np.sum(n[multi] * (n[multi] - 1) // 2))
    if pairs:
        out.update(
            overlap_cells=int(np.count_nonzero(multi)),
            pairs=pairs,
            rms_m=float(np.sqrt(max(0.0, np.sum(sq[multi])) / pairs)),
            mean_abs_m=float(np.sum(ab[multi]) / pairs),
        )
    return out


def terrain_error(submaps: list[np.ndarray], terrain) -> dict:
    """RMS of (point depth - true seafloor depth) at the points' (north, east); terrain = TerrainGrid."""
    if terrain is None or not terrain.rows or not terrain.cols or not submaps:
        return {}
    grid = np.asarray(terrain.depth_m, dtype=float).reshape(terrain.rows, terrain.cols)
    pts = np.vstack([np.asarray(s, dtype=float).reshape(-1, 3) for s in submaps])
    if len(pts) == 0:
        return {}
    r = (pts[:, 0] - terrain.origin_north_m) / terrain.cell_size_m
    c = (pts[:, 1] - terrain.origin_east_m) / terrain.cell_size_m
    inside = (r >= 0) & (r <= terrain.rows - 1) & (c >= 0) & (c <= terrain.cols - 1)
    r, c, z = r[inside], c[inside], pts[inside, 2]
    if len(z) == 0:
        return {"points": 0}
    r0 = np.minimum(np.floor(r).astype(int), terrain.rows - 2) if terrain.rows > 1 else np.zeros(len(r), int)
    c0 = np.minimum(np.floor(c).astype(int), terrain.cols - 2) if terrain.cols > 1 else np.zeros(len(c), int)
    fr, fc = r - r0, c - c0
    r1 = np.minimum(r0 + 1, terrain.rows - 1)
    c1 = np.minimum(c0 + 1, terrain.cols - 1)
    depth = (
        grid[r0, c0] * (1 - fr) * (1 - fc)
        + grid[r1, c0] * fr * (1 - fc)
        + grid[r0, c1] * (1 - fr) * fc
        + grid[r1, c1] * fr * fc
    )  # bilinear
    e = z - depth
    return {"points": int(len(e)), "rms_m": float(np.sqrt(np.mean(e**2))), "mean_m": float(np.mean(e))}
