"""DVL water track with the ocean current as EKF states (ekf.water_track): the Jacobian against finite
differences, the velocity kept measured without bottom lock, the current learnt, and what the front end
does with samples that have no (or a bad) water track."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from coopnav.schemas import msgs
from coopnav.vehicles import Mount, UuvGeometry
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.ekf import InsEkf
from services.uuv_nav.ekf_state import TH, C, V, W
from services.uuv_nav.ins import InsFrontEnd
from services.uuv_nav.lie import so3_exp

CURRENT = (0.06, 0.03)  # m/s, map north and east
GEOMETRY = UuvGeometry(dvl=Mount(position_m=(-0.35, 0.02, 0.08), rpy_rad=(0.01, -0.02, math.pi / 4)))


def _filter() -> InsEkf:
    cfg = NavConfig.model_validate({"geometry": GEOMETRY.model_dump(), "ekf": {"water_track": True}})
    e = InsEkf(cfg.ekf, cfg.geometry, 1e-5)
    e.align(0, so3_exp(np.array([0.05, -0.03, 1.2])), np.zeros(3), np.ones(3), 0.01)
    e.v[:] = (0.9, 0.05, -0.02)
    e.w[:] = (0.01, -0.02, 0.03)
    e._x[C] = CURRENT
    return e


def _h(e: InsEkf, R, v, w, c) -> np.ndarray:
    """What the water track measures, written out: R_dvl^T (v + w x r_dvl - R^T c)."""
    return e.R_dvl.T @ (v + np.cross(w, e.r_dvl) - R.T @ np.array([c[0], c[1], 0.0]))


def test_the_water_track_jacobian_matches_finite_differences():
    e = _filter()
    R, v, w, c = e.R.copy(), e.v.copy(), e.w.copy(), e._x[C].copy()
    H = np.zeros((3, e.n))
    captured = {}

    def capture(r, lo, hi, H_c, Rn, gate=None):
        H[:, lo:hi] = H_c
        captured["r"] = r
        return True

    e._update = capture
    z = np.array([0.3, -0.2, 0.1])
    e.update_water_track(z, 0.01)
    assert np.allclose(captured["r"], z - _h(e, R, v, w, c), atol=1e-12)
    eps = 1e-6
    for i in range(e.n):
        d = np.zeros(e.n)
        d[i] = eps
        moved = _h(e, R @ so3_exp(d[TH]), v + d[V], w + d[W], c + d[C])
        numeric = (moved - _h(e, R, v, w, c)) / eps
        assert np.allclose(H[:, i], numeric, atol=1e-5), (i, H[:, i], numeric)


SURVEY_S = 215.0  # bottom lock again for the last 15 s (the current's estimate at the end is checked)


@functools.cache
def _survey(profile: str) -> synthetic.Survey:
    """SURVEY_S with 100 s of it (100-200 s) without bottom lock, in the current; shared, never modified."""
    return synthetic.generate(duration_s=SURVEY_S, seed=21, sensor_profile=profile, mbes=False, usbl_period_s=0,
                              dvl_loss=[(100.0, 200.0)], current_mps=CURRENT)


@functools.cache
def _run(water_track: bool, profile: str, v1_samples: bool = False, dvl_loss_q: float | None = None):
    """(front end, {t_s: horizontal error}) over _survey(profile); the same arguments, the same run."""
    s = _survey(profile)
    ekf = {"water_track": water_track, "dvl_loss_velocity_random_walk": dvl_loss_q}
    fe = InsFrontEnd(NavConfig.model_validate({"sensor_profile": profile, "ekf": ekf}))
    errors = {}
    for key, m in s.messages:
        kind = key.rsplit("/", 1)[1]
        if v1_samples and kind == "dvl":
            m = msgs.DvlSample.FromString(m.SerializeToString())
            m.ClearField("water_track")  # what a v1 sample decodes to
        getattr(fe, f"on_{kind}")(m)
        if kind == "ahrs" and fe.aligned:
            i = int(np.searchsorted(s.t_ns, fe.ekf.t_ns))
            errors[round(fe.ekf.t_ns * 1e-9, 2)] = float(np.linalg.norm(fe.ekf.p[:2] - s.p[i][:2]))
    return fe, errors


@pytest.mark.parametrize(("profile", "dvl_loss_q", "bound_m", "without_m"), [
    ("high-cost", None, 0.1, 0.14),  # the accelerometer (white noise only, as Table 1's) carries the velocity
    ("low-cost", None, 1.0, 2.0),
    ("high-cost", 0.5, 0.2, 2.0),  # an accelerometer the filter does not trust without bottom lock
])
def test_without_bottom_lock_water_track_keeps_the_position(profile, dvl_loss_q, bound_m, without_m):
    fe, err = _run(True, profile, dvl_loss_q=dvl_loss_q)
    _, err_off = _run(False, profile, dvl_loss_q=dvl_loss_q)
    assert err[99.0] < 0.1 and err_off[99.0] < 0.1  # bottom lock until 100 s
    assert err[199.9] < bound_m < without_m < err_off[199.9], (err[199.9], err_off[199.9])
    c, S = fe.ekf.current()
    assert np.all(np.abs(c - CURRENT) < 4 * np.sqrt(np.diag(S)) + 1e-3), (c, S)
    assert fe.counters["water_track_used"] == 5 * SURVEY_S and fe.counters["dvl_no_lock"] == 500  # 5 Hz DVL


def test_v1_samples_and_bad_water_track_leave_the_filter_as_without_it():
    fe_v1, err_v1 = _run(True, "high-cost", v1_samples=True)
    _, err_off = _run(False, "high-cost")
    assert fe_v1.counters["water_track_used"] == 0
    assert abs(err_v1[199.9] - err_off[199.9]) < 0.5  # the same information (the filter has two more states)
    fe = InsFrontEnd(NavConfig.model_validate({"ekf": {"water_track": True}}))
    bad = msgs.DvlSample(bottom_lock=False, water_track=True, water_velocity_std_mps=0.01)
    bad.water_velocity.x = float("nan")
    fe._advance = lambda t, what: True
    fe.on_dvl(bad)
    assert fe.counters["rejected:dvl_water_track"] == 1 and fe.counters["water_track_used"] == 0


def test_a_checkpoint_of_the_other_filter_layout_is_not_used():
    plain = InsFrontEnd(NavConfig.model_validate({"ekf": {"water_track": False}}))
    plain.ekf.align(0, np.eye(3), np.zeros(3), np.ones(3), 0.01)
    fe = InsFrontEnd(NavConfig.model_validate({"ekf": {"water_track": True}}))
    with pytest.raises(ValueError, match="20 states, this filter has 22"):
        fe.ekf.restore(plain.ekf.state())
    fe._resume(plain.ekf.state(), 1_000_000)
    assert fe.counters["checkpoint_not_used"] == 1 and not fe.aligned


@pytest.mark.parametrize("profile", ["low-cost", "high-cost"])
def test_pose_and_current_are_consistent_with_their_covariances_over_monte_carlo_runs(profile):
    """NEES of the pose (6 dof, over time) and of the current at the end (2 dof) in their chi-square bands, with
    50 s without bottom lock in each run and a different current each time."""
    from scipy.stats import chi2

    from tests.test_nav_ekf import run_ins

    runs, pose_nees, current_nees = 5, [], 0.0
    cfg = NavConfig.model_validate({"sensor_profile": profile, "ekf": {"water_track": True}})
    for seed in range(runs):
        current = np.random.default_rng(seed).normal(0.0, 0.1, 2)
        s = synthetic.generate(duration_s=150.0, seed=100 + seed, sensor_profile=profile, mbes=False, usbl_period_s=0,
                               current_mps=tuple(current), dvl_loss=[(60.0, 110.0)])
        ins, rows = run_ins(s, profile, cfg=cfg)
        pose_nees.append([r[2] for r in rows if r[0] > 10])
        c, S = ins.ekf.current()
        current_nees += float((c - current) @ np.linalg.solve(S, c - current))
    per_time = np.array(pose_nees).mean(axis=0)
    lo, hi = chi2.ppf(0.005, 6 * runs) / runs, chi2.ppf(0.995, 6 * runs) / runs
    assert np.mean((per_time > lo) & (per_time < hi)) >= 0.8 and lo < per_time.mean() < hi, np.round(per_time, 2)
    assert chi2.ppf(0.005, 2 * runs) < current_nees < chi2.ppf(0.995, 2 * runs), current_nees


def test_the_published_pose_carries_the_current_estimate():
    from services.uuv_nav.core import POSE, NavCore

    s = synthetic.generate(duration_s=90.0, seed=4, sensor_profile="high-cost", mbes=False, usbl_period_s=0,
                           current_mps=CURRENT)
    poses = {}
    for wt in (True, False):
        core = NavCore(NavConfig.model_validate({"method": "ins", "ekf": {"water_track": wt}}))
        out = [m for key, msg in s.messages for t, m in core.handle(key.rsplit("/", 1)[1], msg) if t == POSE]
        poses[wt] = out[-1]
    last = poses[True]
    assert len(last.current_covariance) == 4 and 0 < last.current_covariance[0] < 1e-4
    assert abs(last.current.x - CURRENT[0]) < 0.01 and abs(last.current.y - CURRENT[1]) < 0.01
    assert len(poses[False].current_covariance) == 0 and not poses[False].HasField("current")
