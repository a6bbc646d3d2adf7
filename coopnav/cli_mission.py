"""`coopnav mission ...`: plan lawn-mower surveys, act as a signed ground station over the bus.

    coopnav mission plan --scenario paper-high --out survey.waypoints
    coopnav mission upload survey.waypoints --vehicle uuv
    coopnav mission start --vehicle uuv        # arm + MISSION_START
    coopnav mission abort --vehicle uuv        # surface and hold
    coopnav mission status --vehicle uuv
    coopnav mission keygen --name fleet1
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from coopnav import bus, mavlink
from coopnav import mission as M
from coopnav.config import ConfigError, load_scenario
from coopnav.geoframe import geo_frame

# Coordinates south or west of the origin ("-30", "120,-40") are not options: click leaves what it does not know
# as an option to the arguments, which then parse or refuse it as a number (a misspelt option among them too).
NEGATIVE_NUMBERS = {"ignore_unknown_options": True}
app = typer.Typer(help="Missions and ground-station commands (MAVLink, signed).", no_args_is_help=True)

Vehicle = Annotated[str, typer.Option("--vehicle", "-v", help="uuv or usv")]
Router = Annotated[str | None, typer.Option("--router", help="Zenoh router endpoint (default $COOPNAV_ROUTER)")]
Key = Annotated[str, typer.Option("--key", help="signing key name (deploy/keys/NAME.key) or file")]
Timeout = Annotated[float, typer.Option("--timeout", help="wall-clock seconds to wait for the vehicle")]
Via = Annotated[str, typer.Option("--via", help="radio: straight to the vehicle; usv: to the submerged UUV through "
                                  "the USV's acoustic modem (answers take seconds of sim time)")]  # fmt: skip
DEFAULT_KEY = mavlink.DEFAULT_KEY
MISSION_STATES = {0: "unknown", 1: "no mission", 2: "not started", 3: "active", 4: "paused", 5: "complete"}


def _fail(text: str, code: int = 2) -> None:
    """One line on stderr; exit 2 for bad input (file, scenario, key), 1 when the vehicle or bus fails."""
    typer.echo(f"error: {text}", err=True)
    raise typer.Exit(code)


def _gcs_call(router: str | None, vehicle: str, key: str, fn, via: str = "radio"):
    import zenoh

    from coopnav.gcs import GcsClient, GcsError

    if via not in ("radio", "usv"):
        _fail(f"--via {via!r}: expected radio or usv")
    try:
        with bus.open_session(router) as session, GcsClient(session, vehicle, key, via_usv=via == "usv") as gcs:
            return fn(gcs)
    except mavlink.SigningKeyError as e:
        _fail(str(e))
    except GcsError as e:
        _fail(str(e), 1)
    except zenoh.ZError as e:
        _fail(f"cannot reach the Zenoh router {router or bus.router_endpoint()}: {str(e).splitlines()[0]}", 1)


def _scenario_geo(scenario: str):
    """The map frame of a scenario named on the command line; one error line (exit 2) if it cannot be loaded."""
    try:
        return geo_frame(load_scenario(scenario).scenario)
    except (ConfigError, ValueError) as e:
        _fail(str(e).splitlines()[0])


def _scenario_geodetic(scenario: str, north: float, east: float) -> tuple[float, float]:
    """(latitude, longitude) of a map point of a scenario named on the command line; one error line if none."""
    try:
        return _scenario_geo(scenario).to_geodetic(north, east)
    except ValueError as e:
        _fail(str(e).splitlines()[0])


@app.command()
def plan(
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario whose mission to plan")] = "paper-high",
    out: Annotated[Path, typer.Option("--out", "-o", help="QGC WPL 110 file to write")] = Path("mission.waypoints"),
    coverage: Annotated[bool, typer.Option("--coverage", help="also predict the plan's multibeam coverage over the "
                                           "scenario's seafloor (each pair of lines' narrowest overlap)")] = False,
    min_overlap: Annotated[float | None, typer.Option(
        "--min-overlap", help="raise the planned overlap until every pair of adjacent lines overlaps by at least "
        "this many metres over the scenario's seafloor (predicted, as --coverage)", min=0.0)] = None,
    line_overlap: Annotated[float | None, typer.Option(
        "--line-overlap", help="place the lines one by one over the scenario's seafloor, each as far from the last "
        "as keeps this many metres of overlap with it all along (predicted, as --coverage; prints lines_across_m)",
        min=0.0)] = None,
    station: Annotated[bool, typer.Option("--station", help="also find where the USV can keep station for the whole "
                                          "survey (usv_follower.station_m) and whether its USBL reaches the UUV "
                                          "from there all along, over the scenario's seafloor")] = False,
    energy: Annotated[bool, typer.Option("--energy", help="also predict the survey's energy for the UUV (the "
                                         "simulator's model: steady cruise and the dive) against its battery")] = False,
) -> None:
    """Plan the scenario's lawn-mower survey and write it as a QGroundControl mission file."""
    from coopnav.survey import MissionSpec, plan_lawnmower

    try:
        sc = load_scenario(scenario)
        spec = MissionSpec.model_validate(sc.scenario.mission)
    except ConfigError as e:
        _fail(str(e))
    except ValueError as e:
        _fail(f"{scenario}: scenario.mission: {e}".splitlines()[0])
    if spec.file:
        _fail(f"{scenario}: scenario.mission uses the file {spec.file}; nothing to plan")
    if min_overlap is not None and line_overlap is not None:
        _fail("--min-overlap and --line-overlap are two ways to choose the lines: give one")
    predict = coverage or min_overlap is not None or line_overlap is not None
    seafloor = _seafloor(sc) if predict or station or energy else None  # (sim config, terrain): built once
    if min_overlap is not None:
        spec = _overlap_for_seafloor(sc, spec, min_overlap, seafloor)
    if line_overlap is not None:
        spec = _lines_for_seafloor(spec, line_overlap, seafloor)
    p = plan_lawnmower(spec, geo_frame(sc.scenario))
    M.write_wpl(out, p.items)
    vertical = f"altitude {spec.altitude_m:g} m" if spec.altitude_m is not None else f"depth {spec.depth_m:g} m"
    if spec.lines_across_m:
        spacing = f"lines placed one by one ({p.spacing_m:.1f} m apart on average), usable swath {p.usable_swath_m:.1f} m"
    else:
        spacing = (f"line spacing {p.spacing_m:.1f} m, usable swath {p.usable_swath_m:.1f} m (full {p.full_swath_m:.1f} m, "
                   f"overlap {spec.overlap:.0%} usable / {p.full_swath_overlap:.0%} full)")
    typer.echo(f"{p.legs} legs, {spacing}, {vertical}, speed {spec.speed_mps:g} m/s")
    typer.echo(f"survey {p.survey_length_m:.0f} m, total {p.total_length_m:.0f} m with transit; {len(p.items)} items -> {out}")
    for note in p.notes:
        typer.echo(f"note: {note}")
    if predict:
        _predict_coverage(sc, spec, seafloor)
    if station:
        _print_station(sc, spec, p, seafloor)
    if energy:
        _print_energy(spec, p, seafloor)


