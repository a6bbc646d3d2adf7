"""What the ground-station commands of `coopnav mission` share: their options and the call through a GcsClient
that turns every failure into one line (cli_fail)."""

from __future__ import annotations

from typing import Annotated

import typer

from coopnav import bus, mavlink
from coopnav.cli_fail import fail

Vehicle = Annotated[str, typer.Option("--vehicle", "-v", help="uuv or usv")]
Router = Annotated[str | None, typer.Option("--router", help="Zenoh router endpoint (default $COOPNAV_ROUTER)")]
Key = Annotated[str, typer.Option("--key", help="signing key name (deploy/keys/NAME.key) or file")]
Timeout = Annotated[float, typer.Option("--timeout", help="wall-clock seconds to wait for the vehicle")]
Via = Annotated[str, typer.Option("--via", help="radio: straight to the vehicle; usv: to the submerged UUV through "
                                  "the USV's acoustic modem (answers take seconds of sim time)")]  # fmt: skip
DeliveryTimeout = Annotated[float, typer.Option("--delivery-timeout", help="with --via usv: wall-clock seconds to "
                                               "wait for the UUV's verdict on the upload the USV stored (0: none)")]
DEFAULT_KEY = mavlink.DEFAULT_KEY


def gcs_call(router: str | None, vehicle: str, key: str, fn, via: str = "radio"):
    import zenoh

    from coopnav.gcs import GcsClient, GcsError

    if via not in ("radio", "usv"):
        fail(f"--via {via!r}: expected radio or usv")
    try:
        with bus.open_session(router) as session, GcsClient(session, vehicle, key, via_usv=via == "usv") as gcs:
            return fn(gcs)
    except mavlink.SigningKeyError as e:
        fail(str(e))
    except GcsError as e:
        fail(str(e), 1)
    except zenoh.ZError as e:
        fail(f"cannot reach the Zenoh router {router or bus.router_endpoint()}: {str(e).splitlines()[0]}", 1)
