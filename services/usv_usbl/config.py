"""`[nodes.usv_usbl.config]`: noise believed for the fix covariance, mounts, timing.

Noise defaults come from the scenario's sensor profile (coopnav.profiles, Table 1):
USBL range / horizontal / vertical angle STD, GNSS position STD (also used for the
vertical unless gnss_vertical_std_m is set) and the AHRS orientation STD (each
Euler angle). Any value can be set explicitly; the validated config holds the
effective numbers.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationInfo, model_validator

from coopnav import geometry, mavlink
from coopnav.acoustic.mavlink_frames import (
    HEADER_BYTES,
    PARITY_DESCRIPTION,
    fill_bitrate,
    fill_frame_bytes,
    frame_air_time_s,
)
from coopnav.config import StrictModel
from coopnav.profiles import profile
from coopnav.vehicles import UsvGeometry
from services.usv_usbl.fixmodel import FixNoise, Mounts


class UsblServiceConfig(StrictModel):
    range_std_m: float = Field(ge=0)
    horizontal_angle_std_rad: float = Field(ge=0)
    vertical_angle_std_rad: float = Field(ge=0)
    gnss_std_m: float = Field(ge=0, description="horizontal 1-sigma of the USV GNSS antenna, m")
    gnss_vertical_std_m: float = Field(ge=0)
    attitude_std_rad: float = Field(ge=0, description="1-sigma of each USV Euler angle, rad")
    range_scale_std: float = Field(
        0.0, ge=0, lt=0.2, description="relative 1-sigma of the USBL's range scale, i.e. of the sound speed it ranges "
        "with (0.01: a speed known to +-15 m/s); adds (this x slant range)^2 to the range variance of each fix",
    )
    misalignment_std_rad: float = Field(
        0.0, ge=0, le=0.2, description="1-sigma of the transceiver's mounting error left after calibration, about "
        "each of its axes, rad (0.001: ~0.06 deg); adds it to each fix's covariance (fixmodel.py)",
    )
    geometry: UsvGeometry = UsvGeometry()
    # Only a dead pose stream needs this: with the last sample > max_extrapolation_s old the
    # ping is dropped anyway. Long, so a stream merely delivered late is never cut short.
    max_wait_s: float = Field(
        5.0, ge=0, description="a pose stream silent past a ping for this long (sim time) is not waited for, s"
    )
    max_extrapolation_s: float = Field(0.25, ge=0)
    motion_compensation: Literal["ping", "reception"] = Field(
        "ping", description="which moment's USV pose turns a measurement into the map: the ping's (the simulator's "
        "instant timing) or the reply's arrival (sim.sensors.usbl_timing = acoustic; services/usv_usbl/core.py)",
    )
    transponder_turnaround_s: float = Field(0.0, ge=0, description="the transponder's reply latency, s (stamps a "
                                            "reception-compensated fix at the reply's departure)")
    buffer_s: float = Field(10.0, gt=0)
    send_over_link: bool = True
    viz_trail_s: float = Field(60.0, ge=0, description="how long each fix's dot stays on usv/usbl/viz/fix (Foxglove's "
                               "3D panel), s of sim time; 0: the latest fix and its 95 % ellipsoid only")
    send_line_of_sight: bool = Field(
        False, description="send each fix with its line of sight from the transceiver (the 36-byte version 2 payload, "
        "for a UUV that estimates the USBL's range scale); needs a link whose frames take 36 B (typical: 64, harsh: 32)",
    )
    send_transceiver_attitude: bool = Field(
        False, description="send each fix with its line of sight and the transceiver frame's attitude (the 42-byte "
        "version 3 payload, for a UUV that estimates the transceiver's mounting error, graph.usbl_mounting_error); "
        "needs a link whose frames take 42 B (typical: 64)",
    )
    # One-way travel time beacons (coopnav.acoustic.usv_beacon): the USV's modem transducer position
    # every beacon_period_s of data time, for a UUV ranging on its synchronized clock; 0 = none.
    beacon_period_s: float = Field(0.0, ge=0, description="range beacon period, s (0 = no beacons)")
    beacon_velocity_baseline_s: float = Field(1.0, gt=0, description="GNSS baseline of the beacon's velocity, s")
    # The MAVLink relay (relay.py): the ground station's frames for the UUV (usv/mavlink/in/*, target system 1)
    # down through the modem, the UUV's answers up on usv/mavlink/relayed.
    relay_mavlink: bool = Field(True, description="relay the ground station's MAVLink for the UUV over the acoustic link")
    relay_latency_s: float = Field(
        1.0, ge=0, description="a relayed frame is handed to the modem this long after the ground station stamped it "
        "(the radio hop and the relay: data time, the same every run), s",
    )
    relay_resend_min_s: float = Field(
        5.0, ge=0, allow_inf_nan=False, description="a ground station's resend of a frame relayed less than this "
        "before (its content the same but for sequence, signature and a command's confirmation) is not relayed "
        "again, s of data time (0: every copy goes)",
    )
    relay_store_uploads: bool = Field(
        True, description="take a ground station's mission or rally upload for the UUV at the USV at once (answered "
        "in the UUV's name: MISSION_ACK = stored) and hand it on to the UUV through the modem, its verdict following "
        "as a STATUSTEXT (upload_store.py); false: relay it item by item, a round trip through the modem each",
    )
    relay_upload_max_items: int = Field(500, ge=1, description="the longest upload stored (items; the UUV's own "
                                        "limit, uuv_autopilot.limits.max_items, still applies)")  # fmt: skip
    relay_reply_age_s: float = Field(
        2.0, ge=0, allow_inf_nan=False, description="the relay acts on the UUV's answer to a stored upload this long "
        "after its delivery (data time: the same step every run; more than the link's delivery lag), s",
    )
    relay_upload_window: int = Field(4, ge=1, description="items of a stored upload in flight to the UUV at once "
                                     "(1: stop and wait, one round trip through the modem per item)")  # fmt: skip
    relay_upload_retry_s: float = Field(20.0, gt=0, allow_inf_nan=False, description="after this long without the UUV "
                                        "asking for a later item (or twice the shortest round trip seen, if longer), "
                                        "a stored upload's window goes again from the first item it lacks, s of data "
                                        "time")  # fmt: skip
    relay_upload_tries: int = Field(10, ge=1, description="sends of a stored upload's window in a row without "
                                    "progress before its delivery is given up")  # fmt: skip
    modem_frame_bytes: int = Field(
        None, gt=HEADER_BYTES, description="the modem's frame size, bytes: MAVLink frames cross in fragments this "
        "big (default: the scenario link profile's, typical 64, harsh 32)",
    )  # fmt: skip
    modem_bitrate_bps: float | None = Field(
        None, ge=0, allow_inf_nan=False, description="the modem's bit rate, bit/s: the relay hands its fragments to "
        "the modem one per frame's air time (8 x modem_frame_bytes / this) (default: the scenario link profile's, "
        "typical 1000, harsh 250; None or 0: all at once)",
    )
    modem_parity: bool = Field(True, description=PARITY_DESCRIPTION)
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY, description="the deployment's MAVLink key (the "
                                                "relay passes only frames it verifies)")  # fmt: skip

    @model_validator(mode="before")
    @classmethod
    def _defaults_from_profile(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict):
            return data
        scenario = (info.context or {}).get("scenario")
        prof = profile(getattr(scenario, "sensor_profile", "high-cost"))
        filled = {
            "range_std_m": prof.usbl.range_std_m,
            "horizontal_angle_std_rad": prof.usbl.horizontal_angle_std_rad,
            "vertical_angle_std_rad": prof.usbl.vertical_angle_std_rad,
            "gnss_std_m": prof.gnss.position_std_m,
            "attitude_std_rad": prof.ahrs.orientation_std_rad,
        }
        filled.update(data)
        filled.setdefault("gnss_vertical_std_m", filled["gnss_std_m"])
        return fill_bitrate(fill_frame_bytes(filled, info.context), info.context)

    @property
    def fragment_interval_s(self) -> float:
        """Air time of one modem frame, s (0: no pacing)."""
        return frame_air_time_s(self.modem_frame_bytes, self.modem_bitrate_bps)

    def mounts(self) -> Mounts:
        g = self.geometry
        return Mounts(
            transceiver_position_b=np.array(g.usbl_transceiver.position_m),
            transceiver_rotation_bT=geometry.euler_to_rot(*g.usbl_transceiver.rpy_rad),
            gnss_position_b=np.array(g.gnss.position_m),
        )

    def noise(self) -> FixNoise:
        return FixNoise(
            range_std_m=self.range_std_m,
            horizontal_angle_std_rad=self.horizontal_angle_std_rad,
            vertical_angle_std_rad=self.vertical_angle_std_rad,
            gnss_horizontal_std_m=self.gnss_std_m,
            gnss_vertical_std_m=self.gnss_vertical_std_m,
            attitude_std_rad=(self.attitude_std_rad,) * 3,
            range_scale_std=self.range_scale_std,
            misalignment_std_rad=self.misalignment_std_rad,
        )

    def ahrs_rotation_bs(self) -> np.ndarray:
        return geometry.euler_to_rot(*self.geometry.ahrs.rpy_rad)