def _uuv_depth_along(spec, terrain):
    """The UUV's planned depth at a map point: the mission's depth, or the seafloor's less its altitude."""
    return lambda north, east: spec.depth_m if spec.depth_m is not None else terrain.depth_at_point(
        north, east) - spec.altitude_m  # fmt: skip


def _print_energy(spec, plan, seafloor) -> None:
    """The survey's energy for the UUV by the simulator's model (services/sim/energy.py), against its battery."""
    from services.sim.energy import uuv_mission_energy

    cfg, terrain = seafloor
    first = plan.waypoints_ned[0]
    e = uuv_mission_energy(cfg, spec.speed_mps, plan.total_length_m, _uuv_depth_along(spec, terrain)(*first))
    typer.echo(f"UUV energy: ~{e['energy_wh']:.0f} Wh of its {cfg.uuv.power.battery_wh:g} Wh battery "
               f"({e['battery_pct']:.1f} %) over {e['duration_s'] / 60:.0f} min: cruise {e['cruise_propulsion_w']:.0f} W "
               f"of propulsion + {e['hotel_w']:g} W hotel, the dive {e['dive_s'] / 60:.1f} min at "
               f"{e['descent_mps']:.2f} m/s (steady cruise and the dive only: turns, speed and depth control add)")


def _print_station(sc, spec, plan, seafloor) -> None:
    """usv_follower.station_m for the survey, and the slant ranges it leaves the USBL (coopnav/usv_station.py)."""
    from coopnav.profiles import profile
    from coopnav.usv_station import survey_station

    _, terrain = seafloor
    max_range = profile(sc.scenario.sensor_profile).usbl.max_range_m

    st = survey_station(plan.waypoints_ned, _uuv_depth_along(spec, terrain), max_range)
    where = (f"station north {st.north_m:.1f} m, east {st.east_m:.1f} m: every survey line within {st.radius_m:.0f} m "
             f"of it, the UUV at most {st.deepest_m:.0f} m down, slant range at most {st.max_slant_m:.0f} m")
    if not st.reaches:
        typer.echo(f"USV {where}: beyond the USBL's {max_range:.0f} m, no one station reaches the whole survey "
                   "(follow it, or split the survey)")
        return
    typer.echo(f"USV {where} of the USBL's {max_range:.0f} m: --set 'usv_follower.station_m=[{st.north_m:.1f},"
               f"{st.east_m:.1f}]' --set usv_follower.station_range_m={st.station_range_m:g}")


