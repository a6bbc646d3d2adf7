"""MBES pings -> bathymetric submaps stored in their keyframe's frame.

Each ping is a planar fan in the sensor frame (x fwd, y starboard, z down): beam i at
angle a_i from nadir towards starboard and slant range r_i gives [0, r sin a, r cos a].
It goes to the map frame with the INS pose at the ping time; after the assemble
duration the submap is closed, its keyframe is the pose then, and the points are
re-expressed in that keyframe's frame so the submap moves rigidly with the keyframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopnav.geometry import euler_to_rot
from coopnav.unique_rows import unique_rows
from coopnav.vehicles import UuvGeometry

from .config import SubmapConfig


@dataclass
class Submap:
    index: int  # = its keyframe index
    t_start_ns: int
    t_keyframe_ns: int
    points: np.ndarray | None  # (N, 3) float32 in the keyframe frame (None once freed)
    centroid_local: np.ndarray  # m, keyframe frame
    num_points: int
    num_pings: int

    def centroid_map(self, T_keyframe: np.ndarray) -> np.ndarray:
        return T_keyframe[:3, :3] @ self.centroid_local + T_keyframe[:3, 3]


def voxel_filter(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Mean point of every occupied voxel, voxels in lexicographic (i, j, k) order (grouped by one packed key per
    voxel: coopnav.unique_rows, ~25x faster than np.unique(axis=0) on a 60 s submap)."""
    if len(points) == 0:
        return points.reshape(0, 3)
    _, inverse, counts = unique_rows(np.floor(points / voxel_m).astype(np.int64))
    out = np.empty((len(counts), 3))
    for k in range(3):
        out[:, k] = np.bincount(inverse, weights=points[:, k], minlength=len(counts))
    return out / counts[:, None]


class PingProjector:
    """Beam angles and ranges -> points in the body frame, with swath edges trimmed."""

    def __init__(self, cfg: SubmapConfig, geometry: UuvGeometry):
        self.cfg = cfg
        self.R_m = euler_to_rot(*geometry.mbes.rpy_rad)
        self.t_m = np.array(geometry.mbes.position_m, dtype=float)
        self._mount_identity = bool(np.array_equal(self.R_m, np.eye(3)))
        self.rejected_beams = 0

    def body_points(self, angles, ranges, max_range_m: float) -> np.ndarray:
        a = np.asarray(angles, dtype=float)
        r = np.asarray(ranges, dtype=float)
        if a.shape != r.shape or a.size == 0:
            return np.zeros((0, 3))
        finite_a = np.isfinite(a)
        finite = finite_a & np.isfinite(r)
        # Comparisons with NaN are False, so non-finite beams fail these tests too.
        keep = finite & (r > 0) & (np.abs(a) <= math.radians(self.cfg.max_beam_angle_deg))
        if max_range_m > 0:
            keep &= r <= max_range_m
        k = int(math.floor(self.cfg.trim_edge_fraction * a.size))
        if k > 0:  # the outermost beams of each side are the noisy ones
            order = np.argsort(np.where(finite_a, a, 0.0))
            keep[order[:k]] = False
            keep[order[-k:]] = False
        self.rejected_beams += a.size - int(np.count_nonzero(finite))
        a, r = a[keep], r[keep]
        p_s = np.empty((a.size, 3))
        p_s[:, 0] = 0.0
        np.multiply(r, np.sin(a), out=p_s[:, 1])
        np.multiply(r, np.cos(a), out=p_s[:, 2])
        return (p_s if self._mount_identity else p_s @ self.R_m.T) + self.t_m  # identity: exact, skipped


class SubmapBuilder:
    def __init__(self, cfg: SubmapConfig, geometry: UuvGeometry):
        self.cfg = cfg
        self.projector = PingProjector(cfg, geometry)
        self._chunks: list[np.ndarray] = []
        self.num_pings = 0
        self.t_start_ns: int | None = None
        # None, or what changed since the shell last took it (ping_log.py): ("start", t_ns) and each
        # ping's map-frame points
        self.log: list | None = None

    def add_ping(self, T_map_body: np.ndarray, angles, ranges, max_range_m: float) -> int:
        p_b = self.projector.body_points(angles, ranges, max_range_m)
        self._add(p_b @ T_map_body[:3, :3].T + T_map_body[:3, 3] if len(p_b) else np.zeros((0, 3)))
        return len(p_b)

    def _add(self, p_map: np.ndarray) -> None:
        """One ping's map-frame points (maybe none)."""
        if len(p_map):
            self._chunks.append(p_map)
        self.num_pings += 1
        if self.log is not None:
            self.log.append(p_map)

    def start(self, t_ns: int) -> None:
        self._chunks.clear()
        self.num_pings = 0
        self.t_start_ns = t_ns
        if self.log is not None:
            self.log.append(("start", t_ns))

    def restore(self, t_start_ns: int, pings: list[np.ndarray]) -> None:
        """A restarted process: the submap an old one had assembled since t_start_ns (ping_log.read)."""
        self.start(t_start_ns)
        for p_map in pings:
            self._add(p_map)

    def close(self, index: int, t_keyframe_ns: int, T_keyframe: np.ndarray) -> Submap:
        """Close the submap at its keyframe: voxel filter, store in the keyframe frame, restart."""
        pts = np.concatenate(self._chunks) if self._chunks else np.zeros((0, 3))
        pts = voxel_filter(pts, self.cfg.voxel_size_m)
        R, t = T_keyframe[:3, :3], T_keyframe[:3, 3]
        local = (pts - t) @ R  # R^T (p - t) for every row
        centroid = local.mean(axis=0) if len(local) else np.zeros(3)
        sm = Submap(
            index=index,
            t_start_ns=self.t_start_ns if self.t_start_ns is not None else t_keyframe_ns,
            t_keyframe_ns=t_keyframe_ns,
            points=local.astype(np.float32),
            centroid_local=centroid,
            num_points=len(local),
            num_pings=self.num_pings,
        )
        self.start(t_keyframe_ns)
        return sm
