"""`coopnav mission param`, `reports` and `mode`: a vehicle's settings and mode over MAVLink (registered by
cli_mission.py)."""

from __future__ import annotations

from typing import Annotated

import typer

from coopnav import mavlink
from coopnav.cli_fail import fail
from coopnav.cli_gcs import DEFAULT_KEY, Key, Router, Timeout, Vehicle, Via, gcs_call


def param(
    name: Annotated[str | None, typer.Argument(help="a parameter's name (none: list them all)")] = None,
    value: Annotated[float | None, typer.Argument(help="set it to this")] = None,
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
    via: Via = "radio",
) -> None:  # fmt: skip
    """The vehicle's MAVLink parameters (what QGroundControl's parameter editor shows): all, one, or one set."""
    from coopnav import gcs_params

    if name is None:
        values = gcs_call(router, vehicle, key, lambda g: gcs_params.read_all(g, timeout), via)
        width = max((len(n) for n in values), default=0)
        typer.echo("\n".join(f"{n:<{width}}  {v:.7g}" for n, v in values.items()))
    elif value is None:
        typer.echo(f"{name} {gcs_call(router, vehicle, key, lambda g: gcs_params.read(g, name, timeout), via):.7g}")
    else:
        old = gcs_call(router, vehicle, key, lambda g: gcs_params.read(g, name, timeout), via)
        new = gcs_call(router, vehicle, key, lambda g: gcs_params.set_value(g, name, value, timeout), via)
        typer.echo(f"{vehicle}: {name} {new:.7g} (was {old:.7g})")


def reports(
    state: Annotated[str, typer.Argument(help="off: the submerged UUV stops its periodic reports up the modem; on: "
                                         "it sends them again")],  # fmt: skip
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0, via: Via = "usv",
) -> None:  # fmt: skip
    """The UUV's HIGH_LATENCY2 reports up the USV's modem off or on (MAV_CMD_CONTROL_HIGH_LATENCY 0 / 1), e.g. to
    leave a slow link's air time to an upload; answers to commands and requests go up either way."""
    if state not in ("on", "off"):
        fail(f"reports {state!r}: expected on or off")
    gcs_call(router, "uuv", key, lambda g: g.command_ok(
        mavlink.mavlink2.MAV_CMD_CONTROL_HIGH_LATENCY, float(state == "on"), what=f"reports {state}",
        timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"uuv: reports up the modem {state}")


def mode(
    name: Annotated[str, typer.Argument(help="mission, hold, return or abort")],
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0, via: Via = "radio",
) -> None:  # fmt: skip
    """The UUV's mode by name (MAV_CMD_DO_SET_MODE, as QGroundControl's mode menu sends it): hold pauses the
    mission, mission goes on from a hold (or starts it), return goes home, abort surfaces and holds."""
    from services.uuv_autopilot.modes import MODES

    selectable = {mavlink.CUSTOM_MODES["uuv"][m.custom_mode]: m for m in MODES if m.selectable}  # the mode's own name
    if name not in selectable:
        fail(f"mode {name!r}: expected one of {', '.join(selectable)}")
    custom = float(mavlink.mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    gcs_call(router, "uuv", key, lambda g: g.command_ok(mavlink.mavlink2.MAV_CMD_DO_SET_MODE, custom,
                                                        float(selectable[name].custom_mode), what=f"mode {name}",
                                                        timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"uuv: {selectable[name].name}")