def _seafloor(sc):
    """The simulator's config and the scenario's seafloor as the simulator builds it."""
    from coopnav.config import build_config
    from coopnav.launch import service_spec
    from services.sim.bathymetry import TerrainError
    from services.sim.terrain import build_terrain

    try:
        cfg = build_config(service_spec("sim").config, sc, "sim")
        return cfg, build_terrain(cfg.terrain, sc.scenario.seed)
    except (ConfigError, TerrainError) as e:
        _fail(str(e))


def _survey(sc, spec):
    from coopnav.analysis.path_following import planned_survey

    meta = sc.scenario.model_dump(mode="json")
    return planned_survey({"scenario": meta | {"mission": spec.model_dump(mode="json")}})


def _overlap_for_seafloor(sc, spec, min_overlap_m: float, seafloor):
    """spec with the least overlap at which every pair of lines keeps min_overlap_m over the seafloor."""
    from coopnav.analysis.coverage_predict import narrowest_overlap, overlap_for
    from coopnav.analysis.prediction_cache import cached

    cfg, terrain = seafloor
    s = cfg.sensors
    widest = 2.0 * s.mbes_max_range_m * math.sin(s.mbes_half_fov_rad)  # a fan's footprint on any seafloor
    if min_overlap_m >= widest:  # two swaths overlap by less than either is wide: no plan could, no need to fly one
        _fail(f"--min-overlap {min_overlap_m:g}: no two swaths can overlap by that much (a swath is at most "
              f"{widest:.0f} m wide: ±{math.degrees(s.mbes_half_fov_rad):.0f}° out to {s.mbes_max_range_m:g} m)")

    def narrowest_at(overlap: float) -> float:
        trial = spec.model_copy(update={"overlap": overlap})
        return cached(narrowest_overlap, _survey(sc, trial), terrain, trial.altitude_m, trial.depth_m, s.mbes_beams,
                      s.mbes_half_fov_rad, s.mbes_max_range_m, s.dvl_beam_angle_rad)

    found = overlap_for(min_overlap_m, narrowest_at, spec.overlap)
    if found is None:
        _fail(f"--min-overlap {min_overlap_m:g}: even at 90 % planned overlap some pair of lines overlaps by less")
    overlap, narrowest = found
    typer.echo(f"overlap {overlap:.3f} (was {spec.overlap:g}; set [scenario.mission] overlap = {overlap:.3f}): the "
               f"narrowest overlap of adjacent lines over this seafloor {narrowest:.1f} m >= {min_overlap_m:g} m")
    return spec.model_copy(update={"overlap": overlap})


