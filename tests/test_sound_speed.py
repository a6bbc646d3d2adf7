"""Sound-speed profiles: the harmonic mean of a piecewise-linear c(z) against numerical integration, the
straight-ray travel time, bad profiles refused; the UUV's OWTT ranges through the profile it believes."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav.acoustic.sound_speed import SoundSpeedProfile

CAST = [(0.0, 1525.0), (20.0, 1522.0), (60.0, 1495.0), (150.0, 1488.0)]  # a summer thermocline


@pytest.mark.parametrize(("z1", "z2"), [(0.6, 45.0), (10.0, 30.0), (45.0, 0.6), (-2.0, 200.0), (70.0, 120.0)])
def test_the_mean_slowness_integrates_the_profile(z1, z2):
    profile = SoundSpeedProfile(CAST)
    z = np.linspace(z1, z2, 400_001)
    numeric = float(np.trapezoid(1.0 / np.interp(z, profile.z, profile.c), z) / (z2 - z1))
    assert profile.mean_slowness(z1, z2) == pytest.approx(numeric, rel=1e-9)
    assert profile.mean_slowness(z1, z2) == pytest.approx(profile.mean_slowness(z2, z1), rel=1e-12)


def test_a_constant_profile_and_the_straight_ray_travel_time():
    a, b = np.array([0.0, 0.0, 0.6]), np.array([30.0, 40.0, 45.0])
    assert SoundSpeedProfile.constant(1500.0).travel_time(a, b) == pytest.approx(np.linalg.norm(b - a) / 1500.0)
    profile = SoundSpeedProfile(CAST)
    assert profile.travel_time(a, b) == pytest.approx(np.linalg.norm(b - a) * profile.mean_slowness(0.6, 45.0))
    assert profile.mean_slowness(5.0, 5.0) == pytest.approx(1.0 / profile.speed(5.0))
    assert 1500.0 < profile.harmonic_mean_speed(0.6, 45.0) < 1525.0  # warm water above the thermocline


@pytest.mark.parametrize(("points", "match"), [([], "at least one"), ([(10.0, 1500.0), (5.0, 1490.0)], "increase"),
                                              ([(0.0, 1500.0), (5.0, -1.0)], "> 0")])  # fmt: skip
def test_a_bad_profile_is_refused_in_one_line(points, match):
    with pytest.raises(ValueError, match=match):
        SoundSpeedProfile(points)
    from services.acoustic_link.config import AcousticLinkConfig
    from services.uuv_nav.config import OwttConfig

    with pytest.raises(ValueError, match=match):
        OwttConfig(sound_speed_profile=points)
    if points:
        with pytest.raises(ValueError, match=match):
            AcousticLinkConfig.model_validate({"profile": "typical", "sound_speed_profile": points})


def test_the_uuv_computes_its_ranges_with_the_profile_it_believes():
    """The same beacon's travel time: 1500 m/s everywhere, or the cast's harmonic mean between the USV
    transducer's depth and the UUV's."""
    from coopnav.acoustic import usv_beacon
    from coopnav.schemas import msgs
    from services.uuv_nav.config import OwttConfig
    from services.uuv_nav.owtt import range_from_packet

    beacon = usv_beacon.UsvBeacon(10_000_000_000, 20.0, 30.0, 0.6, 0.0, 0.0, 0.05, 0.05)
    msg = msgs.AcousticPacket(kind="usv_beacon", payload=usv_beacon.encode(beacon), emitted_ns=10_000_000_000,
                              arrival_ns=10_040_000_000)  # fmt: skip
    plain = range_from_packet(msg, OwttConfig(), uuv_depth_m=45.0)
    cast = range_from_packet(msg, OwttConfig(sound_speed_profile=CAST), uuv_depth_m=45.0)
    c = SoundSpeedProfile(CAST).harmonic_mean_speed(0.6, 45.0)
    assert plain.range_m == pytest.approx(1500.0 * 0.04) and cast.range_m == pytest.approx(c * 0.04, rel=1e-12)
    assert cast.range_std_m == pytest.approx(c * OwttConfig().toa_std_s)
