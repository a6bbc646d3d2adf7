"""The dead reckoning without bottom lock: the motion over one interval (the online pose's) carries the
velocity error that persists through the dive, while the graph's edges keep independent increments."""

from __future__ import annotations

import numpy as np

from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig
from services.uuv_nav.ins import InsFrontEnd

CHI2_3DOF_999 = 16.27


def test_the_online_motion_over_a_second_late_in_a_dive_has_the_filters_velocity_sigma_not_the_edges():
    """coop's online pose is its latest fix node plus the motion since (<= 1 s): late in an unaided dive that
    motion was given var_v * 2 t per second, a sigma of metres for centimetres of error (r0c0: 3.8 m at 67 s)."""
    s = synthetic.generate(duration_s=80.0, seed=5, sensor_profile="high-cost", mbes=False, usbl_period_s=0,
                           dvl_loss=[(20.0, 80.0)])
    fe = InsFrontEnd(NavConfig.model_validate({"method": "coop", "sensor_profile": "high-cost"}))
    checked, next_ns = 0, 40_000_000_000
    for key, m in s.messages:
        kind = key.rsplit("/", 1)[1]
        if kind != "ahrs":
            getattr(fe, f"on_{kind}")(m)
            continue
        if not (fe.on_ahrs(m) and fe.ekf.t_ns >= next_ns):
            continue
        next_ns += 5_000_000_000
        t2 = fe.history.t_last
        t1 = t2 - 1_000_000_000
        T12, _, S_online = fe.history.relative_to_latest(t1)
        _, S_edge = fe.history.relative(t1, t2)
        sigma_online, sigma_edge = (float(np.sqrt(np.trace(S[3:6, 3:6]))) for S in (S_online, S_edge))
        # the filter's own velocity sigma over 1 s
        sigma_v = float(np.sqrt(np.trace(fe.ekf.P[6:9, 6:9])))
        assert 0.8 * sigma_v < sigma_online < 1.5 * sigma_v, (fe.ekf.t_ns, sigma_online, sigma_v)
        unaided_s = (t2 - 20e9) * 1e-9  # the edge spreads var_v * 2 t over each second
        assert sigma_online < 1.5 * sigma_edge / np.sqrt(2 * unaided_s), (sigma_online, sigma_edge)
        (p1, R1), (p2, R2) = s.truth_at(t1), s.truth_at(t2)
        error = R2.T @ (R1 @ T12[:3, 3] - (p2 - p1))  # of the motion, in the latest body frame (rho)
        assert float(error @ np.linalg.solve(S_online[3:6, 3:6], error)) < CHI2_3DOF_999, (error, sigma_online)
        checked += 1
    assert checked >= 7


def test_an_online_interval_across_a_re_anchor_keeps_the_edges_covariance():
    """Across the step where bottom lock comes back (the dead reckoning re-anchors to the filter's corrected
    position) the online interval is the edge's: the jump's covariance is in it."""
    s = synthetic.generate(duration_s=60.0, seed=5, sensor_profile="high-cost", mbes=False, usbl_period_s=0,
                           dvl_loss=[(10.0, 40.0)])
    fe = InsFrontEnd(NavConfig.model_validate({"method": "coop", "sensor_profile": "high-cost"}))
    t_before, compared = None, False
    for key, m in s.messages:
        kind = key.rsplit("/", 1)[1]
        if kind != "ahrs":
            getattr(fe, f"on_{kind}")(m)
            continue
        if not fe.on_ahrs(m):
            continue
        t = fe.history.t_last
        if t_before is None and t >= 39_500_000_000:
            t_before = t
        if t_before is not None and t >= 40_500_000_000:
            _, _, S_online = fe.history.relative_to_latest(t_before)
            _, S_edge = fe.history.relative(t_before, t)
            assert fe.dr.anchors >= 2  # aligned, then re-anchored at lock back
            np.testing.assert_allclose(S_online[3:6, 3:6], S_edge[3:6, 3:6], rtol=1e-6, atol=1e-9)
            compared = True
            break
    assert compared