def _lines_for_seafloor(spec, min_overlap_m: float, seafloor):
    """spec with its lines placed one by one, each keeping min_overlap_m with the last over the seafloor."""
    from coopnav.analysis.line_spacing import Fan, LineSpacingError, place_lines

    cfg, terrain = seafloor
    s = cfg.sensors
    fan = Fan.of(spec, s.mbes_beams, s.mbes_half_fov_rad, s.mbes_max_range_m, s.dvl_beam_angle_rad)
    try:
        lines = place_lines(spec, terrain, fan, min_overlap_m)
    except LineSpacingError as e:
        _fail(f"--line-overlap {min_overlap_m:g}: {e}")
    spacings = ", ".join(f"{b - a:.1f}" for a, b in zip(lines, lines[1:], strict=False))
    typer.echo(f"{len(lines)} lines keeping >= {min_overlap_m:g} m of overlap over this seafloor, spaced {spacings or '-'} m; "
               f"set [scenario.mission] lines_across_m = [{', '.join(f'{c:g}' for c in lines)}]")
    return spec.model_copy(update={"lines_across_m": lines})


def _predict_coverage(sc, spec, seafloor) -> None:
    """The plan flown exactly over the scenario's seafloor, as the simulator builds it (coverage_predict.py)."""
    from coopnav.analysis.coverage_predict import predicted_coverage
    from coopnav.analysis.prediction_cache import cached

    cfg, terrain = seafloor
    survey = _survey(sc, spec)
    s = cfg.sensors
    f = cached(predicted_coverage, survey, terrain, spec.altitude_m, spec.depth_m, s.mbes_beams, s.mbes_half_fov_rad,
               s.mbes_max_range_m, s.dvl_beam_angle_rad) if survey else {}
    if not f:
        _fail("coverage: the survey lies off the scenario's seafloor grid")
    typer.echo(f"predicted over the seafloor ({terrain.source}; a level vehicle on its lines): "
               f"{f['coverage_pct']:.2f} % of {f['planned_area_m2']:.0f} m² covered, {f['overlap_pct']:.1f} % from two "
               f"or more lines, unsounded {f['hole_area_m2']:.0f} m² (largest gap {f['largest_hole_m2']:.0f} m²)")
    for pair in f.get("line_pairs", []):
        a, b = pair["across_m"]
        n, e = pair["at_m"]
        typer.echo(f"  lines {a:6.1f} / {b:6.1f} m across: overlap {pair['min_overlap_m']:5.1f} m at its narrowest "
                   f"(north {n:.0f}, east {e:.0f}), {pair['mean_overlap_m']:.1f} m on average, "
                   f"{pair['flat_overlap_m']:.1f} m planned")


