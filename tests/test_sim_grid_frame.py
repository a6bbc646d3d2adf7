"""A survey grid's CRS gives the scenario its map frame (scenario.map_crs, map_crs_origin_m): derived once,
written into the scenario file every process loads, derived again after overrides; an explicit geodetic
origin is only checked against it, and an explicit map CRS must be usable (and the grid's, on a grid)."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import pyproj
import pytest

from coopnav.config import ConfigError, load_scenario
from coopnav.geoframe import ProjectedPlane, TangentPlane, geo_frame
from coopnav.run_overrides import apply_run_overrides
from coopnav.supervisor import Supervisor
from services.sim.bathymetry_crs import distance_m, same_crs
from tests.conftest import ROOT, free_port
from tests.test_sim_grid_crs import E_CM, N_37_5, ORIGIN, close_to, scenario_on, sim_config, write_geotiff

POINTS = [(0.0, 0.0), (800.0, 0.0), (-300.0, 650.0), (2000.0, -1500.0)]


def test_a_utm_grid_gives_every_process_the_same_projected_frame(tmp_path):
    sc = scenario_on(write_geotiff(tmp_path / "utm52.tif"))
    meta = sc.scenario
    assert same_crs(meta.map_crs, pyproj.CRS.from_epsg(32652).to_wkt())
    assert meta.map_crs_origin_m == (E_CM, N_37_5)  # the square's SW corner (-50, -50) on the SW sample
    frame = geo_frame(meta)
    assert isinstance(frame, ProjectedPlane) and close_to(frame.to_geodetic(0.0, 0.0), ORIGIN)
    # `coopnav up` writes the frame into the scenario file every process loads (and the recorder records)
    Supervisor(sc, tmp_path / "run", free_port(), quiet=True).prepare()
    written = tomllib.loads((tmp_path / "run" / "scenario.toml").read_text())["scenario"]
    assert written["map_crs"] == meta.map_crs and tuple(written["map_crs_origin_m"]) == (E_CM, N_37_5)
    child = geo_frame(load_scenario(str(tmp_path / "run" / "scenario.toml")).scenario)
    assert [child.to_geodetic(n, e) for n, e in POINTS] == [frame.to_geodetic(n, e) for n, e in POINTS]


def test_overrides_derive_the_frame_again_from_the_terrain_they_leave(tmp_path):
    sc = scenario_on(write_geotiff(tmp_path / "utm52.tif"))
    moved = apply_run_overrides(sc, sets=[f"sim.terrain.grid_origin_m=[{E_CM + 40.0!r}, {N_37_5 + 30.0!r}]"])
    assert moved.scenario.map_crs_origin_m == (E_CM + 40.0, N_37_5 + 30.0)
    lon, lat = pyproj.Transformer.from_crs(32652, 4326, always_xy=True).transform(E_CM + 40.0, N_37_5 + 30.0)
    assert close_to(geo_frame(moved.scenario).to_geodetic(0.0, 0.0), (lat, lon), 1e-12)
    # back on the built-in terrain: no grid, no CRS, the tangent plane at the default origin
    flat = apply_run_overrides(moved, sets=['sim.terrain.source="topobathy"'])
    assert flat.scenario.map_crs is None and geo_frame(flat.scenario) == TangentPlane((37.5, 129.5))


def test_an_explicit_geodetic_origin_is_only_checked_the_frame_is_the_grids(tmp_path):
    path = write_geotiff(tmp_path / "utm52.tif")
    near = (ORIGIN[0] + 0.0005, ORIGIN[1])  # 55 m north of the grid's map origin: within the tolerance
    sc = scenario_on(path, f"scenario.geodetic_origin=[{near[0]!r}, {near[1]!r}]")
    sim_config(sc)
    assert sc.scenario.geodetic_origin == near  # kept as written
    assert close_to(geo_frame(sc.scenario).to_geodetic(0.0, 0.0), ORIGIN)  # the map origin: the grid's point


def test_a_map_crs_set_in_the_scenario_places_the_map_without_a_grid():
    sc = apply_run_overrides(load_scenario("paper-high"), sets=[
        'scenario.map_crs="EPSG:32652"', f"scenario.map_crs_origin_m=[{E_CM!r}, {N_37_5!r}]"])  # fmt: skip
    assert close_to(sc.scenario.geodetic_origin, ORIGIN)  # unset: the map origin's lat/lon in the CRS
    assert sc.scenario.geodetic_origin_from == "scenario.map_crs"
    utm = pyproj.Transformer.from_crs(32652, 4326, always_xy=True)
    lon, lat = utm.transform(E_CM + 800.0, N_37_5 + 800.0)
    assert distance_m(geo_frame(sc.scenario).to_geodetic(800.0, 800.0), (lat, lon)) < 1e-3


@pytest.mark.parametrize(("sets", "says"), [
    (['scenario.map_crs="EPSG:32652"'], "scenario.map_crs needs scenario.map_crs_origin_m"),
    (["scenario.map_crs_origin_m=[500000.0, 4150000.0]"], "scenario.map_crs_origin_m needs scenario.map_crs"),
    (['scenario.map_crs="EPSG:4326"', "scenario.map_crs_origin_m=[0.0, 0.0]"], "is in latitude/longitude"),
    (['scenario.map_crs="nonsense"', "scenario.map_crs_origin_m=[0.0, 0.0]"], "not a CRS pyproj can read"),
])  # fmt: skip
def test_a_map_crs_that_is_not_usable_is_one_line(sets, says):
    with pytest.raises(ConfigError) as e:
        apply_run_overrides(load_scenario("paper-high"), sets=sets)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_map_crs_on_a_grid_must_be_the_grids_plane(tmp_path):
    path = write_geotiff(tmp_path / "utm52.tif")
    at_the_grids = f"scenario.map_crs_origin_m=[{E_CM!r}, {N_37_5!r}]"
    sim_config(scenario_on(path, 'scenario.map_crs="EPSG:32652"', at_the_grids))  # the grid's, by EPSG code
    with pytest.raises(ConfigError) as e:  # the zone west of it
        sim_config(scenario_on(path, 'scenario.map_crs="EPSG:32651"', at_the_grids))
    text = str(e.value)
    assert "is not the grid's CRS WGS 84 / UTM zone 52N (EPSG:32652)" in text and "\n" not in text
    with pytest.raises(ConfigError) as e:
        shifted = f"scenario.map_crs_origin_m=[{E_CM + 10.0!r}, {N_37_5!r}]"
        sim_config(scenario_on(path, 'scenario.map_crs="EPSG:32652"', shifted))
    text = str(e.value)
    assert "is 10.000 m from where the terrain puts the map origin" in text and "\n" not in text


def test_coopnav_up_refuses_an_unusable_map_crs_in_one_line_with_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--quiet", "--out", str(tmp_path / "run"),
         "--port", str(free_port()), "--set", 'scenario.map_crs="EPSG:4326"',
         "--set", "scenario.map_crs_origin_m=[0.0, 0.0]"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error")]
    assert len(errors) == 1 and "scenario.map_crs: is in latitude/longitude" in errors[0]
