"""Sea state: the JONSWAP sea surface, and the USV floating on it."""

import math

import numpy as np
import pytest

from coopnav.geometry import rot_to_euler
from services.sim.config import WaveConfig
from services.sim.sensors.position import GnssModel
from services.sim.waves import GRAVITY, Waves
from services.sim.world import World
from tests.test_sim_physics import still_water_config


def sea(seed: int = 1, **cfg) -> Waves:
    return Waves(WaveConfig(**({"significant_height_m": 1.5} | cfg)), np.random.default_rng(seed))


def test_the_components_carry_the_significant_height_asked_for_and_a_series_shows_it():
    w = sea(significant_height_m=2.0, peak_period_s=6.0)
    assert w.significant_height() == pytest.approx(2.0, rel=1e-12)
    t = np.arange(0.0, 3600.0, 0.25)
    series = np.array([w.elevation(10.0, -20.0, ti) for ti in t])
    assert 4.0 * np.std(series) == pytest.approx(2.0, rel=0.06)  # an hour of 32 components
    assert abs(np.mean(series)) < 0.05
    many = w.elevations([10.0, 10.0, 60.0], [-20.0, -20.0, 5.0], 33.0)  # several points at once
    assert many[0] == many[1] == pytest.approx(w.elevation(10.0, -20.0, 33.0)) and many[2] != many[0]


def test_the_spectrum_peaks_at_the_peak_period():
    w = sea(peak_period_s=8.0, components=64)
    energy = w.amplitude_m**2
    assert 2 * math.pi / w.omega_rad_s[np.argmax(energy)] == pytest.approx(8.0, rel=0.05)
    k = np.hypot(w.k_north, w.k_east)
    assert k == pytest.approx(w.omega_rad_s**2 / GRAVITY)  # deep water: w^2 = g k


def test_a_long_crested_wave_travels_towards_its_direction_at_its_phase_speed():
    w = sea(components=1, spreading_deg=0.0, direction_deg=90.0)  # one wave, travelling east
    c = float(w.omega_rad_s[0] / math.hypot(w.k_north[0], w.k_east[0]))  # phase speed, m/s
    for t in (0.0, 3.7, 11.0):
        assert w.elevation(5.0, 30.0, t + 30.0 / c) == pytest.approx(w.elevation(5.0, 0.0, t), abs=1e-9)
        assert w.elevation(25.0, 0.0, t) == pytest.approx(w.elevation(5.0, 0.0, t), abs=1e-9)  # crests run north-south


def test_the_same_seed_draws_the_same_sea_and_a_calm_one_has_no_waves():
    a, b, other = sea(3), sea(3), sea(4)
    assert a.elevation(1.0, 2.0, 40.0) == b.elevation(1.0, 2.0, 40.0) != other.elevation(1.0, 2.0, 40.0)
    assert sea(significant_height_m=0.0).calm


def usv_motion(hs: float, seconds: float = 90.0) -> tuple[float, float, float]:
    cfg = still_water_config()
    cfg.waves = WaveConfig(significant_height_m=hs, peak_period_s=5.0, direction_deg=45.0)
    w = World(cfg, seed=2)
    try:
        w.place("usv", 0.0, 0.0, -0.25)
        roll, pitch, heave = [], [], []
        for k in range(int(seconds * cfg.physics_hz)):
            w.step((0.0, 0.0, 0.0), (0.0, 0.0))
            if k * w.dt > 20.0:  # settled
                r, p, _ = rot_to_euler(np.array(w.usv.R).reshape(3, 3))
                roll.append(r), pitch.append(p), heave.append(w.usv.position[2])
        return float(np.std(roll)), float(np.std(pitch)), float(np.std(heave))
    finally:
        w.close()


def test_the_usv_heaves_rolls_and_pitches_in_waves_and_stays_level_in_a_calm_sea():
    calm = usv_motion(0.0)
    assert max(calm) < 1e-6
    roll, pitch, heave = usv_motion(1.0)
    assert heave == pytest.approx(1.0 / 4.0, rel=0.35)  # a 5 m hull on 5 s waves (39 m long) follows the surface
    assert math.radians(0.3) < roll < math.radians(15.0) and math.radians(0.3) < pitch < math.radians(15.0)


def test_a_gnss_antenna_under_a_crest_has_no_fix():
    from coopnav.geoframe import TangentPlane
    from coopnav.profiles import GnssNoise
    from coopnav.vehicles import Mount

    class State:
        def point(self, lever):
            return np.array([0.0, 0.0, -0.5])  # 0.5 m above the mean sea surface

    def model(surface):
        return GnssModel("usv/gnss", Mount(position_m=(0.0, 0.0, -0.5)), GnssNoise(position_std_m=0.5),
                         np.random.default_rng(0), TangentPlane((37.5, 129.5)), surface)  # fmt: skip

    assert model(None).sample(State()).valid
    assert model(lambda n, e: 0.3).sample(State()).valid  # a trough-to-crest 0.3 m: still above
    assert not model(lambda n, e: 0.7).sample(State()).valid  # awash