@app.command()
def upload(
    file: Annotated[Path, typer.Argument(help="QGC WPL 110 mission file")],
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """Upload a mission file (MISSION_COUNT / REQUEST_INT / ITEM_INT / ACK)."""
    try:
        items = M.read_wpl(file)
    except M.MissionFileError as e:
        _fail(str(e))
    _gcs_call(router, vehicle, key, lambda g: g.upload(items, timeout_s=timeout))
    typer.echo(f"{vehicle}: mission of {len(items)} items accepted")


@app.command()
def start(
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
    first: Annotated[int, typer.Option("--first", help="first mission item")] = 0,
) -> None:  # fmt: skip
    """Arm the vehicle and start its mission."""

    def go(g):
        g.command_ok(mavlink.mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, what="arm", timeout_s=timeout)
        g.command_ok(mavlink.mavlink2.MAV_CMD_MISSION_START, float(first), 0.0, what="start", timeout_s=timeout)

    _gcs_call(router, vehicle, key, go)
    typer.echo(f"{vehicle}: armed, mission started")


@app.command()
def abort(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
          via: Via = "radio") -> None:  # fmt: skip
    """Abort: the UUV surfaces and holds position (MAV_CMD_DO_FLIGHTTERMINATION)."""
    _gcs_call(router, vehicle, key, lambda g: g.command_ok(
        mavlink.mavlink2.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, what="abort", timeout_s=timeout), via)  # fmt: skip
    typer.echo(f"{vehicle}: aborted (surface and hold)")


@app.command(name="return")
def return_home(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
                via: Via = "radio") -> None:  # fmt: skip
    """Return to launch: the UUV goes home (HOME_POSITION) and surfaces there (MAV_CMD_NAV_RETURN_TO_LAUNCH)."""
    _gcs_call(router, vehicle, key, lambda g: g.command_ok(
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
        _fail("give NORTH and EAST (map, m), or --here")
    lat = lon = None
    if not here:
        lat, lon = _scenario_geodetic(scenario, north, east)
    got = _gcs_call(router, "uuv", key, lambda g: g.set_home(lat, lon, timeout_s=timeout))
    typer.echo(f"uuv: home at north {got.x:.2f} m, east {got.y:.2f} m ({got.latitude / 1e7:.7f}, "
               f"{got.longitude / 1e7:.7f})")


@app.command(context_settings=NEGATIVE_NUMBERS)
def rally(
    points: Annotated[list[str] | None, typer.Argument(help="rally points NORTH,EAST (map, m)")] = None,
    clear: Annotated[bool, typer.Option("--clear", help="no rally points: a return goes home")] = False,
    scenario: Annotated[str, typer.Option("--scenario", "-s", help="scenario whose map frame the points are in")]
    = "paper-high",
    router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """The UUV's rally points: a return goes to the nearest of home and these (MAV_MISSION_TYPE_RALLY)."""
    if bool(points) == clear:
        _fail("give rally points NORTH,EAST ..., or --clear")
    ne = []
    for p in points or []:
        try:
            north, east = (float(v) for v in p.split(","))
        except ValueError:
            _fail(f"rally point {p!r}: expected NORTH,EAST in metres")
        ne.append((north, east))
    geo = _scenario_geo(scenario)
    items = M.renumber([M.rally_point(0, *geo.to_geodetic(n, e)) for n, e in ne])
    _gcs_call(router, "uuv", key, lambda g: g.upload(items, timeout_s=timeout, mission_type=M.RALLY_TYPE))
    typer.echo(f"uuv: {len(items)} rally points" + "".join(f"; {k}: north {n:g} m, east {e:g} m" for k, (n, e) in
                                                          enumerate(ne)))  # fmt: skip


@app.command()
def disarm(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
           via: Via = "radio") -> None:  # fmt: skip
    """Disarm (thrusters off)."""
    _gcs_call(router, vehicle, key, lambda g: g.command_ok(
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
        _fail("give NORTH and EAST (map, m), or --follow")
    if follow:
        _gcs_call(router, "usv", key, lambda g: g.command_ok(
            mavlink.mavlink2.MAV_CMD_DO_FOLLOW, what="follow", timeout_s=timeout))  # fmt: skip
        typer.echo("usv: following the UUV")
        return
    lat, lon = _scenario_geodetic(scenario, north, east)
    _gcs_call(router, "usv", key, lambda g: g.reposition(lat, lon, timeout_s=timeout))
    typer.echo(f"usv: keeping station at north {north:g} m, east {east:g} m ({lat:.7f}, {lon:.7f}) while the UUV "
               "is within its station_range_m")


@app.command()
def status(vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0) -> None:
    """Mode, arming and mission progress (answers even before the simulation clock runs)."""
    s = _gcs_call(router, vehicle, key, lambda g: g.status(timeout_s=timeout))
    modes = mavlink.CUSTOM_MODES[vehicle]
    mode = modes[s["custom_mode"]] if s["custom_mode"] < len(modes) else str(s["custom_mode"])
    line = (f"{vehicle} (sysid {s['sysid']}): {mode}, {'armed' if s['armed'] else 'disarmed'}, mission "
            f"{MISSION_STATES.get(s['mission_state'], '?')} item {s['mission_current']}/{s['mission_total']}")  # fmt: skip
    if "lat" in s:
        line += f", at {s['lat']:.6f} {s['lon']:.6f} depth {s['depth_m']:.1f} m"
    typer.echo(line)


@app.command()
def download(
    out: Annotated[Path, typer.Argument(help="QGC WPL 110 file to write")],
    vehicle: Vehicle = "uuv", router: Router = None, key: Key = DEFAULT_KEY, timeout: Timeout = 20.0,
) -> None:  # fmt: skip
    """Read the vehicle's active mission back into a file."""
    items = _gcs_call(router, vehicle, key, lambda g: g.download(timeout_s=timeout))
    M.write_wpl(out, items)
    typer.echo(f"{vehicle}: {len(items)} items -> {out}")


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
        _fail(str(e))
    typer.echo(f"wrote {path}; give the same key to the vehicles (signing_key) and the ground station (--key)")


def main() -> None:  # `python -m coopnav.cli_mission` until the lead wires `coopnav mission`
    app()


if __name__ == "__main__":
    main()
