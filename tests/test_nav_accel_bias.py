"""The accelerometer bias as EKF states (ekf.accel_bias): learnt with bottom lock, it carries an unaided
dive that an unmodelled bias wrecks; without a bias in the data the estimate stays at zero; a checkpoint
of the other layout is refused."""

from __future__ import annotations

import numpy as np
import pytest

from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.ins import InsFrontEnd
from tests.test_nav_ekf import run_ins

BIAS = (0.02, -0.015, 0.01)  # m/s^2, body frame (~2 mg)


def _run(profile: str, accel_bias: bool, bias=BIAS):
    """100 s with bottom lock, then 60 s without; the horizontal position error at each AHRS sample."""
    s = synthetic.generate(duration_s=160.0, seed=21, sensor_profile=profile, mbes=False, usbl_period_s=0,
                           dvl_loss=[(100.0, 160.0)], accel_bias_mps2=bias)
    cfg = NavConfig.model_validate({"sensor_profile": profile, "ekf": {"water_track": False, "accel_bias": accel_bias}})
    fe, rows = run_ins(s, profile, every_s=0.0, cfg=cfg)
    return fe, {round(t, 2): float(np.linalg.norm(x[:2])) for t, x, _, _ in rows}


@pytest.mark.parametrize(("profile", "bound_m"), [("high-cost", 1.2), ("low-cost", 2.5)])  # measured 0.73, 1.40
def test_a_learnt_bias_carries_the_unaided_dive(profile, bound_m):
    fe, err = _run(profile, accel_bias=True)
    _, err_without = _run(profile, accel_bias=False)
    assert err[99.0] < 0.2 and err_without[99.0] < 0.2  # bottom lock hides the bias from the position
    # 60 s of 2 mg double-integrated is ~30 m; learnt, what is left is the bias's residual and the heading.
    assert err_without[159.9] > 15.0, err_without[159.9]
    assert err[159.9] < bound_m, err[159.9]
    b, S = fe.ekf.accel_bias()
    sigma = np.sqrt(np.diag(S))
    assert np.all(np.abs(b - BIAS) < 3 * sigma) and np.all(np.abs(b - BIAS) < 1e-3), (b, sigma)
    assert np.all(sigma < 0.01)  # from 0.05 at alignment


def test_without_a_bias_in_the_data_the_estimate_stays_at_zero():
    fe, err = _run("high-cost", accel_bias=True, bias=(0.0, 0.0, 0.0))
    b, S = fe.ekf.accel_bias()
    assert np.all(np.abs(b) < 3 * np.sqrt(np.diag(S))) and np.all(np.abs(b) < 1e-3), b
    assert err[159.9] < 1.2  # measured 0.75: the bias estimate's noise, where a filter without it drifts 0.1 m


def test_the_layout_and_checkpoints():
    plain = InsFrontEnd(NavConfig.model_validate({"ekf": {"water_track": False}}))
    plain.ekf.align(0, np.eye(3), np.zeros(3), np.ones(3), 0.01)
    assert plain.ekf.n == 20 and plain.ekf.accel_bias() is None
    both = InsFrontEnd(NavConfig.model_validate({"ekf": {"water_track": True, "accel_bias": True}}))
    assert both.ekf.n == 25 and both.ekf.A == slice(22, 25)
    with pytest.raises(ValueError, match="20 states, this filter has 25"):
        both.ekf.restore(plain.ekf.state())
    both._resume(plain.ekf.state(), 1_000_000)
    assert both.counters["checkpoint_not_used"] == 1 and not both.aligned


def test_the_odometry_across_the_correction_at_lock_back_carries_its_covariance():
    """At bottom lock the filter's position jumps (the bias, seen again, corrects it through their correlation) and
    the dead reckoning re-anchors there: the motion across that step must say how uncertain the jump is, or a graph
    node on either side takes it for measured motion (coop's online pose was 45 m off at a 0.1 m sigma; here a 2.1 m sigma, now 24.5 m)."""
    s = synthetic.generate(duration_s=90.0, seed=21, sensor_profile="high-cost", mbes=False, usbl_period_s=0,
                           dvl_loss=[(0.0, 65.0)], accel_bias_mps2=BIAS, surface_s=5.0)  # as r0c0: 5 s of GNSS
    cfg = NavConfig.model_validate({"method": "coop", "sensor_profile": "high-cost",
                                    "ekf": {"water_track": False, "accel_bias": True}})
    fe, rows = run_ins(s, "high-cost", every_s=0.0, cfg=cfg)
    ahrs_times = [round(t * 1e9) for t, *_ in rows]
    t_back = 65_000_000_000
    t1 = max(t for t in ahrs_times if t < t_back)
    t2 = min(t for t in ahrs_times if t > t_back)
    T_rel, S = fe.history.relative(t1, t2)
    (p1, R1), (p2, _) = s.truth_at(t1), s.truth_at(t2)
    jump = T_rel[:3, 3] - R1.T @ (p2 - p1)  # what the step moved beyond the true motion (body frame)
    assert np.linalg.norm(jump) > 5.0, jump  # measured 15.7 m: the bias was half learnt from GNSS
    assert float(jump @ np.linalg.solve(S[3:6, 3:6], jump)) < 16.3, (jump, np.sqrt(np.diag(S[3:6, 3:6])))  # chi2 3, 99.9 %
