"""[nodes.gcs_operator.config]: the operator's script of commands, the path they take, retries."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from coopnav import mavlink
from coopnav.config import StrictModel

CommandName = Literal["return", "abort", "pause", "continue"]


class ScriptedCommand(StrictModel):
    at_s: float = Field(ge=0, description="sim time the operator sends it, s")
    command: CommandName = Field(description="return (NAV_RETURN_TO_LAUNCH), abort (DO_FLIGHTTERMINATION), pause / "
                                 "continue (DO_PAUSE_CONTINUE 0 / 1)")  # fmt: skip


class OperatorConfig(StrictModel):
    commands: list[ScriptedCommand] = Field(default_factory=list, description="sent one after another, in at_s order")
    path: Literal["radio", "acoustic"] = Field(
        "acoustic", description="radio: straight to the UUV (uuv/mavlink/in/operator, an idealised link that reaches "
        "it under water); acoustic: to the USV (usv/mavlink/in/operator), whose modem relays it down and the "
        "COMMAND_ACK back up (usv_usbl's relay, usv/mavlink/relayed)",
    )
    retry_s: float = Field(30.0, gt=0, description="send again when no COMMAND_ACK has come this long after a send, "
                           "sim s")  # fmt: skip
    max_tries: int = Field(3, ge=1, description="sends of one command before giving it up")
    gap_s: float = Field(2.0, ge=0.5, description="the next command goes at least this long after the one before "
                         "was answered or given up, sim s")  # fmt: skip
    signing_key: mavlink.SigningKeyName = Field(mavlink.DEFAULT_KEY, description="key name in deploy/keys/ or a file")
