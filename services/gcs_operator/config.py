"""[nodes.gcs_operator.config]: the operator's script of commands, the path they take, retries."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from coopnav import mavlink
from coopnav.config import StrictModel

CommandName = Literal["return", "abort", "pause", "continue", "start", "arm", "disarm", "reports_off", "reports_on",
                      "param", "upload", "station", "follow"]  # fmt: skip
USV_COMMANDS = ("station", "follow")  # the USV's (by radio: it is on the surface); the others the UUV's


class ScriptedCommand(StrictModel):
    at_s: float = Field(ge=0, description="sim time the operator sends it, s")
    command: CommandName = Field(description="the UUV's: return (NAV_RETURN_TO_LAUNCH), abort (DO_FLIGHTTERMINATION), "
                                 "pause / continue (DO_PAUSE_CONTINUE 0 / 1), start (MISSION_START), arm / disarm "
                                 "(COMPONENT_ARM_DISARM 1 / 0: a UUV that is not armed refuses start), reports_off / reports_on "
                                 "(CONTROL_HIGH_LATENCY 0 / 1: its periodic reports up the modem), param (PARAM_SET of its parameter "
                                 "name to value: services/uuv_autopilot/params.py), upload (a new "
                                 "mission of waypoints_m: the mission protocol); the USV's: station (DO_REPOSITION "
                                 "to north_m, east_m) and follow (DO_FOLLOW)")  # fmt: skip
    north_m: float | None = Field(None, description="station: map north, m")
    east_m: float | None = Field(None, description="station: map east, m")
    waypoints_m: list[tuple[float, float]] | None = Field(
        None, min_length=1, description="upload: the new mission's waypoints, map (north, east), m, at altitude_m "
        "above the seafloor",
    )
    altitude_m: float = Field(20.0, gt=0, description="upload: the waypoints' altitude above the seafloor, m")
    name: str | None = Field(None, min_length=1, max_length=16, description="param: the UUV's parameter")
    value: float | None = Field(None, allow_inf_nan=False, description="param: its new value")

    @model_validator(mode="after")
    def _station_point(self):
        has_point = self.north_m is not None and self.east_m is not None
        if (self.command == "station") != has_point or (not has_point and (self.north_m, self.east_m) != (None, None)):
            raise ValueError("north_m and east_m go with command station, and only with it")
        if (self.command == "upload") != (self.waypoints_m is not None):
            raise ValueError("waypoints_m goes with command upload, and only with it")
        if (self.command == "param") != (self.name is not None and self.value is not None) or (
                self.command != "param" and (self.name, self.value) != (None, None)):  # fmt: skip
            raise ValueError("name and value go with command param, and only with it")
        return self

    @property
    def label(self) -> str:
        """What the records call it: the command, and for a param its name and value."""
        return f"param {self.name}={self.value:g}" if self.command == "param" else self.command

    @property
    def vehicle(self) -> str:
        return "usv" if self.command in USV_COMMANDS else "uuv"


class OperatorConfig(StrictModel):
    commands: list[ScriptedCommand] = Field(default_factory=list, description="sent one after another, in at_s order")
    path: Literal["radio", "acoustic"] = Field(
        "acoustic", description="the UUV's commands: radio straight to it (uuv/mavlink/in/operator, an idealised link "
        "that reaches it under water); acoustic to the USV (usv/mavlink/in/operator), whose modem relays it down "
        "and the COMMAND_ACK back up (usv_usbl's relay, usv/mavlink/relayed). The USV's go by radio",
    )
    retry_s: float = Field(30.0, gt=0, description="send again when no COMMAND_ACK has come this long after a send, "
                           "sim s")  # fmt: skip
    max_tries: int = Field(3, ge=1, description="sends of one command before giving it up")
    delivery_timeout_s: float = Field(
        900.0, gt=0, description="an upload the USV's relay stored for the UUV (its MISSION_ACK: stored) is given up "
        "when no verdict (the relay's STATUSTEXT: the UUV took it, refused it, or was silent) has come this long "
        "after, sim s",
    )
    gap_s: float = Field(2.0, ge=0.5, description="the next command goes at least this long after the one before "
                         "was answered or given up, sim s")  # fmt: skip
    confirm_by_status: bool = Field(
        True, description="a UUV command also counts as taken once the UUV's status packet (heard through the USV's "
        "modem, usv/link/rx), made after its first send, shows the mode it asks for",
    )
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY, description="key name in deploy/keys/ or a file")
