"""The USBL transceiver's mounting error: the simulator measures in the turned frame the processing does not
know (services/sim/sensors/usbl.py, core.usbl_misalignment), and the fix covariance counts what a calibration
leaves of it (services/usv_usbl/fixmodel.py, misalignment_std_rad)."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from coopnav import geometry
from coopnav.vehicles import Mount
from services.sim.config import SensorModels, SimConfig
from services.sim.core import SimCore
from services.sim.sensors.usbl import UsblModel, usbl_misalignment
from services.usv_usbl.config import UsblServiceConfig
from services.usv_usbl.fixmodel import FixNoise, direction, fix_covariance, transponder_position
from tests.test_usbl_fix import GEOMETRIES, MOUNTS, Mounts, measure, noise_of
from tests.test_usbl_timing import QUIET, TP_LEVER, TX_LEVER, Body, run_ping, yawing


def test_a_mounting_error_moves_each_fix_by_the_covariance_term_it_adds():
    """Fixes of one transponder through transceivers turned by m ~ N(0, s^2 I): their spread is the term."""
    s = 0.005  # ~0.3 deg
    noise = noise_of("high-cost")
    with_error = FixNoise(**{**noise.__dict__, "misalignment_std_rad": s})
    rng = np.random.default_rng(3)
    for p_true, antenna, rpy in GEOMETRIES:
        z = np.array(measure(p_true, antenna, rpy))
        samples = []
        for m in rng.normal(0.0, s, (3000, 3)):
            turned = Mounts(MOUNTS.transceiver_position_b, MOUNTS.transceiver_rotation_bT @ geometry.euler_to_rot(*m),
                            MOUNTS.gnss_position_b)  # the true frame: the processing still believes MOUNTS
            samples.append(transponder_position(*measure(p_true, antenna, rpy, turned), antenna, rpy, MOUNTS)[0])
        extra = fix_covariance(*z, rpy, MOUNTS, with_error) - fix_covariance(*z, rpy, MOUNTS, noise)
        spread = np.cov(np.array(samples).T)
        scale = np.trace(extra)
        assert scale == pytest.approx((s * z[0]) ** 2 * 2, rel=1e-9)  # two axes across the line of sight
        assert np.abs(spread - extra).max() < 0.08 * scale, (spread, extra)
        los = transponder_position(z[0], z[1], z[2], antenna, rpy, MOUNTS)[0] - transponder_position(
            0.0, z[1], z[2], antenna, rpy, MOUNTS)[0]
        assert np.linalg.norm(extra @ los) < 1e-9 * scale * z[0]  # nothing along the line of sight


def model(timing: str, misalignment=(0.0, 0.0, 0.0)) -> UsblModel:
    return UsblModel(Mount(position_m=tuple(TX_LEVER)), Mount(position_m=tuple(TP_LEVER)), QUIET,
                     np.random.default_rng(0), 1500.0, 0.0, timing=timing, misalignment_rpy_rad=misalignment)  # fmt: skip


@pytest.mark.parametrize("timing", ["instant", "acoustic"])
def test_the_simulated_transceiver_measures_in_its_turned_frame(timing):
    uuv = Body(lambda t: yawing(t, 0.0, p0=(40.0, 15.0, 50.0), yaw0=0.0))
    usv = Body(lambda t: yawing(t, 0.0, p0=(0.0, 0.0, -0.3), yaw0=0.3))
    straight, _ = run_ping(model(timing), usv, Body(uuv.at))
    yawed, _ = run_ping(model(timing, (0.0, 0.0, 0.01)), Body(usv.at), Body(uuv.at))
    # A transceiver turned 0.01 rad about its z axis sees the reply 0.01 rad less far round, as far off.
    assert yawed.horizontal_angle_rad == pytest.approx(straight.horizontal_angle_rad - 0.01, abs=1e-12)
    assert yawed.vertical_angle_rad == pytest.approx(straight.vertical_angle_rad, abs=1e-12)
    assert yawed.slant_range_m == pytest.approx(straight.slant_range_m, rel=1e-14)  # the same travel
    for m in [(0.01, 0.0, 0.0), (0.0, -0.02, 0.0), (0.004, 0.003, -0.01)]:
        turned, _ = run_ping(model(timing, m), Body(usv.at), Body(uuv.at))
        expected = geometry.euler_to_rot(*m).T @ direction(straight.horizontal_angle_rad, straight.vertical_angle_rad)
        got = direction(turned.horizontal_angle_rad, turned.vertical_angle_rad)
        assert np.allclose(got, expected, atol=1e-12)
        assert np.linalg.norm(got - direction(straight.horizontal_angle_rad, straight.vertical_angle_rad)) > 0.005


def test_the_run_s_mounting_error_is_the_configured_one_plus_a_draw_of_its_own():
    fixed = SensorModels(usbl_misalignment_rpy_rad=(0.001, -0.002, 0.003))
    assert usbl_misalignment(fixed, 7) == (0.001, -0.002, 0.003)
    drawn = SensorModels(usbl_misalignment_std_rad=0.002)
    a, b, c = usbl_misalignment(drawn, 7), usbl_misalignment(drawn, 7), usbl_misalignment(drawn, 8)
    assert a == b and a != c and all(0 < abs(x) < 0.01 for x in a)
    both = SensorModels(usbl_misalignment_rpy_rad=(0.001, -0.002, 0.003), usbl_misalignment_std_rad=0.002)
    assert np.allclose(np.subtract(usbl_misalignment(both, 7), a), (0.001, -0.002, 0.003), atol=1e-15)


def test_a_drawn_mounting_error_leaves_every_other_stream_alone():
    def first_pings(sensors: dict) -> list[float]:
        core = SimCore(SimConfig(sensors=sensors), seed=7)
        return [float(x) for x in core.usbl.rng.standard_normal(5)] + [float(core.uuv_ahrs.rng.standard_normal())]

    assert first_pings({"usbl_misalignment_std_rad": 0.01}) == first_pings({})


@pytest.mark.parametrize("bad", [(0.0, 0.0, 0.5), (math.nan, 0.0, 0.0)])
def test_a_mounting_error_that_is_not_small_is_refused(bad):
    with pytest.raises(ValidationError, match="usbl_misalignment_rpy_rad"):
        SensorModels(usbl_misalignment_rpy_rad=bad)
    with pytest.raises(ValidationError):
        UsblServiceConfig(misalignment_std_rad=-0.001)
    assert UsblServiceConfig(misalignment_std_rad=0.001).noise().misalignment_std_rad == 0.001
