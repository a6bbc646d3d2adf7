"""`coopnav mission ...`: plan surveys (cli_mission_plan.py), act as a signed ground station over the bus.

    coopnav mission plan --scenario paper-high --out survey.waypoints
    coopnav mission upload survey.waypoints --vehicle uuv
    coopnav mission start --vehicle uuv        # arm + MISSION_START
    coopnav mission abort --vehicle uuv        # surface and hold
    coopnav mission status --vehicle uuv
    coopnav mission keygen --name fleet1
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from coopnav import mavlink
from coopnav import mission as M
from coopnav.cli_fail import fail
from coopnav.cli_gcs import DEFAULT_KEY, DeliveryTimeout, Key, Router, Timeout, Vehicle, Via, gcs_call
from coopnav.cli_mission_plan import plan
from coopnav.cli_mission_vehicle import mode, param, reports
from coopnav.config import ConfigError, load_scenario
from coopnav.geoframe import geo_frame

# Coordinates south or west of the origin ("-30", "120,-40") are not options: click leaves what it does not know
# as an option to the arguments, which then parse or refuse it as a number (a misspelt option among them too).
NEGATIVE_NUMBERS = {"ignore_unknown_options": True}
app = typer.Typer(help="Missions and ground-station commands (MAVLink, signed).", no_args_is_help=True)
app.command()(plan)  # registered before the ground-station commands: `coopnav mission --help` lists it first

MISSION_STATES = {0: "unknown", 1: "no mission", 2: "not started", 3: "active", 4: "paused", 5: "complete"}


def _scenario_geo(scenario: str):
    """The map frame of a scenario named on the command line; one error line (exit 2) if it cannot be loaded."""
    try:
        return geo_frame(load_scenario(scenario).scenario)
    except (ConfigError, ValueError) as e:
        fail(str(e).splitlines()[0])


def _scenario_geodetic(scenario: str, north: float, east: float) -> tuple[float, float]:
    """(latitude, longitude) of a map point of a scenario named on the command line; one error line if none."""
    try:
        return _scenario_geo(scenario).to_geodetic(north, east)
    except ValueError as e:
        fail(str(e).splitlines()[0])


@app.command()
def upload(
    file: Annotated[Path, typer.Argument(help="QGC WPL 110 mission file")],
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
    via: Via = "radio", delivery_timeout: DeliveryTimeout = 300.0,
) -> None:  # fmt: skip
    """Upload a mission file (MISSION_COUNT / REQUEST_INT / ITEM_INT / ACK). With --via usv the USV takes it at
    once and hands it on to the submerged UUV through its modem; this waits for the UUV's verdict."""
    try:
        items = M.read_wpl(file)
    except M.MissionFileError as e:
        fail(str(e))
    word = gcs_call(router, vehicle, key, lambda g: _upload(g, items, timeout, via, delivery_timeout), via)
    typer.echo(f"{vehicle}: mission of {len(items)} items " + (f"stored at the USV; {word}" if via == "usv" else
                                                               "accepted"))  # fmt: skip


def _upload(g, items, timeout: float, via: str, delivery_timeout: float, mission_type: int = M.MISSION_TYPE) -> str:
    """The upload; through the USV, the UUV's verdict on it (or why none is awaited)."""
    g.upload(items, timeout_s=timeout, mission_type=mission_type)
    if via != "usv":
        return ""
    return g.await_delivery(delivery_timeout) if delivery_timeout > 0 else "not waiting for the UUV's verdict"


@app.command()
def start(
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
    first: Annotated[int, typer.Option("--first", help="first mission item")] = 0, via: Via = "radio",
) -> None:  # fmt: skip
    """Arm the vehicle and start its mission."""

    def go(g):
        g.command_ok(mavlink.mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, what="arm", timeout_s=timeout)
        g.command_ok(mavlink.mavlink2.MAV_CMD_MISSION_START, float(first), 0.0, what="start", timeout_s=timeout)

    gcs_call(router, vehicle, key, go, via)
    typer.echo(f"{vehicle}: armed, mission started")


