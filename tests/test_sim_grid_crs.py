"""A survey grid's CRS gives the map origin's latitude/longitude (scenario.geodetic_origin): GeoTIFF's EPSG
GeoKey, an ESRI ASCII grid's .prj, NetCDF's CF grid mapping, BAG's metadata. An explicit origin that disagrees
is refused in one line, a grid without a CRS changes nothing, and the derived origin is in the effective
scenario that `coopnav up` writes for every process (and records)."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib

import netCDF4
import numpy as np
import pyproj
import pytest
import tifffile

from coopnav import mission
from coopnav.config import ConfigError, build_config, load_scenario
from coopnav.geometry import geodetic_to_ned, ned_to_geodetic, quat_to_rot
from coopnav.launch import service_spec
from coopnav.recording import iter_records, read_metadata
from coopnav.run_overrides import apply_run_overrides
from coopnav.supervisor import Supervisor
from coopnav.truth import truth_samples
from coopnav.vehicles import UsvGeometry
from services.sim.bathymetry import TerrainError, read_grid, read_grid_georef
from services.sim.bathymetry_crs import distance_m
from services.sim.config import TerrainConfig
from services.sim.grid_origin import grid_geodetic_origin
from tests.conftest import ROOT, free_port
from tests.support.bag_file import MLLW_WKT, UTM52N_WKT, write_bag


def utm_northing_on_the_central_meridian(lat_deg: float) -> float:
    """k0 times the WGS84 meridian arc (Helmert's series in n, sub-millimetre): a hand-known UTM northing."""
    a, f, k0 = 6378137.0, 1 / 298.257223563, 0.9996
    n, phi = f / (2 - f), math.radians(lat_deg)
    arc = a / (1 + n) * (1 + n**2 / 4 + n**4 / 64) * (
        phi - (1.5 * n - 9 / 16 * n**3) * math.sin(2 * phi)
        + (15 / 16 * n**2 - 15 / 32 * n**4) * math.sin(4 * phi)
        - 35 / 48 * n**3 * math.sin(6 * phi) + 315 / 512 * n**4 * math.sin(8 * phi))  # fmt: skip
    return k0 * arc


# UTM zone 52N (EPSG:32652, the East Sea): its central meridian is 129 E, where easting is 500 000 m.
E_CM, N_37_5 = 500_000.0, utm_northing_on_the_central_meridian(37.5)
ORIGIN = (37.5, 129.0)  # what the map origin at (E_CM, N_37_5) is, by hand
CELL, SIZE = 1.0, 201  # grid samples; the terrain square is 100 m
SW = (E_CM - 50.0, N_37_5 - 50.0)  # the default placement puts the square's SW corner (map -50, -50) here
UTM52N_ESRI_PRJ = (  # as ArcGIS writes a .prj
    'PROJCS["WGS_1984_UTM_Zone_52N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,'
    '298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],'
    'PROJECTION["Transverse_Mercator"],'
    'PARAMETER["False_Easting",500000.0],PARAMETER["False_Northing",0.0],PARAMETER["Central_Meridian",129.0],'
    'PARAMETER["Scale_Factor",0.9996],PARAMETER["Latitude_Of_Origin",0.0],UNIT["Meter",1.0]]'
)


def seafloor():
    y, x = np.mgrid[0:SIZE, 0:SIZE] * CELL
    return -(60.0 + 0.05 * x + 0.02 * y)  # elevation, south row first


def write_geotiff(path, pcs=32652, extra_keys=(), ascii_params="", sw=SW):
    """PixelIsPoint, the tie on the north-west sample; ProjectedCSTypeGeoKey = pcs (None: no CRS key); the
    south-west sample at grid coordinates sw."""
    keys = [(1024, 0, 1, 1), (1025, 0, 1, 2)] + ([(3072, 0, 1, pcs)] if pcs is not None else [])
    keys += list(extra_keys)
    directory = (1, 1, 0, len(keys), *(v for k in keys for v in k))
    north = sw[1] + (SIZE - 1) * CELL
    tags = [(33550, "d", 3, (CELL, CELL, 0.0), False), (33922, "d", 6, (0, 0, 0, sw[0], north, 0), False),
            (34735, "H", len(directory), directory, False)]  # fmt: skip
    if ascii_params:
        tags.append((34737, "s", 0, ascii_params, False))  # GeoAsciiParamsTag
    tifffile.imwrite(path, seafloor()[::-1].astype(np.float32), extratags=tags)
    return path


def write_ascii(path, prj: str | None = UTM52N_ESRI_PRJ):
    with open(path, "w") as f:
        f.write(f"ncols {SIZE}\nnrows {SIZE}\nxllcenter {SW[0]!r}\nyllcenter {SW[1]!r}\ncellsize {CELL}\n")
        np.savetxt(f, seafloor()[::-1], fmt="%.4f")
    if prj is not None:
        path.with_suffix(".prj").write_text(prj)
    return path


def write_netcdf(path, mapping: dict, mapping_name="crs", z_names_it=True):
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("x", SIZE)
        ds.createDimension("y", SIZE)
        ds.createVariable("x", "f8", ("x",))[:] = SW[0] + CELL * np.arange(SIZE)
        ds.createVariable("y", "f8", ("y",))[:] = SW[1] + CELL * np.arange(SIZE)
        z = ds.createVariable("z", "f4", ("y", "x"))
        z[:] = seafloor()
        crs = ds.createVariable(mapping_name, "i4")
        crs.setncatts(mapping)
        if z_names_it:
            z.grid_mapping = mapping_name
    return path


def grid_cfg(path, **kw):
    base = dict(source="grid", grid_path=str(path), size_m=100.0, cell_m=1.0, origin_north_m=-50.0,
                origin_east_m=-50.0)  # fmt: skip
    return TerrainConfig(**{**base, **kw})


def origin_of(path, **kw):
    found = grid_geodetic_origin(grid_cfg(path, **kw))
    assert found is not None
    return found.lat_lon


def close_to(a, b, deg=1e-7):  # 1e-7 deg: about a centimetre
    return abs(a[0] - b[0]) < deg and abs(a[1] - b[1]) < deg


def test_the_hand_known_northing_is_what_pyproj_computes():
    e, n = pyproj.Transformer.from_crs(4326, 32652, always_xy=True).transform(129.0, 37.5)
    assert abs(e - E_CM) < 1e-6 and abs(n - N_37_5) < 1e-3


def test_a_geotiff_with_an_epsg_code_gives_the_map_origins_latitude_longitude(tmp_path):
    path = write_geotiff(tmp_path / "utm52.tif")
    assert "UTM zone 52N" in pyproj.CRS.from_wkt(read_grid(path).crs_wkt).name
    assert close_to(origin_of(path), ORIGIN)  # by hand: the central meridian at 37.5 N
    # grid_origin_m moves the map origin 40 m east and 30 m north of it: pyproj's position, 50 m away
    moved = origin_of(path, grid_origin_m=(E_CM + 40.0, N_37_5 + 30.0))
    lon, lat = pyproj.Transformer.from_crs(32652, 4326, always_xy=True).transform(E_CM + 40.0, N_37_5 + 30.0)
    assert close_to(moved, (lat, lon), 1e-12)
    assert distance_m(moved, ORIGIN) == pytest.approx(50.0 / 0.9996, abs=0.01)  # grid metres are k0 short


def test_an_esri_ascii_grid_takes_its_crs_from_the_prj_beside_it(tmp_path):
    path = write_ascii(tmp_path / "survey.asc")
    assert close_to(origin_of(path), ORIGIN)
    write_ascii(tmp_path / "bare.asc", prj=None)
    assert read_grid(tmp_path / "bare.asc").crs_wkt is None


@pytest.mark.parametrize("how", ["crs_wkt", "spatial_ref", "epsg_code", "cf-parameters", "unnamed"])
def test_a_netcdf_grid_takes_its_crs_from_the_cf_grid_mapping(tmp_path, how):
    mapping = {
        "crs_wkt": {"crs_wkt": UTM52N_WKT},
        "spatial_ref": {"spatial_ref": UTM52N_WKT},  # as GDAL writes it
        "epsg_code": {"epsg_code": "EPSG:32652"},
        "cf-parameters": {"grid_mapping_name": "transverse_mercator", "longitude_of_central_meridian": 129.0,
                          "latitude_of_projection_origin": 0.0, "scale_factor_at_central_meridian": 0.9996,
                          "false_easting": 500000.0, "false_northing": 0.0, "semi_major_axis": 6378137.0,
                          "inverse_flattening": 298.257223563},
        "unnamed": {"crs_wkt": UTM52N_WKT},  # z has no grid_mapping attribute; the variable is called crs
    }[how]  # fmt: skip
    path = write_netcdf(tmp_path / "g.nc", mapping, z_names_it=how != "unnamed")
    assert close_to(origin_of(path), ORIGIN)


@pytest.mark.parametrize("systems", [
    [(UTM52N_WKT, "WKT"), (MLLW_WKT, "WKT")],  # the spec's order: horizontal, then vertical
    [("5866", "EPSG"), ("WGS 84 / UTM zone 52N (EPSG:32652)", "EPSG")],  # a vertical datum first is skipped
])  # fmt: skip
def test_a_bag_takes_its_crs_from_the_metadata(tmp_path, systems):
    path = write_bag(tmp_path / "g.bag", seafloor(), SW, CELL, reference_systems=systems)
    assert close_to(origin_of(path), ORIGIN)
    g = read_grid(path)
    assert (g.x0, g.y0, g.dx, g.dy) == (*SW, CELL, CELL) and np.allclose(g.values, seafloor(), atol=1e-4)


def test_bag_corner_points_one_spacing_too_far_are_read_from_the_south_west_corner(tmp_path):
    # some producers write the north-east corner point one spacing beyond the last node; GDAL reads those too
    ne = (SW[0] + SIZE * CELL, SW[1] + SIZE * CELL)
    georef = read_grid_georef(write_bag(tmp_path / "g.bag", seafloor(), SW, CELL, ne=ne))
    assert (georef.x0, georef.y0, georef.shape) == (*SW, (SIZE, SIZE))


def test_geotiff_crs_keys_that_are_user_defined_or_in_feet(tmp_path):
    # user-defined (32767) spelled out as projection GeoKeys: not read, the grid has no CRS
    assert read_grid(write_geotiff(tmp_path / "user.tif", pcs=32767)).crs_wkt is None
    # user-defined with GDAL's ESRI PE string in PCSCitationGeoKey (ASCII params offset 0)
    pe = f"ESRI PE String = {UTM52N_ESRI_PRJ}|"
    citation = [(3073, 34737, len(pe), 0)]
    esri = write_geotiff(tmp_path / "pe.tif", pcs=32767, extra_keys=citation, ascii_params=pe)
    assert close_to(origin_of(esri), ORIGIN)
    assert read_grid(write_geotiff(tmp_path / "none.tif", pcs=None)).crs_wkt is None
    with pytest.raises(TerrainError) as e:  # NAD83 / California zone 3 (ftUS): not metres
        read_grid(write_geotiff(tmp_path / "feet.tif", pcs=2227))
    assert "US survey foot" in str(e.value) and "feet.tif" in str(e.value) and "\n" not in str(e.value)


# ---------------------------------------------------------------------- the scenario's geodetic origin
def scenario_on(path, *sets: str):
    """paper-high on the grid at `path` (a 100 m square), with --set-style overrides."""
    return apply_run_overrides(load_scenario("paper-high"), sets=[
        'sim.terrain.source="grid"', f'sim.terrain.grid_path="{path}"', "sim.terrain.size_m=100",
        "sim.terrain.cell_m=1", "sim.terrain.origin_north_m=-50", "sim.terrain.origin_east_m=-50",
        *sets])  # fmt: skip


def sim_config(sc):
    return build_config(service_spec("sim").config, sc, "sim")


def test_an_unset_geodetic_origin_is_the_grids_and_reaches_the_effective_scenario(tmp_path):
    path = write_geotiff(tmp_path / "utm52.tif")
    sc = scenario_on(path)
    assert close_to(sc.scenario.geodetic_origin, ORIGIN) and str(path) in sc.scenario.geodetic_origin_from
    sim_config(sc)  # agrees with itself
    # overrides derive it again from the terrain they leave, not from the first derivation
    moved = apply_run_overrides(sc, sets=[f"sim.terrain.grid_origin_m=[{E_CM + 40.0!r}, {N_37_5 + 30.0!r}]"])
    assert distance_m(moved.scenario.geodetic_origin, ORIGIN) == pytest.approx(50.0 / 0.9996, abs=0.01)
    # `coopnav up` writes the scenario every process loads (and the recorder records) with it
    sup = Supervisor(sc, tmp_path / "run", free_port(), quiet=True)
    sup.prepare()
    written = tomllib.loads((tmp_path / "run" / "scenario.toml").read_text())
    assert tuple(written["scenario"]["geodetic_origin"]) == sc.scenario.geodetic_origin
    child = load_scenario(str(tmp_path / "run" / "scenario.toml"))
    assert child.scenario.geodetic_origin == sc.scenario.geodetic_origin
    assert child.scenario.geodetic_origin_from == "scenario"
    sim_config(child)  # the simulator accepts it (within the tolerance of its own grid)
    # the mission planner places the waypoints (latitude/longitude) around it: on the grid, not 44 km east
    waypoints = [(i.x, i.y) for i in mission.items_from_scenario(child) if abs(i.x) > 1.0]
    assert len(waypoints) > 4
    assert all(max(map(abs, geodetic_to_ned(lat, lon, ORIGIN))) < 1000.0 for lat, lon in waypoints)


def test_an_explicit_geodetic_origin_that_disagrees_with_the_grid_is_refused_in_one_line(tmp_path):
    path = write_geotiff(tmp_path / "utm52.tif")
    near = (ORIGIN[0] + 0.0005, ORIGIN[1])  # 55 m north: rounding, accepted
    sim_config(scenario_on(path, f"scenario.geodetic_origin=[{near[0]!r}, {near[1]!r}]"))
    with pytest.raises(ConfigError) as e:
        sim_config(scenario_on(path, "scenario.geodetic_origin=[37.5, 129.5]"))  # the paper's, 44 km east
    text = str(e.value)
    assert "\n" not in text and str(path) in text and "nodes.sim.config.terrain" in text
    assert "(37.500000, 129.500000, set in [scenario])" in text and "(37.500000, 129.000000" in text
    assert f" is {distance_m((37.5, 129.5), ORIGIN):.0f} m from" in text
    proc = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--quiet", "--out", str(tmp_path / "run"),
         "--port", str(free_port()), "--set", 'sim.terrain.source="grid"',
         "--set", f'sim.terrain.grid_path="{path}"',
         "--set", "sim.terrain.size_m=100", "--set", "sim.terrain.cell_m=1",
         "--set", "sim.terrain.origin_north_m=-50", "--set", "sim.terrain.origin_east_m=-50",
         "--set", "scenario.geodetic_origin=[37.5, 129.5]"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error")]
    assert len(errors) == 1 and "m from where the grid's CRS" in errors[0] and str(path) in errors[0]
    assert not (tmp_path / "run" / "run.mcap").exists()


def test_a_grid_without_a_crs_leaves_the_geodetic_origin_as_it_was(tmp_path):
    path = write_ascii(tmp_path / "bare.asc", prj=None)
    sc = scenario_on(path)
    assert sc.scenario.geodetic_origin == (37.5, 129.5) and sc.scenario.geodetic_origin_from == "default"
    sim_config(sc)
    far = scenario_on(path, "scenario.geodetic_origin=[10.0, 20.0]")  # explicit: kept, nothing to check it by
    assert far.scenario.geodetic_origin == (10.0, 20.0)
    sim_config(far)
    default = load_scenario("paper-high")  # no grid: exactly as before
    assert default.scenario.geodetic_origin == (37.5, 129.5)
    assert default.scenario.geodetic_origin_from == "default"


@pytest.mark.parametrize("suffix", [".tif", ".asc", ".nc"])
def test_an_export_in_a_crs_runs_with_the_scenarios_geodetic_origin(tmp_path, suffix):
    out = tmp_path / f"sea{suffix}"
    cli = [sys.executable, "-m", "coopnav.cli", "terrain"]
    size = ["--set", "sim.terrain.size_m=100"]
    proc = subprocess.run([*cli, "export", str(out), "--epsg", "32652", *size], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "WGS 84 / UTM zone 52N (EPSG:32652)" in proc.stdout
    back = apply_run_overrides(load_scenario("paper-high"), sets=[
        'sim.terrain.source="grid"', f'sim.terrain.grid_path="{out}"', "sim.terrain.size_m=100"])  # fmt: skip
    assert distance_m(back.scenario.geodetic_origin, (37.5, 129.5)) < 0.01  # the paper's origin, to 1 cm
    g = read_grid(out)
    info = subprocess.run([*cli, "info", str(out)], capture_output=True, text=True, timeout=60, cwd=ROOT)
    lon, lat = pyproj.Transformer.from_crs(32652, 4326, always_xy=True).transform(g.x0, g.y0)
    assert info.returncode == 0 and "CRS WGS 84 / UTM zone 52N (EPSG:32652)" in info.stdout
    assert f"latitude {lat:.7f}, longitude {lon:.7f}" in info.stdout
    bad = subprocess.run([*cli, "export", str(tmp_path / "ll.tif"), "--epsg", "4326", *size],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)  # fmt: skip
    errors = [ln for ln in bad.stderr.splitlines() if ln.startswith("error")]
    assert bad.returncode == 2 and len(errors) == 1 and "--epsg 4326: is in latitude/longitude" in errors[0]


@pytest.mark.system
def test_coopnav_up_records_the_grids_frame_and_the_gnss_fixes_are_on_the_chart(tmp_path):
    """The USV starts 800 m grid-north of the map origin, where the flat-earth tangent plane would put its GNSS
    fixes 2.7 m off the chart: they are pyproj's transform of the true antenna position, within the noise."""
    grid = write_geotiff(tmp_path / "utm52.tif")
    scenario = tmp_path / "grid.toml"
    scenario.write_text(
        '[scenario]\nname = "grid-crs"\nseed = 3\nduration_s = 2\nspeed = "max"\n'
        "end_on_mission_complete = false\n\n[nodes.recorder]\n\n[nodes.sim.config.terrain]\n"
        f'source = "grid"\ngrid_path = "{grid}"\nsize_m = 100.0\ncell_m = 1.0\norigin_north_m = -50.0\n'
        "origin_east_m = -50.0\n\n[nodes.sim.config.usv_start]\nnorth_m = 800.0\neast_m = 0.0\n"
    )
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(scenario),
                        "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    recorded = tomllib.loads(read_metadata(str(out / "run.mcap"))["scenario"]["toml"])["scenario"]
    assert close_to(tuple(recorded["geodetic_origin"]), ORIGIN)
    assert "UTM zone 52N" in recorded["map_crs"] and tuple(recorded["map_crs_origin_m"]) == (E_CM, N_37_5)
    utm = pyproj.Transformer.from_crs(32652, 4326, always_xy=True)

    def on_the_chart(north, east):  # pyproj's lat/lon of a map position: the grid at (E_CM + east, N_37_5 + north)
        lon, lat = utm.transform(E_CM + east, N_37_5 + north)
        return lat, lon

    truth = {}
    for rec in iter_records(str(out / "run.mcap"), {"sim/truth/usv"}):
        s = truth_samples(rec.decode())
        truth.update(zip(s.t_ns.tolist(), zip(s.position, s.quat_wxyz, strict=True), strict=True))
    lever = np.asarray(UsvGeometry().gnss.position_m)
    fixes = [rec.decode() for rec in iter_records(str(out / "run.mcap"), {"usv/sensors/gnss"})]
    assert len(fixes) >= 5
    for fix in fixes:
        position, std = (fix.latitude_deg, fix.longitude_deg), fix.horizontal_std_m
        assert distance_m(position, on_the_chart(fix.position_map.x, fix.position_map.y)) < 1e-3
        p, q = truth[fix.header.stamp_ns]
        antenna = p + quat_to_rot(q) @ lever
        assert math.hypot(*(antenna[:2] - (800.0, 0.0))) < 5.0  # still near its start
        assert distance_m(position, on_the_chart(*antenna[:2])) < 5 * std  # the GNSS noise, 2-D
        flat = ned_to_geodetic(antenna[0], antenna[1], tuple(recorded["geodetic_origin"]))
        assert distance_m(position, flat) > 2.5  # where the tangent plane would have put it


@pytest.mark.parametrize(("text", "code"), [("32652", 32652), (" EPSG:32652 ", 32652), ("epsg:32652", 32652),
                                            ("WGS 84 / UTM zone 52N (EPSG:32652)", 32652), ("UTM zone 52N", None),
                                            ("PROJCS[\"WGS 84 / UTM zone 52N\",GEOGCS[...]]", None)])
def test_the_epsg_spellings_bag_and_netcdf_files_use(text, code):
    from services.sim.bathymetry_crs import epsg_from_text

    assert epsg_from_text(text) == code
