"""[nodes.usv_follower.config]: standoff, speed limits, fix timeout, gains, MAVLink identity."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from coopnav import mavlink
from coopnav.config import StrictModel


class Gains(StrictModel):
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    i_limit: float = Field(0.3, ge=0)


class FollowerConfig(StrictModel):
    standoff_m: float = Field(15.0, ge=0, description="horizontal distance kept from the UUV, m")
    lateral_offset_m: float = Field(
        0.0, description="follow a point this far to the side of the UUV's course (starboard positive), m; 0 = trail "
        "it. A range-only (OWTT) UUV needs the USV off its track: from behind and above, ranges barely see cross-track",
    )
    lateral_weave_period_s: float = Field(
        0.0, ge=0, description="0 = hold the lateral offset; > 0 = weave across the UUV's track between "
        "+-lateral_offset_m with this period (a sine), so the ranges see the UUV from both sides, s",
    )
    orbit_period_s: float = Field(
        0.0, description="0 = off; != 0 = circle the UUV at |lateral_offset_m| (the follow point goes round it "
        "once per |period|: > 0 clockwise seen from above, < 0 anticlockwise), whatever its course or speed, so "
        "the ranges see it from every side, also while it hovers, s",
    )
    orbit_until_s: float = Field(
        0.0, ge=0, description="0 = orbit for the whole run; > 0 = circle the UUV only until this sim time, then "
        "follow it as without orbit_period_s (a calibration orbit at the start: the USBL head's mounting error "
        "is observable from every side, graph.usbl_mounting_error), s",
    )
    station_m: tuple[float, float] | None = Field(
        None, description="keep station at this map point (north, east, m) while the UUV is within station_range_m "
        "of it, instead of following (state station): a survey the USBL reaches from one point; None = follow",
    )
    station_range_m: float = Field(
        200.0, gt=0, description="horizontal distance of the UUV from station_m within which the USV keeps station "
        "(beyond it: follow, and back to the station once the UUV is within 90 % of it), m",
    )
    max_range_m: float = Field(300.0, gt=0, description="USBL maximum slant range, m")
    max_speed_mps: float = Field(2.0, gt=0, description="fastest the USV is asked to go, m/s")
    approach_gain: float = Field(0.05, gt=0, description="extra speed per metre beyond the standoff, 1/s")
    max_accel_mps2: float = Field(0.15, gt=0, description="slew limit of the speed setpoint, m/s^2")
    fix_timeout_s: float = Field(8.0, gt=0, description="no fix for this long -> hold position, s")
    fix_age_s: float = Field(
        2.0, ge=0, description="use a USBL fix from its ping time + this on (>= lock-step lag + worst fix latency), s"
    )
    seek_on_status: bool = Field(
        True,
        description="no fresh fix, but the UUV's uuv_status packet (its own estimate, over the modem) is newer: "
        "steer to where it reports itself (state seek), e.g. to come into USBL range; off = hold",
    )
    status_timeout_s: float = Field(
        25.0, gt=0, description="a uuv_status is sought this long after its estimate time (the UUV sends one per 10 s), s"
    )
    status_age_s: float = Field(
        4.0,
        ge=0,
        description="use a uuv_status from its delivery + this on (> the 3 s after which the link stops waiting "
        "for a silent sender, so waiting for its delivery horizon cannot stall the lock-step), s",
    )
    in_range_fix_age_s: float = Field(3.0, gt=0, description="a fix counts for time-in-range this long, s")
    max_prediction_s: float = Field(5.0, ge=0, description="longest extrapolation of the UUV track, s")
    hold_radius_m: float = Field(8.0, gt=0, description="station-keeping circle while holding, m")
    lookahead_m: float = Field(10.0, gt=0, description="LOS lookahead on the approach line, m")
    speed_ff: tuple[float, float] = Field((0.17, 0.13), description="surge setpoint = a v + b v^2 (v in m/s)")
    speed: Gains = Field(default_factory=lambda: Gains(kp=0.3, ki=0.05))
    heading: Gains = Field(default_factory=lambda: Gains(kp=1.5, ki=0.0, kd=2.0))
    control_period_s: float = Field(0.1, gt=0, description="one command per this much AHRS sample time, s")
    gnss_order: Literal["causal", "wait"] = Field(
        "causal",
        description="which GNSS samples go with an AHRS sample: causal = those stamped before it, used as it "
        "arrives (the bus keeps causal order); wait = those stamped <= it, holding it until a GNSS sample at "
        "least as late arrives (adds up to one GNSS period to the command latency)",
    )
    telemetry_period_s: float = Field(0.25, gt=0)
    heartbeat_period_s: float = Field(1.0, gt=0)
    report_uuv_traffic: bool = Field(True, description="send the UUV as the USV knows it (its newest USBL fix or "
                                     "status packet) as ADSB_VEHICLE with each HEARTBEAT (traffic.py)")  # fmt: skip
    status_period_s: float = Field(1.0, gt=0)
    auto_arm: bool = Field(True, description="follow from the start (a GCS can disarm / re-arm)")
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY)
    sysid: int = Field(mavlink.SYSID_USV, ge=1, le=254)

    @model_validator(mode="after")
    def _station_inside_range(self):  # station_range_m holds for a station a ground station sends too
        if self.station_m is not None and not all(math.isfinite(c) for c in self.station_m):
            raise ValueError(f"station_m {list(self.station_m)}: north and east must be finite (map, m)")
        if self.station_range_m >= self.max_range_m:
            raise ValueError(f"station_range_m {self.station_range_m:g} must be inside the USBL range (< "
                             f"max_range_m {self.max_range_m:g}; the UUV's depth adds to the slant range)")
        return self

    @model_validator(mode="after")
    def _standoff_inside_range(self):
        if self.standoff_m >= 0.5 * self.max_range_m:
            raise ValueError("standoff_m must be well inside the USBL range (< max_range_m / 2)")
        if abs(self.lateral_offset_m) + self.standoff_m >= 0.5 * self.max_range_m:
            raise ValueError("|lateral_offset_m| + standoff_m must be well inside the USBL range (< max_range_m / 2)")
        if self.orbit_period_s != 0:
            if self.lateral_offset_m == 0 or self.lateral_weave_period_s > 0:
                raise ValueError("orbit_period_s circles the UUV at |lateral_offset_m|: set lateral_offset_m, and "
                                 "no lateral_weave_period_s")  # fmt: skip
            orbit = 2 * math.pi * abs(self.lateral_offset_m) / abs(self.orbit_period_s)
            if orbit > 0.75 * self.max_speed_mps:
                raise ValueError(
                    f"orbit_period_s {self.orbit_period_s:g} s: circling at {orbit:.2f} m/s leaves too little of "
                    f"max_speed_mps {self.max_speed_mps:g} to keep up with the UUV (at most 3/4 of it: |period| >= "
                    f"{2 * math.pi * abs(self.lateral_offset_m) / (0.75 * self.max_speed_mps):.0f} s)"
                )
        if self.lateral_weave_period_s > 0:
            if self.lateral_offset_m == 0:
                raise ValueError("lateral_weave_period_s weaves between +-lateral_offset_m: set lateral_offset_m")
            crossing = 2 * math.pi * abs(self.lateral_offset_m) / self.lateral_weave_period_s
            if crossing > 0.75 * self.max_speed_mps:
                raise ValueError(
                    f"lateral_weave_period_s {self.lateral_weave_period_s:g} s: crossing the track at up to "
                    f"{crossing:.2f} m/s leaves too little of max_speed_mps {self.max_speed_mps:g} to keep up "
                    f"with the UUV (at most 3/4 of it: period >= {2 * math.pi * abs(self.lateral_offset_m) / (0.75 * self.max_speed_mps):.0f} s)"
                )
        return self
