"""Dead-reckoning odometry (services/uuv_nav/odometry.py) against a synthetic survey with known noise."""

from __future__ import annotations

import numpy as np
import pytest

from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.history import compose
from services.uuv_nav.ins import InsFrontEnd
from services.uuv_nav.lie import inv, log_pose

S = 1_000_000_000


def run(survey, source: str):
    """Feed a survey's INS streams; return the front end and the history samples at whole seconds."""
    cfg = NavConfig.model_validate({"sensor_profile": "low-cost", "odometry": {"source": source}})
    ins = InsFrontEnd(cfg)
    for key, m in survey.messages:
        kind = key.rsplit("/", 1)[1]
        if kind in ("ahrs", "dvl", "depth", "gnss"):
            getattr(ins, f"on_{kind}")(m)
    return ins


@pytest.fixture(scope="module")
def survey():
    return synthetic.generate(duration_s=150.0, seed=21, sensor_profile="low-cost", mbes=False, usbl_period_s=0)


def relative_errors(ins, survey, t0_s: float, step_s: float):
    """(errors [phi, rho] of the history's relative motion vs truth, its covariances) over consecutive windows."""
    h = ins.history
    errs, covs = [], []
    t = max(t0_s * S, h.t_first)
    while t + step_s * S <= h.t_last:
        t2 = int(t + step_s * S)
        T, Sig = h.relative(int(t), t2)
        (p1, R1), (p2, R2) = survey.truth_at(int(t)), survey.truth_at(t2)
        G1, G2 = np.eye(4), np.eye(4)
        G1[:3, :3], G1[:3, 3], G2[:3, :3], G2[:3, 3] = R1, p1, R2, p2
        errs.append(log_pose(inv(T) @ inv(G1) @ G2))
        covs.append(Sig)
        t = t2
    return np.array(errs), np.array(covs)


def test_dead_reckoning_relative_motion_is_consistent_and_beats_pose_differences(survey):
    dr, ekf = run(survey, "dead_reckoning"), run(survey, "ekf")
    e_dr, S_dr = relative_errors(dr, survey, 40.0, 5.0)
    e_ekf, _ = relative_errors(ekf, survey, 40.0, 5.0)
    assert len(e_dr) >= 15
    rms_dr = np.sqrt(np.mean(e_dr[:, 3:] ** 2))
    rms_ekf = np.sqrt(np.mean(e_ekf[:, 3:] ** 2))
    assert rms_dr < rms_ekf  # filtered positions jump at every AHRS update; integrated velocity does not
    # Translation NEES of the dead-reckoned motion: not overconfident (mean of a chi2(3) is 3).
    nees = [e[3:] @ np.linalg.solve(c[3:, 3:], e[3:]) for e, c in zip(e_dr, S_dr, strict=True)]
    assert np.mean(nees) < 3 * 3.0


def test_split_motion_composes_to_the_whole(survey):
    """Independent increments: the covariance of t0->t2 equals that of t0->t1 composed with t1->t2, so an
    INS edge split at a USBL fix time carries exactly the information of the unsplit edge."""
    ins = run(survey, "dead_reckoning")
    h = ins.history
    t0 = h.epochs[-1].t_start + 3 * S
    t1, t2 = t0 + 7 * S + 12_345_678, t0 + 20 * S
    assert h.covers(t2)
    T02, S02 = h.relative(t0, t2)
    T01, S01 = h.relative(t0, t1)
    T12, S12 = h.relative(t1, t2)
    Tc, Sc = compose((T01, S01), (T12, S12))
    np.testing.assert_allclose(Tc, T02, atol=1e-9)
    np.testing.assert_allclose(Sc, S02, rtol=0.02, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(S02) > 0)


