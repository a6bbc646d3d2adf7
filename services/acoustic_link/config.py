"""`[nodes.acoustic_link.config]`: a link profile plus any parameter overridden.

    profile      "" = scenario.link_profile ("ideal" | "typical" | "harsh")
    fake_script  non-empty = run the scripted FakeLink (fake.py) instead of the model
    <any LinkParams field>  overrides the profile's value

The validated config holds the full effective parameter set (recorded as
sys/config/acoustic_link), so a run documents exactly the link it had.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationInfo, field_validator, model_validator

from services.acoustic_link.fake import parse_script
from services.acoustic_link.params import LinkParams, link_profile


class AcousticLinkConfig(LinkParams):
    profile: str = ""
    fake_script: list[str] = []

    @model_validator(mode="before")
    @classmethod
    def _fill_from_profile(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, dict):
            return data
        name = data.get("profile") or ""
        if not name:
            scenario = (info.context or {}).get("scenario")
            name = getattr(scenario, "link_profile", "") or "ideal"
        merged = link_profile(name).model_dump()  # raises ValueError on an unknown profile
        merged.update(data)
        merged["profile"] = name
        return merged

    @field_validator("fake_script")
    @classmethod
    def _script_parses(cls, v: list[str]) -> list[str]:
        parse_script(v)
        return v

    def params(self) -> LinkParams:
        return LinkParams.model_validate(self.model_dump(exclude={"profile", "fake_script"}))
