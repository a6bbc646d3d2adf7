"""INS EKF against a synthetic trajectory with known noise (services/uuv_nav/synthetic.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from coopnav.schemas import msgs
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.ins import InsFrontEnd
from services.uuv_nav.lie import so3_log


def run_ins(survey, profile, every_s=5.0, cfg=None, tamper=None):
    """Feed a survey through the INS; return (t_s, position error, 6-dof NEES, 3-sigma) at every `every_s`."""
    ins = InsFrontEnd(cfg or NavConfig.model_validate({"sensor_profile": profile}))
    rows, next_t = [], 0
    for key, m in survey.messages:
        kind = key.rsplit("/", 1)[1]
        if tamper:
            m = tamper(kind, m)
        if kind == "ahrs":
            if ins.on_ahrs(m) and ins.ekf.t_ns >= next_t:
                next_t = ins.ekf.t_ns + int(every_s * 1e9)
                e = ins.ekf
                p, R = survey.truth_at(e.t_ns)
                x = np.r_[p - e.p, so3_log(e.R.T @ R)]
                P = e.pose_covariance()
                rows.append((e.t_ns * 1e-9, x, float(x @ np.linalg.solve(P, x)), 3 * np.sqrt(np.diag(P))))
        else:
            getattr(ins, f"on_{kind}")(m)
    return ins, rows


@pytest.mark.parametrize("profile", ["low-cost", "high-cost"])
def test_nees_in_chi2_band_over_monte_carlo_runs(profile):
    runs, duration = 5, 150.0
    nees = []
    for seed in range(runs):
        s = synthetic.generate(duration_s=duration, seed=100 + seed, sensor_profile=profile, mbes=False, usbl_period_s=0)
        _, rows = run_ins(s, profile)
        nees.append([r[2] for r in rows if r[0] > 10])
    nees = np.array(nees)  # runs x times
    dof = 6 * runs
    lo, hi = chi2.ppf(0.005, dof) / runs, chi2.ppf(0.995, dof) / runs
    per_time = nees.mean(axis=0)
    inside = np.mean((per_time > lo) & (per_time < hi))
    assert inside >= 0.8, f"average NEES {np.round(per_time, 2)} outside [{lo:.2f}, {hi:.2f}] too often"
    assert lo < per_time.mean() < hi


def test_error_within_reported_covariance_and_drift_growth():
    s = synthetic.generate(duration_s=240.0, seed=7, sensor_profile="low-cost", mbes=False, usbl_period_s=0)
    ins, rows = run_ins(s, "low-cost")
    errs = np.array([np.abs(r[1]) for r in rows])
    three_sigma = np.array([r[3] for r in rows])
    assert np.mean(errs[:, :3] <= three_sigma[:, :3]) > 0.97
    # Heading uncertainty grows (the AHRS offset at alignment is unobservable without GNSS), but the
    # drift *rate* is learned from AHRS heading minus integrated rate sensor: far below drift x time.
    yaw_sigma = three_sigma[:, 5] / 3
    assert yaw_sigma[-1] > 3 * yaw_sigma[2]
    assert yaw_sigma[-1] < 0.5 * abs(s.yaw_drift_rps) * 240
    e = ins.ekf
    sd = math.sqrt(e.P[13, 13])
    assert sd < 0.3 * abs(s.yaw_drift_rps)
    assert abs(e.d - s.yaw_drift_rps) < 3 * sd


def test_alignment_from_gnss_and_ahrs():
    s = synthetic.generate(duration_s=20.0, seed=3, sensor_profile="high-cost", mbes=False, usbl_period_s=0)
    ins, rows = run_ins(s, "high-cost", every_s=1.0)
    assert ins.aligned and ins.counters["aligned_with_gnss"] == 1
    t, x, nees, three_sigma = rows[0]
    assert np.all(np.abs(x[:2]) < three_sigma[:2]) and np.linalg.norm(x[:2]) < 0.2


def test_nan_inputs_rejected_and_counted():
    s = synthetic.generate(duration_s=120.0, seed=4, sensor_profile="high-cost", mbes=False, usbl_period_s=0)
    rng = np.random.default_rng(0)

    def poison(kind, m):
        if rng.random() < 0.1:
            m2 = type(m)()
            m2.CopyFrom(m)
            if kind == "ahrs":
                m2.orientation.x = math.nan
            elif kind == "dvl" and m2.bottom_lock:
                m2.velocity.y = math.nan
            elif kind == "depth":
                m2.depth_m = math.nan
            return m2
        return m

    ins, rows = run_ins(s, "high-cost", tamper=poison)
    assert ins.counters["rejected:ahrs"] > 50 and ins.counters["rejected:dvl"] > 10 and ins.counters["rejected:depth"] > 10
    assert np.all(np.isfinite(ins.ekf.P)) and np.all(np.isfinite(ins.ekf.p))
    assert np.linalg.norm(rows[-1][1][:3]) < 1.0


def test_dvl_bottom_lock_loss_predicts_through_with_inflated_covariance():
    common = dict(duration_s=160.0, seed=5, sensor_profile="high-cost", mbes=False, usbl_period_s=0)
    lost = synthetic.generate(dvl_loss=[(80.0, 110.0)], **common)
    ok = synthetic.generate(**common)
    ins_l, rows_l = run_ins(lost, "high-cost")
    _, rows_ok = run_ins(ok, "high-cost")
    assert ins_l.counters["dvl_no_lock"] > 100
    i = next(k for k, r in enumerate(rows_l) if r[0] >= 105)
    sig_l, sig_ok = rows_l[i][3][:2], rows_ok[i][3][:2]
    assert np.all(sig_l > 1.5 * sig_ok)  # covariance inflated while predicting without DVL
    assert np.all(np.abs(rows_l[i][1][:2]) < sig_l)  # and the error stays inside it
    assert np.all(np.isfinite(rows_l[-1][1]))


def test_stale_samples_dropped():
    s = synthetic.generate(duration_s=30.0, seed=6, sensor_profile="high-cost", mbes=False, usbl_period_s=0)
    ins, _ = run_ins(s, "high-cost")
    old = msgs.DepthSample(depth_m=10.0, std_m=0.2)
    old.header.sample_ns = ins.ekf.t_ns - 5_000_000_000
    ins.on_depth(old)
    assert ins.counters["stale:depth"] == 1
