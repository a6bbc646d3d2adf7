"""Two registration backends for submap pairs: small_gicp GICP and KISS-ICP.

Both align a source cloud (new submap, its keyframe frame) to a target cloud (older
submap, its keyframe frame) from an initial guess T0 = T_target^-1 T_source and return
T_target_source, whether it converged, and a 6x6 Hessian in GTSAM order
[rotation, translation] at the solution (right perturbation of T_target_source).

* GICP: small_gicp.align returns H directly (Gauss-Newton Hessian of the GICP cost).
* KISS-ICP: point-to-point alignment through its internals (VoxelHashMap +
  Registration.align_points_to_map); it reports no Hessian, so the point-to-plane
  Hessian at the solution is built from target normals (registration.plane_hessian).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import small_gicp

from .config import RegistrationConfig


@dataclass
class AlignResult:
    T: np.ndarray  # T_target_source
    converged: bool
    iterations: int
    H: np.ndarray | None  # 6x6 [rot, trans], None: caller builds the plane Hessian
    error_scale: float  # residual variance the Hessian must be divided by (1 = H already in 1/units^2)
    time_ms: float


class GicpBackend:
    name = "gicp"

    def __init__(self, cfg: RegistrationConfig):
        self.cfg = cfg

    def prepare(self, points: np.ndarray):
        return small_gicp.preprocess_points(
            np.asarray(points, dtype=np.float64),
            downsampling_resolution=self.cfg.voxel_size_m,
            num_neighbors=self.cfg.num_neighbors,
            num_threads=self.cfg.num_threads,
        )

    def align(self, target_prep, source_prep, T0: np.ndarray) -> AlignResult:
        t0 = time.perf_counter()
        tgt, tree = target_prep
        src, _ = source_prep
        r = small_gicp.align(
            tgt,
            src,
            tree,
            init_T_target_source=T0,
            registration_type="GICP",
            max_correspondence_distance=self.cfg.max_correspondence_m,
            max_iterations=self.cfg.max_iterations,
            num_threads=self.cfg.num_threads,
        )
        converged = bool(r.converged)
        if not converged:
            # small_gicp's LM can stall on a stationary point without flagging it: test for a fixed point.
            r2 = small_gicp.align(tgt, src, tree, init_T_target_source=r.T_target_source, registration_type="GICP",
                                  max_correspondence_distance=self.cfg.max_correspondence_m, max_iterations=3,
                                  num_threads=self.cfg.num_threads)
            converged = _step_small(r.T_target_source, r2.T_target_source)
        # GICP's cost is sum e^T (C_t + R C_s R^T)^-1 e with covariances from kNN (in m^2), so H is
        # already an information in physical units; 2 * error / inliers is its mean normalised residual.
        scale = max(2.0 * r.error / max(r.num_inliers, 1), 1e-6)
        return AlignResult(
            np.asarray(r.T_target_source), converged, int(r.iterations), np.asarray(r.H), scale,
            (time.perf_counter() - t0) * 1e3,
        )

    @staticmethod
    def points(prep) -> np.ndarray:
        return np.asarray(prep[0].points())[:, :3]


class KissIcpBackend:
    name = "kiss_icp"

    def __init__(self, cfg: RegistrationConfig):
        from kiss_icp.registration import Registration

        self.cfg = cfg
        self.registration = Registration(
            max_num_iterations=cfg.max_iterations, convergence_criterion=1e-4, max_num_threads=cfg.num_threads
        )
        self.check = Registration(max_num_iterations=2, convergence_criterion=1e-4, max_num_threads=cfg.num_threads)

    def prepare(self, points: np.ndarray):
        from kiss_icp.mapping import VoxelHashMap
        from kiss_icp.voxelization import voxel_down_sample

        pts = voxel_down_sample(np.asarray(points, dtype=np.float64), self.cfg.voxel_size_m)
        vmap = VoxelHashMap(voxel_size=self.cfg.voxel_size_m, max_distance=1e6, max_points_per_voxel=20)
        vmap.add_points(np.asarray(points, dtype=np.float64))
        return np.asarray(pts), vmap

    def align(self, target_prep, source_prep, T0: np.ndarray) -> AlignResult:
        t0 = time.perf_counter()
        _, vmap = target_prep
        src, _ = source_prep
        kernel = self.cfg.max_correspondence_m / 3.0
        T = self.registration.align_points_to_map(src, vmap, T0, self.cfg.max_correspondence_m, kernel)
        # KISS-ICP reports no convergence flag: a converged solution is a fixed point.
        T2 = self.check.align_points_to_map(src, vmap, T, self.cfg.max_correspondence_m, kernel)
        return AlignResult(np.asarray(T2), _step_small(T, T2), self.cfg.max_iterations, None, 1.0,
                           (time.perf_counter() - t0) * 1e3)

    @staticmethod
    def points(prep) -> np.ndarray:
        return prep[0]


def _step_small(T1: np.ndarray, T2: np.ndarray, trans_m: float = 0.05, rot_rad: float = 5e-3) -> bool:
    """A few more iterations move it less than this: converged (GICP can limit-cycle by ~1 cm)."""
    d = np.linalg.inv(T1) @ T2
    angle = np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1))
    return bool(np.linalg.norm(d[:3, 3]) < trans_m and angle < rot_rad)


def make_backend(cfg: RegistrationConfig):
    return GicpBackend(cfg) if cfg.backend == "gicp" else KissIcpBackend(cfg)