def test_covariance_restarts_at_keyframes_and_grows_between(survey):
    cfg = NavConfig.model_validate({"sensor_profile": "low-cost"})
    ins = InsFrontEnd(cfg)
    t_k = None
    for key, m in survey.messages:
        kind = key.rsplit("/", 1)[1]
        if kind in ("ahrs", "dvl", "depth", "gnss"):
            getattr(ins, f"on_{kind}")(m)
        if t_k is None and ins.aligned and ins.ekf.t_ns >= 80 * S:
            t_k, T_k = ins.keyframe()
            assert not ins.dr.S.any()
            np.testing.assert_allclose(T_k, ins.history.epochs[-1].T[0])
    ep = ins.history.epochs[-1]
    assert ep.t_start == t_k
    traces = np.array([np.trace(ep.cov(i)[3:, 3:]) for i in range(0, len(ep.t), 20)])
    assert traces[0] == 0 and np.all(np.diff(traces) > 0)
    # Position variance after ~70 s: the velocity term alone would give ~1.5e-3 m^2 per axis; the
    # heading random walk adds more across track. Bounded by the unaided drift growth.
    assert 1e-3 < traces[-1] < 3.0


def test_unaided_velocity_error_grows_position_variance_quadratically():
    """Without bottom lock the velocity error persists: over an unaided span of T s the position
    variance is var_v * T^2, not the white-noise var_v * tau * T that a locked DVL gives."""
    from services.uuv_nav.odometry import DeadReckoning

    var_v, T_s, dt_ns = 0.04, 60.0, 100_000_000
    spans = {}
    for unaided in (False, True):
        dr = DeadReckoning(velocity_correlation_s=0.25, drift_horizon_s=60.0)
        v = np.array([1.0, 0.0, 0.0])
        dr.step(0, np.eye(3), v, np.full(3, var_v), 0.0, 0.05, 0.0)
        for k in range(1, int(T_s * 1e9 / dt_ns) + 1):
            t = k * dt_ns
            dr.step(t, np.eye(3), v, np.full(3, var_v), 0.0, 0.05, 0.0, unaided_s=t * 1e-9 if unaided else 0.0)
        spans[unaided] = dr.S[4, 4]  # sway: untouched by the heading terms (no rotation noise here)
    assert spans[False] == pytest.approx(var_v * 0.25 * T_s, rel=0.02)
    assert spans[True] == pytest.approx(var_v * T_s**2, rel=0.02)


def test_dead_reckoning_re_anchors_to_the_filter_when_bottom_lock_returns():
    """The filter's position is corrected when the DVL locks again (through its position-velocity
    correlation); the integrated velocity is not, so the dead-reckoned pose takes the filter's."""
    survey = synthetic.generate(duration_s=120.0, seed=4, sensor_profile="low-cost", mbes=False, usbl_period_s=0)
    cfg = NavConfig.model_validate({"sensor_profile": "low-cost", "odometry": {"source": "dead_reckoning"}})
    ins = InsFrontEnd(cfg)
    gap = (40 * S, 70 * S)  # no bottom lock in between
    apart_before_lock = None
    for key, m in survey.messages:
        kind = key.rsplit("/", 1)[1]
        if kind == "dvl" and gap[0] <= m.header.sample_ns < gap[1]:
            m.bottom_lock = False
        if kind not in ("ahrs", "dvl", "depth", "gnss"):
            continue
        if kind == "dvl" and m.bottom_lock and ins.lock_lost_ns is not None:
            apart_before_lock = np.linalg.norm(ins.dr.T[:3, 3] - ins.ekf.p)
        getattr(ins, f"on_{kind}")(m)
        if kind == "ahrs" and apart_before_lock is not None:
            break  # the first record after the lock came back
    assert ins.counters["dvl_no_lock"] > 0 and ins.lock_lost_ns is None
    assert apart_before_lock > 1e-3  # 30 s unaided: integrated velocity and filter have parted
    assert np.linalg.norm(ins.dr.T[:3, 3] - ins.ekf.p) < 1e-9  # re-anchored
