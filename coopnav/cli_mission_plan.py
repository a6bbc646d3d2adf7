"""`coopnav mission plan`: the scenario's lawn-mower survey as a QGroundControl mission file, and on request its
coverage, line spacing, USV station and UUV energy predicted over the seafloor (registered by cli_mission.py)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from coopnav import mission as M
from coopnav.cli_fail import fail
from coopnav.config import ConfigError, load_scenario
from coopnav.geoframe import geo_frame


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
        fail(str(e))
    except ValueError as e:
        fail(f"{scenario}: scenario.mission: {e}".splitlines()[0])
    if spec.file:
        fail(f"{scenario}: scenario.mission uses the file {spec.file}; nothing to plan")
    if min_overlap is not None and line_overlap is not None:
        fail("--min-overlap and --line-overlap are two ways to choose the lines: give one")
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
        fail(str(e))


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
        fail(f"--min-overlap {min_overlap_m:g}: no two swaths can overlap by that much (a swath is at most "
              f"{widest:.0f} m wide: ±{math.degrees(s.mbes_half_fov_rad):.0f}° out to {s.mbes_max_range_m:g} m)")

    def narrowest_at(overlap: float) -> float:
        trial = spec.model_copy(update={"overlap": overlap})
        return cached(narrowest_overlap, _survey(sc, trial), terrain, trial.altitude_m, trial.depth_m, s.mbes_beams,
                      s.mbes_half_fov_rad, s.mbes_max_range_m, s.dvl_beam_angle_rad)

    found = overlap_for(min_overlap_m, narrowest_at, spec.overlap)
    if found is None:
        fail(f"--min-overlap {min_overlap_m:g}: even at 90 % planned overlap some pair of lines overlaps by less")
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
        fail(f"--line-overlap {min_overlap_m:g}: {e}")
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
        fail("coverage: the survey lies off the scenario's seafloor grid")
    typer.echo(f"predicted over the seafloor ({terrain.source}; a level vehicle on its lines): "
               f"{f['coverage_pct']:.2f} % of {f['planned_area_m2']:.0f} m² covered, {f['overlap_pct']:.1f} % from two "
               f"or more lines, unsounded {f['hole_area_m2']:.0f} m² (largest gap {f['largest_hole_m2']:.0f} m²)")
    for pair in f.get("line_pairs", []):
        a, b = pair["across_m"]
        n, e = pair["at_m"]
        typer.echo(f"  lines {a:6.1f} / {b:6.1f} m across: overlap {pair['min_overlap_m']:5.1f} m at its narrowest "
                   f"(north {n:.0f}, east {e:.0f}), {pair['mean_overlap_m']:.1f} m on average, "
                   f"{pair['flat_overlap_m']:.1f} m planned")
