"""[nodes.uuv_autopilot.config]: navigation source, mission limits, guidance and control gains."""

from __future__ import annotations

import re
from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from coopnav import mavlink
from coopnav.acoustic.mavlink_frames import (
    HEADER_BYTES,
    PARITY_DESCRIPTION,
    fill_bitrate,
    fill_frame_bytes,
    frame_air_time_s,
)
from coopnav.config import StrictModel


class PidGains(StrictModel):
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    i_limit: float = Field(0.5, ge=0, description="largest integral contribution (output units)")


class MissionLimits(StrictModel):
    max_items: int = Field(500, ge=1, description="longest mission accepted (items)")
    max_depth_m: float = Field(200.0, gt=0, description="deepest waypoint accepted, m")
    min_altitude_m: float = Field(5.0, ge=0, description="lowest altitude waypoint accepted, m")
    max_range_m: float = Field(5000.0, gt=0, description="farthest waypoint from the map origin, m")
    max_speed_mps: float = Field(1.6, gt=0, description="fastest DO_CHANGE_SPEED accepted, m/s")
    max_rally_points: int = Field(20, ge=0, description="most rally points (MAV_MISSION_TYPE_RALLY) accepted")


class AutopilotConfig(StrictModel):
    nav_source: str = Field("uuv/nav/ins/pose", description="NavPose key guidance uses (INS as in the paper)")
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY, description="key name in deploy/keys/ or a key file path")
    sysid: int = Field(mavlink.SYSID_UUV, ge=1, le=254)
    limits: MissionLimits = Field(default_factory=MissionLimits)
    cruise_speed_mps: float = Field(1.0, gt=0, description="until a DO_CHANGE_SPEED item")
    acceptance_radius_m: float = Field(5.0, gt=0, description="when an item gives none")
    lookahead_m: float = Field(10.0, gt=0, description="LOS lookahead distance, m")
    min_altitude_m: float = Field(4.0, ge=0, description="altitude-mode safety floor, m")
    max_vertical_rate_mps: float = Field(0.3, gt=0, description="slew limit of the depth setpoint, m/s")
    hold_radius_m: float = Field(10.0, gt=0, description="surface station-keeping circle, m")
    battery_abort_pct: float = Field(
        0.0, ge=0, lt=100, description="abort (surface and hold, MAV_CMD_DO_FLIGHTTERMINATION's) once the battery "
        "monitor (uuv/sensors/battery) reads less charge than this, %; 0 = never",
    )
    battery_return_pct: float = Field(
        0.0, ge=0, lt=100, description="return home (MAV_CMD_NAV_RETURN_TO_LAUNCH's) once the battery reads less "
        "charge than this, %; 0 = never",
    )
    battery_return_reserve_pct: float = Field(
        0.0, ge=0, lt=100, description="return home once the charge left after the way home (its distance at "
        "return_speed_mps, or the way up at surfacing_rate_mps if longer, at the mission's mean power so far, x "
        "return_energy_margin) would be less than this, % of the capacity; 0 = never",
    )
    return_energy_margin: float = Field(1.5, ge=1, description="the way home's energy estimate is multiplied by this")
    battery_age_s: float = Field(
        2.0, ge=0, description="act on a battery sample this long after its stamp (data time: the abort comes at "
        "the same control step every run; > the lock-step lag, so the sample has arrived), s",
    )
    link_loss_timeout_s: float = Field(
        0.0, ge=0, description="act (link_loss_action) once nothing has come from the USV over the acoustic link "
        "(uuv/link/rx) for this long during a mission, sim s; 0 = never (link_watch.py)",
    )
    link_loss_action: Literal["return", "abort"] = Field(
        "return", description="on lost contact: return (to the nearest of home and the rally points) or abort "
        "(surface and hold where it is)",
    )
    link_age_s: float = Field(
        5.0, ge=0, description="decide on deliveries stamped this long before the control step (data time: the "
        "link publishes a delivery when its model reaches it, behind sim time by the lock-step lag and its own "
        "horizon), s",
    )
    return_depth_m: float = Field(
        0.0, ge=0, description="depth of the way home, m; 0 = on the surface (GNSS); below it the altitude floor "
        "min_altitude_m holds with the DVL",
    )
    return_speed_mps: float | None = Field(None, gt=0, description="speed of the way home, m/s (default cruise_speed_mps)")
    surface_heave: float = Field(-0.3, ge=-1, le=0, description="heave setpoint while surfacing (up)")
    surfacing_rate_mps: float = Field(
        0.12, gt=0, description="the vertical speed the battery reserve plans the way up at, m/s (the simulated "
        "UUV rises at ~0.13 m/s at surface_heave -0.3)",
    )
    nav_timeout_s: float = Field(2.0, gt=0, description="thrusters off when the estimate is older, s")
    storage_period_s: float = Field(1.0, ge=0, description="sim seconds between writes of the mission and its "
                                    "progress to the run's state/ (storage.py; 0 = none)")  # fmt: skip
    storage_max_gap_s: float = Field(10.0, gt=0, description="stored state older than this at a restarted "
                                     "process's first control step is not used, sim s")  # fmt: skip
    speed_ff: float = Field(0.38, ge=0, description="surge setpoint per (m/s)^2 of demanded speed")
    speed: PidGains = Field(default_factory=lambda: PidGains(kp=0.5, ki=0.1, i_limit=0.3))
    heading: PidGains = Field(default_factory=lambda: PidGains(kp=2.5, ki=0.02, kd=1.2, i_limit=0.1))
    depth: PidGains = Field(default_factory=lambda: PidGains(kp=0.5, ki=0.02, kd=1.0, i_limit=0.5))
    control_period_s: float = Field(0.1, gt=0, description="one command per this much NavPose sample time, s")
    dvl_order: Literal["causal", "wait"] = Field(
        "causal",
        description="which DVL sample goes with a pose: causal = the latest stamped before it, used as the pose "
        "arrives (the bus keeps causal order); wait = the latest stamped <= it, holding the pose until a DVL "
        "sample at least as late arrives (adds up to one DVL period to the command latency)",
    )
    telemetry_period_s: float = Field(0.25, gt=0, description="ATTITUDE / LOCAL / GLOBAL_POSITION")
    heartbeat_period_s: float = Field(1.0, gt=0, description="HEARTBEAT, SYS_STATUS, MISSION_CURRENT")
    status_period_s: float = Field(1.0, gt=0, description="uuv/autopilot/status")
    acoustic_status_period_s: float = Field(10.0, gt=0, description="uuv_status packet on uuv/link/tx: from the first control step at or after each multiple")
    acoustic_commands: bool = Field(
        True, description="take the MAVLink the USV's modem relays (uuv/link/rx, kind mavlink) and answer the same "
        "way (acoustic_commands.py)",
    )
    acoustic_command_age_s: float = Field(
        2.0, ge=0, description="act on a relayed frame at the first control step this long after its delivery "
        "(data time: the same step every run), s",
    )
    acoustic_telemetry_period_s: float | None = Field(
        10.0, gt=0, description="while the radio is down (radio_max_depth_m), the UUV's report "
        "(acoustic_telemetry_format) goes up the modem (signed, for the USV's relay to pass to the ground stations) "
        "from the first control step at or after each multiple of this, unless a ground station stopped the reports "
        "(MAV_CMD_CONTROL_HIGH_LATENCY 0; 1 starts them again), s; None = never",
    )
    acoustic_telemetry_format: Literal["high_latency2", "full"] = Field(
        "high_latency2", description="what goes up the modem each acoustic_telemetry_period_s: HIGH_LATENCY2 (one "
        "66-byte frame: mode, position, heading, target, speeds, battery, failures; coopnav/high_latency.py) or "
        "\"full\": HEARTBEAT, SYS_STATUS and GLOBAL_POSITION_INT (~145 bytes)",
    )
    radio_max_depth_m: float | None = Field(
        None, gt=0, description="the radio (MAVLink on the bus: uuv/mavlink/in/*, uuv/mavlink/out) works only while "
        "the navigation's depth is less than this (the antenna above water), m; None = at any depth (idealised)",
    )
    modem_frame_bytes: int = Field(
        None, gt=HEADER_BYTES, description="the modem's frame size, bytes: answers cross in fragments this big "
        "(default: the scenario link profile's, typical 64, harsh 32)",
    )  # fmt: skip
    modem_bitrate_bps: float | None = Field(
        None, ge=0, allow_inf_nan=False, description="the modem's bit rate, bit/s: the fragments of the answers and "
        "the telemetry go to the modem one per frame's air time (8 x modem_frame_bytes / this), so a burst of them "
        "does not overflow its queue (default: the scenario link profile's, typical 1000, harsh 250; None or 0: all "
        "at once)",
    )
    modem_parity: bool = Field(True, description=PARITY_DESCRIPTION)

    @model_validator(mode="before")
    @classmethod
    def _frame_bytes(cls, data, info: ValidationInfo):
        return fill_bitrate(fill_frame_bytes(data, info.context), info.context)

    @property
    def fragment_interval_s(self) -> float:
        """Air time of one modem frame, s (0: no pacing)."""
        return frame_air_time_s(self.modem_frame_bytes, self.modem_bitrate_bps)

    @model_validator(mode="after")
    def _battery_thresholds(self):
        for name in ("battery_return_pct", "battery_return_reserve_pct"):
            level = getattr(self, name)
            if level and self.battery_abort_pct and level <= self.battery_abort_pct:
                raise ValueError(f"{name} ({level:g}) must be above battery_abort_pct ({self.battery_abort_pct:g}): "
                                 "the return comes before the abort")  # fmt: skip
        return self

    @property
    def return_speed(self) -> float:
        return self.return_speed_mps if self.return_speed_mps is not None else self.cruise_speed_mps

    @field_validator("nav_source")
    @classmethod
    def _nav_key(cls, v: str) -> str:
        if not re.fullmatch(r"uuv/nav/[A-Za-z0-9_-]+/pose", v):
            raise ValueError("must be a navigation pose key uuv/nav/<method>/pose")
        return v
