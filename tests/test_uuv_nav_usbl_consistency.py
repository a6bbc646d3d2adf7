"""The gate's innovation covariance is consistent: USBL fix innovations against the graph's prediction
follow chi2(3) when fixes have the low-cost geometry's anisotropic noise (0.25 / 0.13 / 0.63 m)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.core import NavCore
from tests.test_nav_core import feed


@pytest.mark.parametrize("seed", [5, 6])
def test_fix_innovations_follow_chi2_and_none_are_gated(seed):
    s = synthetic.generate(duration_s=300.0, seed=seed, sensor_profile="low-cost", leg_s=100, turn_s=40,
                           usbl_std_m=(0.25, 0.13, 0.63), mbes=False)
    core = NavCore(NavConfig.model_validate({"sensor_profile": "low-cost", "method": "coop"}))
    arrivals = [(f.sample_ns + 100_000_000, f) for f in s.fixes]  # 0.1 s through the link
    out = feed(core, s, arrivals)
    events = [m for k, m in out if k.endswith("usbl_factors")]
    d2 = np.array([m.mahalanobis for m in events if m.mahalanobis >= 0])
    n = len(d2)
    assert n > 0.95 * len(s.fixes)
    lo, hi = chi2.ppf(0.005, 3 * n) / n, chi2.ppf(0.995, 3 * n) / n
    assert lo < d2.mean() < hi, (d2.mean(), lo, hi)  # EKF-pose-difference edges gave 3.4-3.5 here
    assert core.all_counters().get("usbl:gated", 0) == 0
    traj = [m for k, m in out if k.endswith("/keyframes")][-1]
    e = [np.linalg.norm(np.array([kf.pose.position.x, kf.pose.position.y, kf.pose.position.z]) - s.truth_at(kf.stamp_ns)[0])
         for kf in traj.keyframes]
    assert np.sqrt(np.mean(np.square(e))) < 0.2
