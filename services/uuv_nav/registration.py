"""Submap registration -> loop-closure candidates with explicit accept/reject criteria.

Criteria, in order (the first that fails is the reason):
  not_converged      the backend did not converge
  too_few_points     either submap is too small
  low_overlap        < min_overlap of source points have a target point within overlap_distance_m
  high_residual      RMS point-to-plane residual of the overlapping points > max_residual_m
  large_correction   the correction of the prior moves more than max_correction_m
  inconsistent_prior Mahalanobis distance of the correction against the graph's relative
                     covariance (+ the registration's) > gate_chi2
Information: from the registration Hessian (not a constant), so a flat seafloor gives a
weak constraint along its degenerate directions; a floor covariance accounts for
submap distortion (submaps are built on dead-reckoned poses).  By default the Hessian is
the point-to-plane one at the solution, divided by the residual variance: small_gicp's own H
(hessian = "backend") carries GICP's plane-regularised in-plane term (a nominal 1 m^2
in-plane variance per point), which hides the sliding directions of a flat seafloor.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import RegistrationConfig
from .lie import inv, so3_log
from .reg_backends import make_backend
from .submaps import Submap


@dataclass
class Prepared:
    backend: object
    points: np.ndarray  # downsampled, keyframe frame
    tree: cKDTree
    normals: np.ndarray


@dataclass
class Attempt:
    target: int
    source: int
    T: np.ndarray  # measured T_target_source
    converged: bool
    overlap: float
    residual_m: float
    information: np.ndarray  # 6x6 [rot, trans]
    covariance: np.ndarray
    time_ms: float
    accepted: bool = False
    reason: str = ""
    mahalanobis: float = float("nan")


def normals_of(points: np.ndarray, tree: cKDTree, k: int) -> np.ndarray:
    k = min(k, len(points))
    _, idx = tree.query(points, k=k)
    nb = points[idx]  # (N, k, 3)
    d = nb - nb.mean(axis=1, keepdims=True)
    C = np.einsum("nki,nkj->nij", d, d)
    _, V = np.linalg.eigh(C)
    n = V[:, :, 0]  # smallest eigenvalue
    return n * np.sign(n[:, 2:3] + 1e-12)


def plane_hessian(src: np.ndarray, T: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """sum J^T J with J = n^T R [-[p]x, I]: the point-to-plane Gauss-Newton Hessian."""
    R = T[:3, :3]
    nR = normals @ R  # n^T R per row
    J = np.concatenate([np.cross(src, nR), nR], axis=1)  # n^T R (-[p]x) = (p x (R^T n))^T
    return J.T @ J


class Registrar:
    def __init__(self, cfg: RegistrationConfig, cache_size: int = 64):
        self.cfg = cfg
        self.backend = make_backend(cfg)
        self._cache: OrderedDict[int, Prepared] = OrderedDict()
        self.cache_size = cache_size

    def prepare(self, sm: Submap) -> Prepared:
        p = self._cache.get(sm.index)
        if p is not None:
            self._cache.move_to_end(sm.index)
            return p
        bp = self.backend.prepare(sm.points)
        pts = self.backend.points(bp)
        tree = cKDTree(pts)
        p = Prepared(bp, pts, tree, normals_of(pts, tree, min(self.cfg.num_neighbors, 12)))
        self._cache[sm.index] = p
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return p

    def forget(self, index: int) -> None:
        self._cache.pop(index, None)

    def register(self, target: Submap, source: Submap, T0: np.ndarray) -> Attempt:
        c = self.cfg
        tp, sp = self.prepare(target), self.prepare(source)
        r = self.backend.align(tp.backend, sp.backend, T0)
        T = r.T
        moved = sp.points @ T[:3, :3].T + T[:3, 3]
        dist, idx = tp.tree.query(moved, distance_upper_bound=c.overlap_distance_m)
        close = np.isfinite(dist)
        overlap = float(close.mean()) if len(close) else 0.0
        if close.sum() >= 6:
            plane = np.einsum("ni,ni->n", moved[close] - tp.points[idx[close]], tp.normals[idx[close]])
            residual = float(np.sqrt(np.mean(plane**2)))
        else:
            residual = float("inf")
        info, cov = self._information(r, sp.points[close], T, tp.normals[idx[close]] if close.any() else None, residual)
        return Attempt(target.index, source.index, T, r.converged, overlap, residual, info, cov, r.time_ms)

    def _information(self, r, src, T, normals, residual):
        c = self.cfg
        if c.information == "constant":
            info = np.diag([c.info_rotation] * 3 + [c.info_translation] * 3)
            return info, np.linalg.inv(info)
        if c.hessian == "backend" and r.H is not None:
            H = r.H / r.error_scale
        elif normals is not None and len(src) >= 6:
            H = plane_hessian(src, T, normals) / max(residual, 0.02) ** 2
        else:
            H = np.zeros((6, 6))
        H = c.hessian_scale * 0.5 * (H + H.T)
        w, V = np.linalg.eigh(H)
        cov = (V / np.maximum(w, 1e-9)) @ V.T  # near-zero eigenvalues -> (almost) no constraint
        cov += np.diag([c.floor_rotation_std_rad**2] * 3 + [c.floor_translation_std_m**2] * 3)
        cov = np.minimum(cov, 1e8) if not np.all(np.isfinite(cov)) else cov
        return np.linalg.inv(cov), cov

    def decide(self, a: Attempt, T_prior: np.ndarray, S_prior: np.ndarray | None, src_pts: int, tgt_pts: int,
               min_points: int) -> Attempt:
        """Apply the criteria; S_prior = covariance of the relative pose from the graph (None: skip gate)."""
        c = self.cfg
        delta = inv(T_prior) @ a.T
        xi = np.concatenate([so3_log(delta[:3, :3]), delta[:3, 3]])
        if S_prior is not None:
            S = S_prior + a.covariance
            a.mahalanobis = float(xi @ np.linalg.solve(S, xi))
        if not a.converged:
            a.reason = "not_converged"
        elif min(src_pts, tgt_pts) < min_points:
            a.reason = "too_few_points"
        elif a.overlap < c.min_overlap:
            a.reason = "low_overlap"
        elif a.residual_m > c.max_residual_m:
            a.reason = "high_residual"
        elif np.linalg.norm(delta[:3, 3]) > c.max_correction_m:
            a.reason = "large_correction"
        elif S_prior is not None and a.mahalanobis > c.gate_chi2:
            a.reason = "inconsistent_prior"
        else:
            a.reason, a.accepted = "accepted", True
        return a
