"""The simulated DVL's water track: the velocity relative to the water (the current taken out), valid only
where its layer lies in the water, drawn from its own noise stream (bottom track unchanged by it)."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.config import SensorModels, SimConfig, TerrainConfig
from services.sim.core import SimCore

TERRAIN = TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)


def _dvl_samples(steps=300, **cfg):
    """(DvlSample, the UUV state it was made from, the current then) of a submerged UUV under way."""
    c = SimCore(SimConfig(terrain=TERRAIN, uuv_start={"depth_m": 20.0}, **cfg), seed=3, sensor_profile="high-cost")
    made = []
    sample = c.dvl.sample

    def capture(state, world):
        m = sample(state, world)
        made.append((m, state.velocity_map.copy(), np.array(state.R), state.omega_body.copy(), state.current_map.copy()))
        return m

    c.dvl.sample = capture
    streams = []
    try:
        for k in range(steps):
            if k % 5 == 0:
                c.command("uuv", [0.6, 0.5, 0.4])
            streams += [(o.key, o.msg) for o in c.step() if "/sensors/" in o.key]
    finally:
        c.close()
    return c, made, streams


def test_water_track_is_the_velocity_through_the_water():
    c, made, _ = _dvl_samples(steps=800, current={"mean_mps": (0.3, -0.2, 0.0), "layer_offset_std_mps": 0.0})
    R_sm, lever = c.dvl.R_sb, c.dvl.lever
    checked = 0
    for m, v_map, R, w_body, current in made[20:]:
        assert m.water_track and m.bottom_lock
        R = R.reshape(3, 3)
        v_dvl = (R @ R_sm).T @ (v_map + R @ np.cross(w_body, lever))
        through_water = v_dvl - (R @ R_sm).T @ current
        got = np.array([m.water_velocity.x, m.water_velocity.y, m.water_velocity.z])
        assert np.all(np.abs(got - through_water) < 5 * m.water_velocity_std_mps), (got, through_water)
        assert np.linalg.norm(got - v_dvl) > 0.2  # the 0.36 m/s current is in it
        checked += 1
    assert checked >= 60
    assert 0.002 < made[-1][0].water_velocity_std_mps < 0.01  # 0.3 % of ~1 m/s and 2 mm/s (high-cost)


def test_bottom_track_and_the_other_sensors_do_not_change_with_water_track():
    _, _, with_wt = _dvl_samples(steps=150)
    _, _, without = _dvl_samples(steps=150, sensors={"dvl_water_track": False})
    assert len(with_wt) == len(without) > 100
    for (ka, a), (kb, b) in zip(with_wt, without, strict=True):
        assert ka == kb
        if ka == "uuv/sensors/dvl":
            assert b.water_track is False and not b.HasField("water_velocity")
            a.ClearField("water_track"), a.ClearField("water_velocity"), a.ClearField("water_velocity_std_mps")
        assert a.SerializeToString(deterministic=True) == b.SerializeToString(deterministic=True), ka


def test_no_water_track_when_its_layer_reaches_the_seafloor():
    _, made, _ = _dvl_samples(steps=100, sensors={"dvl_water_layer_far_m": 500.0})
    assert all(m.bottom_lock and not m.water_track and np.isnan(m.water_velocity.x) for m, *_ in made[5:])


def test_the_layer_must_lie_in_front_of_the_transducer():
    with pytest.raises(ValueError, match="greater than 0"):
        SensorModels(dvl_water_layer_far_m=0.0)
