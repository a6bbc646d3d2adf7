"""[nodes.mavlink_gateway.config]: UDP endpoints, signing, telemetry throttle."""

from __future__ import annotations

import ipaddress

from pydantic import Field, field_validator, model_validator

from coopnav import mavlink
from coopnav.config import StrictModel


def split_hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{text!r}: expected HOST:PORT")
    return host, int(port)


class GatewayConfig(StrictModel):
    udp_target: str = Field("127.0.0.1:14550", description="where the GCS listens (QGroundControl default)")
    udp_bind: str = Field("127.0.0.1:0", description="local UDP socket (port 0 = any free port)")
    allow_remote: bool = Field(False, description="allow non-loopback addresses (exposes the vehicles)")
    accept_unsigned_udp: bool = Field(True, description="re-sign unsigned frames from the UDP GCS")
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY)
    vehicles: list[str] = Field(default_factory=lambda: ["uuv", "usv"])
    telemetry_max_hz: float = Field(4.0, gt=0, description="per vehicle and message type, wall clock")
    uuv_via_usv: bool = Field(
        False, description="send the GCS's frames for the UUV to the USV (usv/mavlink/in/qgc), whose modem relays "
        "them down the acoustic link, and pass the UUV's answers from usv/mavlink/relayed (a submerged UUV has no "
        "radio); its telemetry still comes from uuv/mavlink/out",
    )
    uuv_modem_udp_target: str = Field(
        "", description="a second UDP link, for the UUV through the USV's modem only: the UUV's answers and acoustic "
        "telemetry (HIGH_LATENCY2) from usv/mavlink/relayed go there, and the ground station's frames for the UUV "
        "from it go to usv/mavlink/in/qgc for the modem; the first link then carries the UUV's radio. Mark it "
        "\"High Latency\" in QGroundControl (its link settings): it stays the UUV's second link while the radio "
        "is heard and becomes the first when the radio falls silent, as an Iridium link does for ArduPilot. "
        "\"\" = none (e.g. 127.0.0.1:14551)",
    )
    uuv_modem_udp_bind: str = Field("127.0.0.1:0", description="the modem link's local UDP socket (0 = any port)")
    uuv_heartbeat_hold_s: float = Field(
        30.0, ge=0, allow_inf_nan=False, description="with uuv_via_usv: the UUV's last HEARTBEAT heard up the modem "
        "is sent to the ground station again every second for up to this long after it came (wall clock; 0: never), "
        "so that a ground station that wants one a second (QGroundControl: a link lost after 3.5 s without) keeps the "
        "UUV between its acoustic heartbeats",
    )

    @field_validator("udp_target", "udp_bind", "uuv_modem_udp_bind")
    @classmethod
    def _hostport(cls, v: str) -> str:
        split_hostport(v)
        return v

    @field_validator("uuv_modem_udp_target")
    @classmethod
    def _optional_hostport(cls, v: str) -> str:
        if v:
            split_hostport(v)
        return v

    @field_validator("vehicles")
    @classmethod
    def _vehicles(cls, v: list[str]) -> list[str]:
        bad = [x for x in v if x not in mavlink.VEHICLE_SYSIDS]
        if bad:
            raise ValueError(f"unknown vehicles {bad}; known: {sorted(mavlink.VEHICLE_SYSIDS)}")
        return v

    @model_validator(mode="after")
    def _modem_link(self):
        if self.uuv_modem_udp_target and self.uuv_via_usv:
            raise ValueError("uuv_modem_udp_target and uuv_via_usv: choose one (the modem link carries the UUV's "
                             "frames through the USV beside its radio; uuv_via_usv sends all of them through the USV)")
        if self.uuv_modem_udp_target and "uuv" not in self.vehicles:
            raise ValueError("uuv_modem_udp_target needs \"uuv\" in vehicles")
        return self

    @property
    def modem_link(self) -> bool:
        return bool(self.uuv_modem_udp_target)

    @model_validator(mode="after")
    def _loopback(self):
        if not self.allow_remote:
            names = ("udp_target", "udp_bind") + (("uuv_modem_udp_target", "uuv_modem_udp_bind") if self.modem_link
                                                  else ())  # fmt: skip
            for name in names:
                host = split_hostport(getattr(self, name))[0]
                if host != "localhost" and not ipaddress.ip_address(host).is_loopback:
                    raise ValueError(f"{name} {host} is not loopback; set allow_remote = true to expose the vehicles")
        return self
