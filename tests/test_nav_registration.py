"""Submap registration: both backends recover a known offset; false matches rejected; flat terrain is weak."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.uuv_nav import synthetic
from services.uuv_nav.config import RegistrationConfig
from services.uuv_nav.lie import inv, pose, so3_exp, so3_log
from services.uuv_nav.registration import Registrar
from services.uuv_nav.submaps import Submap, voxel_filter


@pytest.fixture(scope="module")
def terrain():
    return synthetic.FractalTerrain(np.random.default_rng(5), size_m=400, relief_m=4.0)


def submap(index, terrain, start, heading, rng, length=60.0):
    P, T = synthetic.swath_submap(terrain, rng, start, heading, length_m=length, ping_spacing_m=0.4, beams=128)
    P = voxel_filter(P, 0.5)
    return Submap(index, 0, 0, P.astype(np.float32), P.mean(0), len(P), 0), T


@pytest.fixture(scope="module")
def pair(terrain):
    rng = np.random.default_rng(1)
    A, TA = submap(0, terrain, (-30, 0), 0.0, rng)
    B, TB = submap(5, terrain, (30, 22), math.pi, rng)  # return leg, ~50 % swath overlap
    return A, B, inv(TA) @ TB


OFFSET = pose(so3_exp([0, 0, math.radians(3)]), [1.5, -1.0, 0.3])


@pytest.mark.parametrize("backend,tol_m,tol_deg", [("gicp", 0.15, 0.3), ("kiss_icp", 1.2, 1.5)])
def test_recovers_known_offset(pair, backend, tol_m, tol_deg):
    A, B, T_true = pair
    reg = Registrar(RegistrationConfig(backend=backend))
    a = reg.register(A, B, T_true @ OFFSET)
    err = inv(T_true) @ a.T
    assert np.linalg.norm(err[:3, 3]) < tol_m
    assert math.degrees(np.linalg.norm(so3_log(err[:3, :3]))) < tol_deg
    assert np.linalg.norm(err[:3, 3]) < 0.7 * np.linalg.norm(OFFSET[:3, 3])  # better than the prior
    if backend == "gicp":
        reg.decide(a, T_true @ OFFSET, np.diag([1e-3] * 3 + [4.0] * 3), A.num_points, B.num_points, 100)
        assert a.accepted and a.reason == "accepted" and a.overlap > 0.3
        sd = np.sqrt(np.diag(a.covariance))
        assert np.all(np.abs(err[:3, 3]) < 4 * sd[3:])  # the reported covariance covers the error


def test_false_match_is_rejected(terrain):
    rng = np.random.default_rng(2)
    A, _ = submap(0, terrain, (-150, -150), 0.3, rng)
    B, _ = submap(5, terrain, (100, 120), 2.0, rng)  # somewhere else entirely
    reg = Registrar(RegistrationConfig())
    T_prior = np.eye(4)
    T_prior[:3, 3] = A.centroid_local - B.centroid_local  # the (wrong) prior claims they overlap
    a = reg.register(A, B, T_prior)
    reg.decide(a, T_prior, np.diag([1e-4] * 3 + [1.0] * 3), A.num_points, B.num_points, 100)
    assert not a.accepted
    assert a.reason in {"not_converged", "low_overlap", "high_residual", "inconsistent_prior", "large_correction"}


def test_flat_seafloor_gives_weak_horizontal_information():
    rng = np.random.default_rng(3)
    flat = synthetic.FractalTerrain(np.random.default_rng(0), size_m=200, relief_m=1e-3)
    A, TA = submap(0, flat, (-30, 0), 0.0, rng)
    B, TB = submap(5, flat, (30, 20), math.pi, rng)
    reg = Registrar(RegistrationConfig())
    a = reg.register(A, B, inv(TA) @ TB)
    sd = np.sqrt(np.diag(a.covariance))
    # Depth (z) is pinned by a plane; north/east/yaw slide freely -> (nearly) no information there.
    assert sd[5] < 0.5 and sd[3] > 20 * sd[5] and sd[4] > 20 * sd[5]
