"""The live view's navigation errors (services/foxglove_bridge/nav_error.py): each pose against ground truth
interpolated at its sample time, whichever of the two comes first, with its covariance's sigma and NEES."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav import schemas
from coopnav.geometry import euler_to_quat, set_quat
from services.foxglove_bridge.core import LiveView
from services.foxglove_bridge.nav_error import LiveErrors
from tests.test_foxglove_bridge import KeptSink

MS = 1_000_000


def truth_series(t0_ms: int, yaw_of=lambda t: 0.1) -> schemas.msgs.GroundTruthSeries:
    """Five physics steps of 20 ms from t0: north at 1 m/s, east 5 m, 30 m down."""
    m = schemas.msgs.GroundTruthSeries(vehicle="uuv")
    for k in range(1, 6):
        t = (t0_ms + 20 * k) / 1000
        m.sample_ns.append(round(t * 1e9))
        m.position_m.extend([t, 5.0, 30.0])
        m.orientation_wxyz.extend(euler_to_quat(0.0, 0.0, yaw_of(t)).tolist())
        m.velocity_map_mps.extend([1.0, 0.0, 0.0])
        m.velocity_body_mps.extend([1.0, 0.0, 0.0])
        m.angular_velocity_body_radps.extend([0.0, 0.0, 0.0])
    m.header.stamp_ns = m.sample_ns[-1]
    return m


def pose(method: str, t_ms: int, north: float, east: float, down: float, yaw: float, cov=None):
    m = schemas.msgs.NavPose(method=method)
    m.header.stamp_ns = m.header.sample_ns = t_ms * MS
    m.pose.position.x, m.pose.position.y, m.pose.position.z = north, east, down
    set_quat(m.pose.orientation, euler_to_quat(0.0, 0.0, yaw))
    if cov is not None:
        m.covariance.extend(np.diag(cov).ravel().tolist())
    return m


def test_a_pose_s_error_is_against_truth_interpolated_at_its_sample_time_with_sigma_and_nees():
    from coopnav.truth import truth_samples

    errors = LiveErrors()
    assert errors.on_truth(truth_samples(truth_series(0))) == []  # truth at 20 ... 100 ms
    (found,) = errors.on_pose(pose("coop", 50, 0.05 + 0.3, 5.0 - 0.4, 30.1, 0.15, cov=[0.04, 0.09, 1, 1, 1, 1]))
    key, e = found
    assert key == "live/uuv/nav/coop/error" and e.method == "coop" and e.header.sample_ns == 50 * MS
    assert (e.position_error.x, e.position_error.y, e.position_error.z) == pytest.approx((0.3, -0.4, 0.1))
    assert e.horizontal_m == pytest.approx(0.5) and e.yaw_error_rad == pytest.approx(0.05)
    assert e.horizontal_sigma_m == pytest.approx(math.sqrt(0.13))
    assert e.horizontal_nees == pytest.approx(0.3**2 / 0.04 + 0.4**2 / 0.09)


def test_a_pose_before_its_truth_waits_for_it_and_one_older_than_the_truth_kept_is_counted():
    from coopnav.truth import truth_samples

    errors = LiveErrors(keep_s=0.2)
    assert errors.on_pose(pose("ins", 130, 0.13, 5.0, 30.0, 0.1)) == []  # truth so far: none
    (early,) = errors.on_truth(truth_samples(truth_series(100)))  # 120 ... 200 ms: covers 130 ms
    assert early[1].horizontal_m == pytest.approx(0.0, abs=1e-12) and early[1].horizontal_sigma_m == 0.0
    for t0 in (200, 300, 400):
        errors.on_truth(truth_samples(truth_series(t0)))
    assert errors.on_pose(pose("ins", 150, 0.15, 5.0, 30.0, 0.1)) == [] and errors.no_truth == 1  # 0.2 s kept


def test_the_heading_error_is_the_shorter_way_round_across_north_south():
    from coopnav.truth import truth_samples

    errors = LiveErrors()
    errors.on_truth(truth_samples(truth_series(0, yaw_of=lambda t: math.pi - 0.01 + 0.2 * t)))  # across +-pi
    (found,) = errors.on_pose(pose("ins", 50, 0.05, 5.0, 30.0, -math.pi + 0.02))
    truth_yaw = math.pi - 0.01 + 0.2 * 0.05 - 2 * math.pi
    assert found[1].yaw_error_rad == pytest.approx(-math.pi + 0.02 - truth_yaw)


def test_the_view_sends_each_method_s_error_on_a_channel_of_its_own_in_sim_time():
    sink = KeptSink()
    view = LiveView(sink)
    t = truth_series(0)
    view.handle("sim/truth/uuv", "coopnav.v1.GroundTruthSeries", t.SerializeToString(), now_ns=100 * MS)
    for method in ("ins", "coop"):
        p = pose(method, 60, 0.06 + 1.0, 5.0, 30.0, 0.1)
        view.handle(f"uuv/nav/{method}/pose", "coopnav.v1.NavPose", p.SerializeToString(), now_ns=100 * MS)
    errors = [(k, t, schemas.decode("coopnav.v1.NavError", p)) for k, p, t in sink.logged if "error" in k]
    assert [(k, t) for k, t, _ in errors] == [("live/uuv/nav/ins/error", 60 * MS), ("live/uuv/nav/coop/error", 60 * MS)]
    assert all(e.horizontal_m == pytest.approx(1.0) for _, _, e in errors)
    assert ("live/uuv/nav/ins/error", "coopnav.v1.NavError") in [(k, n) for k, n, _ in sink.channels]
    quiet = KeptSink()
    off = LiveView(quiet, nav_errors=False)
    off.handle("sim/truth/uuv", "coopnav.v1.GroundTruthSeries", t.SerializeToString(), now_ns=100 * MS)
    off.handle("uuv/nav/ins/pose", "coopnav.v1.NavPose", pose("ins", 60, 0, 0, 0, 0).SerializeToString(), 100 * MS)
    assert len(quiet.logged) == 2


def test_thinning_holds_back_what_is_shown_not_what_the_errors_are_made_of_and_bad_payloads_are_counted():
    sink = KeptSink()
    view = LiveView(sink, max_rate_hz=1.0)  # at most one message a simulated second per key
    for k in range(10):  # truth every 0.1 s: one in ten shown
        t = truth_series(100 * k)
        view.handle("sim/truth/uuv", "coopnav.v1.GroundTruthSeries", t.SerializeToString(), now_ns=(100 * k + 100) * MS)
    p = pose("coop", 950, 0.95 + 0.2, 5.0, 30.0, 0.1)  # covered by the ninth series only (thinned from the view)
    view.handle("uuv/nav/coop/pose", "coopnav.v1.NavPose", p.SerializeToString(), now_ns=MS * 1000)
    (error,) = [schemas.decode("coopnav.v1.NavError", x) for k, x, _ in sink.logged if k.endswith("/error")]
    assert error.horizontal_m == pytest.approx(0.2) and view.thinned == 9
    view.handle("uuv/nav/ins/pose", "coopnav.v1.NavPose", b"\x0a\xff\xff", now_ns=MS * 1000)  # not a NavPose
    view.handle("uuv/failsafe", "coopnav.v1.FailsafeEvent", b"\x12\x05ab", now_ns=MS * 1000)
    assert view.malformed == 2 and view.sent == 5  # shown as they came (the viewer decodes or not), counted
