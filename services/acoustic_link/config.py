"""`[nodes.acoustic_link.config]`: a link profile plus any parameter overridden.

    profile      "" = scenario.link_profile ("ideal" | "typical" | "harsh")
    fake_script  non-empty = run the scripted FakeLink (fake.py) instead of the model
    <any LinkParams field>  overrides the profile's value

The validated config holds the full effective parameter set (recorded as
sys/config/acoustic_link), so a run documents exactly the link it had.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, ValidationInfo, field_validator, model_validator

from coopnav.vehicles import UsvGeometry, UuvGeometry
from services.acoustic_link.fake import parse_script
from services.acoustic_link.params import LinkParams, link_profile


class AcousticLinkConfig(LinkParams):
    profile: str = ""
    fake_script: list[str] = []
    # The modems' transducers (arrival times are physical between them): the UUV's USBL transponder
    # doubles as its modem, the USV's USBL transceiver as its modem.
    uuv_geometry: UuvGeometry = Field(default_factory=UuvGeometry)
    usv_geometry: UsvGeometry = Field(default_factory=UsvGeometry)
    viz_hold_s: float = Field(2.0, ge=0, description="each transmission's line on link/viz (Foxglove's 3D panel) stays "
                              "this long after its arrival, s of sim time")

    @model_validator(mode="before")
    @classmethod
    def _fill_from_profile(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict):
            return data
        scenario = (info.context or {}).get("scenario")
        name = data.get("profile") or getattr(scenario, "link_profile", "") or "ideal"
        merged = link_profile(name).model_dump()  # raises ValueError on an unknown profile
        water = getattr(scenario, "sound_speed_profile", None)
        if water is not None:
            merged["sound_speed_profile"] = water  # the scenario's water, unless this node's config names one
        merged.update(data)
        merged["profile"] = name
        return merged

    @field_validator("fake_script")
    @classmethod
    def _script_parses(cls, v: list[str]) -> list[str]:
        parse_script(v)
        return v

    def params(self) -> LinkParams:
        return LinkParams.model_validate(
            self.model_dump(exclude={"profile", "fake_script", "uuv_geometry", "usv_geometry", "viz_hold_s"}))

    def transducers_m(self) -> dict[str, tuple[float, float, float]]:
        """Each vehicle's modem transducer in its body frame, m."""
        return {"uuv": self.uuv_geometry.usbl_transponder.position_m, "usv": self.usv_geometry.usbl_transceiver.position_m}