@app.command()
def abort(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
          via: Via = "radio") -> None:  # fmt: skip
    """Abort: the UUV surfaces and holds position (MAV_CMD_DO_FLIGHTTERMINATION)."""
    gcs_call(router, vehicle, key, lambda g: g.command_ok(
        mavlink.mavlink2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, what="abort", timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"{vehicle}: aborted (surface and hold)")


@app.command(name="return")
def return_home(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
                via: Via = "radio") -> None:  # fmt: skip
    """Return to launch: the UUV goes home (HOME_POSITION) and surfaces there (MAV_CMD_NAV_RETURN_TO_LAUNCH)."""
    gcs_call(router, vehicle, key, lambda g: g.command_ok(
        mavlink.mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, what="return to launch", timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"{vehicle}: returning home")


@app.command(context_settings=NEGATIVE_NUMBERS)
def home(
    north: Annotated[float | None, typer.Argument(help="map north of home, m")] = None,
    east: Annotated[float | None, typer.Argument(help="map east of home, m")] = None,
    here: Annotated[bool, typer.Option("--here", help="home where the UUV is now")] = False,
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario whose map frame NORTH EAST are in")]
    = "paper-high",
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """Move the UUV's home (where it returns to) to NORTH EAST (map, m) or --here (MAV_CMD_DO_SET_HOME)."""
    if [v is not None for v in (north, east)] != [not here] * 2:
        fail("give NORTH and EAST (map, m), or --here")
    lat = lon = None
    if not here:
        lat, lon = _scenario_geodetic(scenario, north, east)
    got = gcs_call(router, "uuv", key, lambda g: g.set_home(lat, lon, timeout_s=timeout))
    typer.echo(f"uuv: home at north {got.x:.2f} m, east {got.y:.2f} m ({got.latitude / 1e7:.7f}, "
               f"{got.longitude / 1e7:.7f})")


@app.command(context_settings=NEGATIVE_NUMBERS)
def rally(
    points: Annotated[list[str] | None, typer.Argument(help="rally points NORTH,EAST (map, m)")] = None,
    clear: Annotated[bool, typer.Option("--clear", help="no rally points: a return goes home")] = False,
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario whose map frame the points are in")]
    = "paper-high",
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
    via: Via = "radio", delivery_timeout: DeliveryTimeout = 300.0,
) -> None:  # fmt: skip
    """The UUV's rally points: a return goes to the nearest of home and these (MAV_MISSION_TYPE_RALLY)."""
    if bool(points) == clear:
        fail("give rally points NORTH,EAST ..., or --clear")
    ne = []
    for p in points or []:
        try:
            north, east = (float(v) for v in p.split(","))
        except ValueError:
            fail(f"rally point {p!r}: expected NORTH,EAST in metres")
        ne.append((north, east))
    geo = _scenario_geo(scenario)
    items = M.renumber([M.rally_point(0, *geo.to_geodetic(n, e)) for n, e in ne])
    word = gcs_call(router, "uuv", key, lambda g: _upload(g, items, timeout, via, delivery_timeout, M.RALLY_TYPE),
                     via)  # fmt: skip
    typer.echo(f"uuv: {len(items)} rally points" + "".join(f"; {k}: north {n:g} m, east {e:g} m" for k, (n, e) in
                                                          enumerate(ne)) + (f" (stored at the USV; {word})" if word
                                                                            else ""))  # fmt: skip


@app.command()
def disarm(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
           via: Via = "radio") -> None:  # fmt: skip
    """Disarm (thrusters off)."""
    gcs_call(router, vehicle, key, lambda g: g.command_ok(
        mavlink.mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, what="disarm", timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"{vehicle}: disarmed")


@app.command(context_settings=NEGATIVE_NUMBERS)
def station(
    north: Annotated[float | None, typer.Argument(help="map north of the station, m")] = None,
    east: Annotated[float | None, typer.Argument(help="map east of the station, m")] = None,
    follow: Annotated[bool, typer.Option("--follow", help="no station: follow the UUV")] = False,
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario whose map frame NORTH EAST are in")]
    = "paper-high",
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """The USV keeps station at NORTH EAST (map, m) while the UUV is within its station_range_m, or --follow."""
    given = [v is not None for v in (north, east)]
    if given != [not follow] * 2:
        fail("give NORTH and EAST (map, m), or --follow")
    if follow:
        gcs_call(router, "usv", key, lambda g: g.command_ok(
            mavlink.mavlink2.MAV_CMD_DO_FOLLOW, what="follow", timeout_s=timeout))  # fmt: skip
        typer.echo("usv: following the UUV")
        return
    lat, lon = _scenario_geodetic(scenario, north, east)
    gcs_call(router, "usv", key, lambda g: g.reposition(lat, lon, timeout_s=timeout))
    typer.echo(f"usv: keeping station at north {north:g} m, east {east:g} m ({lat:.7f}, {lon:.7f}) while the UUV "
               "is within its station_range_m")


@app.command()
def status(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
           via: Via = "radio") -> None:  # fmt: skip
    """Mode, arming and mission progress (answers even before the simulation clock runs). With --via usv: the
    submerged UUV's HIGH_LATENCY2 through the USV's modem (its next report, or the answer to asking for one)."""
    if via == "usv":
        s = gcs_call(router, vehicle, key, lambda g: g.report(timeout_s=timeout), via)
        typer.echo(_report_line(vehicle, s))
        return
    s = gcs_call(router, vehicle, key, lambda g: g.status(timeout_s=timeout), via)
    line = (f"{_vehicle_state(vehicle, s)}, mission {MISSION_STATES.get(s['mission_state'], '?')} item "
            f"{s['mission_current']}/{s['mission_total']}")  # fmt: skip
    if "lat" in s:
        line += f", at {s['lat']:.6f} {s['lon']:.6f} depth {s['depth_m']:.1f} m"
    typer.echo(line)


def _vehicle_state(vehicle: str, s: dict) -> str:
    """"uuv (sysid 1): mission, armed" of a status() or report() dict."""
    modes, mode = mavlink.CUSTOM_MODES[vehicle], s["custom_mode"]
    name = modes[mode] if mode < len(modes) else str(mode)
    return f"{vehicle} (sysid {s['sysid']}): {name}, {'armed' if s['armed'] else 'disarmed'}"


def _report_line(vehicle: str, s: dict) -> str:
    line = (f"{_vehicle_state(vehicle, s)}, item {s['mission_current']}, at {s['lat']:.6f} {s['lon']:.6f} "
            f"depth {s['depth_m']:.0f} m")  # fmt: skip
    if s["battery_pct"] is not None:
        line += f", battery {s['battery_pct']} %"
    if s["failures"]:
        line += f", failing: {', '.join(s['failures'])}"
    return line + f" (its estimate of {s['estimate_s']:.1f} s sim time, HIGH_LATENCY2 through the USV)"


@app.command()
def download(
    out: Annotated[Path, typer.Argument(help="QGC WPL 110 file to write")],
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """Read the vehicle's active mission back into a file."""
    items = gcs_call(router, vehicle, key, lambda g: g.download(timeout_s=timeout))
    M.write_wpl(out, items)
    typer.echo(f"{vehicle}: {len(items)} items -> {out}")


app.command(context_settings=NEGATIVE_NUMBERS)(param)
app.command()(reports)
app.command()(mode)


@app.command()
def keygen(
    name: Annotated[str, typer.Option("--name", help="key name: writes deploy/keys/NAME.key")] = DEFAULT_KEY,
    out: Annotated[Path | None, typer.Option("--out", help="key file path instead of deploy/keys/NAME.key")] = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing key")] = False,
) -> None:
    """Generate a 32-byte MAVLink signing key (file mode 0600). Keys in deploy/ are for the simulator."""
    path = out or mavlink.key_path(name)
    try:
        mavlink.write_key(path, overwrite=force)
    except mavlink.SigningKeyError as e:
        fail(str(e))
    typer.echo(f"wrote {path}; give the same key to the vehicles (signing_key) and the ground station (--key)")


def main() -> None:  # `python -m coopnav.cli_mission` until the lead wires `coopnav mission`
    app()


if __name__ == "__main__":
    main()
