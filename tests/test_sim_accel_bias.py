"""An accelerometer bias (sensors.ahrs_accel_bias_std_mps2): constant, seeded, and nothing else changes."""

from __future__ import annotations

import numpy as np

from services.sim.config import SimConfig
from services.sim.core import SimCore


def ahrs_and_others(bias_std: float, steps: int = 250):
    cfg = SimConfig.model_validate({"sensors": {"ahrs_accel_bias_std_mps2": bias_std}})
    core = SimCore(cfg, seed=5, sensor_profile="low-cost")
    accel, others = [], []
    for k in range(steps):
        if k % 5 == 0:
            core.command("uuv", [0.6, 0.5, 0.4])  # under way: the specific force varies
        for o in core.step():
            key, msg = o.key, o.msg
            if key == "uuv/sensors/ahrs":
                a = msg.linear_acceleration
                accel.append((a.x, a.y, a.z))
            elif key.startswith(("uuv/sensors/", "usv/sensors/")):
                others.append((key, msg.SerializeToString()))
    core.close()
    return np.array(accel), others, core.uuv_ahrs.accel_bias


def test_the_bias_is_a_constant_offset_of_the_specific_force_and_leaves_every_other_sample_as_it_was():
    plain, others, none = ahrs_and_others(0.0)
    biased, others_biased, bias = ahrs_and_others(0.03)
    assert none == (0.0, 0.0, 0.0) and 0 < np.linalg.norm(bias) < 0.2
    assert len(plain) > 50 and np.allclose(biased - plain, bias, atol=1e-12)  # the same noise, offset
    assert others == others_biased  # DVL, depth, GNSS, MBES, USBL, the USV's AHRS: unchanged
    assert ahrs_and_others(0.03)[2] == bias  # seeded
