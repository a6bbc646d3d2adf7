"""Vehicle geometry shared by the simulator (truth) and the navigation (belief).

SPARUS II-like UUV and WAM-V 16-like USV; sensor mounts are poses of each sensor
frame in the vehicle body frame (FRD): position (m) and roll/pitch/yaw (rad).
The navigation defaults to the same mounts (a calibrated vehicle); either side
can override them from the scenario.
"""

from __future__ import annotations

from pydantic import Field

from coopnav.config import StrictModel

Vec3 = tuple[float, float, float]


class Mount(StrictModel):
    position_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_rad: Vec3 = (0.0, 0.0, 0.0)


class UuvGeometry(StrictModel):
    mass_kg: float = Field(52.0, gt=0)
    length_m: float = Field(1.6, gt=0)
    diameter_m: float = Field(0.23, gt=0)
    ahrs: Mount = Mount(position_m=(0.0, 0.0, 0.0))
    dvl: Mount = Mount(position_m=(-0.35, 0.0, 0.08))
    depth: Mount = Mount(position_m=(-0.5, 0.0, -0.05))
    mbes: Mount = Mount(position_m=(0.45, 0.0, 0.1))  # fan in the sensor y-z plane, across track
    gnss: Mount = Mount(position_m=(-0.6, 0.0, -0.25))
    usbl_transponder: Mount = Mount(position_m=(-0.2, 0.0, -0.13))


class UsvGeometry(StrictModel):
    mass_kg: float = Field(150.0, gt=0)
    length_m: float = Field(4.9, gt=0)
    beam_m: float = Field(2.4, gt=0)
    ahrs: Mount = Mount(position_m=(0.0, 0.0, -0.5))
    gnss: Mount = Mount(position_m=(0.0, 0.0, -1.2))
    usbl_transceiver: Mount = Mount(position_m=(0.5, 0.0, 0.6))  # on a pole below the hulls
