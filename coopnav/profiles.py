"""Sensor noise profiles: exactly the paper's Table 1 (low-cost / high-cost).

Used by the simulator (what noise to add) and as the default of what the
navigation believes; any value can be overridden from the scenario.
"""

from __future__ import annotations

from pydantic import Field

from coopnav.config import StrictModel


class AhrsNoise(StrictModel):
    orientation_std_rad: float = Field(ge=0)
    angular_velocity_std_rps: float = Field(ge=0)
    linear_acceleration_std_mps2: float = Field(ge=0)
    yaw_drift_rps: float = Field(ge=0)


class DvlNoise(StrictModel):
    velocity_percent: float = Field(ge=0, description="1-sigma noise as % of speed")
    velocity_std_mps: float = Field(ge=0)
    altitude_std_m: float = Field(ge=0)
    # Water track (not in the paper's Table 1): the velocity relative to a water layer a few metres
    # out, noisier than bottom track (weaker, volume backscatter), same form: % of speed and absolute.
    water_track_percent: float = Field(ge=0, description="1-sigma water-track noise as % of speed")
    water_track_std_mps: float = Field(ge=0)


class UsblNoise(StrictModel):
    range_std_m: float = Field(ge=0)
    horizontal_angle_std_rad: float = Field(ge=0)
    vertical_angle_std_rad: float = Field(ge=0)
    max_range_m: float = Field(gt=0)


class GnssNoise(StrictModel):
    position_std_m: float = Field(ge=0)


class DepthNoise(StrictModel):
    depth_std_m: float = Field(ge=0)


class SensorProfile(StrictModel):
    ahrs: AhrsNoise
    dvl: DvlNoise
    usbl: UsblNoise
    gnss: GnssNoise
    depth: DepthNoise


PROFILES: dict[str, SensorProfile] = {
    "low-cost": SensorProfile(
        ahrs=AhrsNoise(
            orientation_std_rad=0.002,
            angular_velocity_std_rps=0.002,
            linear_acceleration_std_mps2=0.01,
            yaw_drift_rps=0.00015,
        ),
        dvl=DvlNoise(velocity_percent=1.01, velocity_std_mps=0.0001, altitude_std_m=0.001,
                     water_track_percent=2.0, water_track_std_mps=0.005),
        usbl=UsblNoise(range_std_m=0.67, horizontal_angle_std_rad=0.00175, vertical_angle_std_rad=0.00175, max_range_m=300),
        gnss=GnssNoise(position_std_m=0.0362),
        depth=DepthNoise(depth_std_m=0.2),
    ),
    "high-cost": SensorProfile(
        ahrs=AhrsNoise(
            orientation_std_rad=0.0001745,
            angular_velocity_std_rps=0.001,
            linear_acceleration_std_mps2=0.00004,
            yaw_drift_rps=0.000015,
        ),
        dvl=DvlNoise(velocity_percent=0.1, velocity_std_mps=0.00001, altitude_std_m=0.001,
                     water_track_percent=0.3, water_track_std_mps=0.002),
        usbl=UsblNoise(
            range_std_m=0.01, horizontal_angle_std_rad=0.000175, vertical_angle_std_rad=0.000175, max_range_m=300
        ),
        gnss=GnssNoise(position_std_m=0.0362),
        depth=DepthNoise(depth_std_m=0.2),
    ),
}


def profile(name: str, overrides: dict | None = None) -> SensorProfile:
    """The named Table-1 profile with optional nested overrides, e.g. {"dvl": {"velocity_percent": 0.5}}."""
    if name not in PROFILES:
        raise ValueError(f"unknown sensor profile {name!r} (choose {', '.join(PROFILES)})")
    base = PROFILES[name].model_dump()
    for section, values in (overrides or {}).items():
        base.setdefault(section, {}).update(values)
    return SensorProfile.model_validate(base)
