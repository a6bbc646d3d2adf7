"""Your own bathymetry at true scale (terrain source "grid"): GeoTIFF, ESRI ASCII, NetCDF/GMT and BAG readers,
placement on the map, export round trips, and one-line errors for every bad grid."""

import subprocess
import sys

import netCDF4
import numpy as np
import pytest
import tifffile

from coopnav.config import ConfigError, build_config, load_scenario
from services.sim.bathymetry import Grid, TerrainError, read_grid
from services.sim.bathymetry_write import write_grid
from services.sim.config import SimConfig, TerrainConfig
from services.sim.terrain import build_terrain
from services.sim.world import World
from tests.support.bag_file import write_bag

X0, Y0 = 500_000.0, 4_200_000.0  # a UTM-like corner, m
CELL = 1.0  # survey grid cell, m
COLS, ROWS = 301, 251  # 300 m east x 250 m north of samples


def plane_elevation(x, y):
    """A tilted seafloor (m, negative down): bilinear resampling reproduces it exactly."""
    return -(60.0 + 0.05 * (np.asarray(x) - X0) + 0.1 * (np.asarray(y) - Y0))


def sample_axes():
    return X0 + CELL * np.arange(COLS), Y0 + CELL * np.arange(ROWS)  # sample (cell-centre) coordinates


def write_ascii(path, corner=True, nodata_at=None):
    x, y = sample_axes()
    z = plane_elevation(x[None, :], y[:, None])
    if nodata_at is not None:
        z[nodata_at] = -9999.0
    head = (f"xllcorner {X0 - CELL / 2}\nyllcorner {Y0 - CELL / 2}\n" if corner
            else f"xllcenter {X0}\nyllcenter {Y0}\n")  # fmt: skip
    with open(path, "w") as f:
        f.write(f"ncols {COLS}\nnrows {ROWS}\n{head}cellsize {CELL}\nNODATA_value -9999\n")
        np.savetxt(f, z[::-1], fmt="%.6f")  # north row first


def write_geotiff_area(path, model_type=1):
    """PixelIsArea, tie point at the north-west corner of the north-west pixel, UTM 33N keys."""
    x, y = sample_axes()
    z = plane_elevation(x[None, :], y[:, None])[::-1].astype(np.float32)
    keys = (1, 1, 0, 3, 1024, 0, 1, model_type, 1025, 0, 1, 1, 3072, 0, 1, 32633)
    north_edge = Y0 + (ROWS - 1) * CELL + CELL / 2
    tifffile.imwrite(path, z, extratags=[
        (33550, "d", 3, (CELL, CELL, 0.0), False), (33922, "d", 6, (0, 0, 0, X0 - CELL / 2, north_edge, 0), False),
        (34735, "H", len(keys), keys, False)])  # fmt: skip


def write_netcdf_descending(path):
    x, y = sample_axes()
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("x", COLS)
        ds.createDimension("y", ROWS)
        ds.createVariable("x", "f8", ("x",))[:] = x
        ds.createVariable("y", "f8", ("y",))[:] = y[::-1]  # north first, as some tools write it
        ds.createVariable("z", "f4", ("y", "x"))[:] = plane_elevation(x[None, :], y[::-1, None])


def write_bag_plane(path, nodata_at=None, **kw):
    """BAG nodes are sample points: the south-west corner point is the first sample (X0, Y0)."""
    x, y = sample_axes()
    z = plane_elevation(x[None, :], y[:, None])
    if nodata_at is not None:
        z[nodata_at] = np.nan  # written as the spec's 1e6
    return write_bag(path, z, (X0, Y0), CELL, **kw)


def grid_kw(path, **kw):
    base = dict(source="grid", grid_path=str(path), size_m=200.0, cell_m=2.0, origin_north_m=-50.0,
                origin_east_m=-40.0, grid_origin_m=(X0 + 60.0, Y0 + 60.0))  # fmt: skip
    return {**base, **kw}


def grid_cfg(path, **kw):
    return TerrainConfig(**grid_kw(path, **kw))


def expected_depth(cfg):
    n = int(round(cfg.size_m / cfg.cell_m)) + 1
    north = cfg.origin_north_m + cfg.cell_m * np.arange(n)
    east = cfg.origin_east_m + cfg.cell_m * np.arange(n)
    gx, gy = cfg.grid_origin_m
    return -plane_elevation(gx + east[None, :], gy + north[:, None])


@pytest.mark.parametrize("fmt", ["asc-corner", "asc-centre", "tif-area", "nc-descending", "bag"])
def test_a_survey_grid_is_placed_on_the_map_at_true_scale(tmp_path, fmt):
    path = tmp_path / {"asc": "g.asc", "tif": "g.tif", "nc-": "g.nc", "bag": "g.bag"}[fmt[:3]]
    if fmt.startswith("asc"):
        write_ascii(path, corner=fmt == "asc-corner", nodata_at=(0, 0))  # no-data outside the square is fine
    elif fmt.startswith("tif"):
        write_geotiff_area(path)
    elif fmt == "bag":
        write_bag_plane(path, nodata_at=(0, 0))
    else:
        write_netcdf_descending(path)
    cfg = grid_cfg(path)
    t = build_terrain(cfg, seed=3)
    assert t.depth.shape == (101, 101) and (t.origin_north_m, t.origin_east_m) == (-50.0, -40.0)
    assert np.abs(t.depth - expected_depth(cfg)).max() < 1e-4  # float32 / 6-decimal text
    # map (0, 0) is the grid point grid_origin_m: 60 + 0.05 * 60 + 0.1 * 60 = 69 m deep
    assert t.depth_at_point(0.0, 0.0) == pytest.approx(69.0, abs=1e-4)
    assert "true scale" in t.source and str(path) in t.source
    # no detail is invented on a survey grid unless asked for; when asked, it follows the seed
    assert np.array_equal(t.depth, build_terrain(cfg, seed=4).depth)
    rough = build_terrain(grid_cfg(path, fractal_amplitude_m=0.5), seed=3)
    assert 0.3 < np.std(rough.depth - t.depth) < 0.7


def test_default_placement_puts_the_square_on_the_grids_south_west_sample(tmp_path):
    path = tmp_path / "g.asc"
    write_ascii(path)
    cfg = grid_cfg(path, grid_origin_m=None)
    t = build_terrain(cfg, seed=1)
    assert t.depth[0, 0] == pytest.approx(60.0, abs=1e-4)  # the grid's first sample, X0, Y0
    assert t.depth[-1, -1] == pytest.approx(60.0 + 0.05 * 200 + 0.1 * 200, abs=1e-4)
    assert TerrainConfig().fractal_rms_m() == 1.5 and cfg.fractal_rms_m() == 0.0


def test_depth_valued_grids_and_the_pixel_is_point_writer(tmp_path):
    x, y = sample_axes()
    depth = -plane_elevation(x[None, :], y[:, None])
    path = write_grid(tmp_path / "d.tif", Grid(depth, X0, Y0, CELL, CELL, "test"))
    g = read_grid(path)
    assert (g.x0, g.y0, g.dx, g.dy) == (X0, Y0, CELL, CELL) and np.allclose(g.values, depth, atol=1e-4)
    cfg = grid_cfg(path, grid_values="depth")
    assert np.abs(build_terrain(cfg, seed=1).depth - expected_depth(cfg)).max() < 1e-4
    with pytest.raises(ValueError, match="contains land"):  # depths read as elevations: all "land"
        grid_cfg(path)  # the config refuses it: the grid is read when the config is validated


@pytest.mark.parametrize("suffix", [".asc", ".tif", ".nc", ".grd"])
def test_export_of_the_simulators_seafloor_reads_back_identically(tmp_path, suffix):
    cfg = TerrainConfig(size_m=200.0, origin_north_m=-100.0, origin_east_m=-100.0)
    ref = build_terrain(cfg, seed=7)
    path = write_grid(tmp_path / f"sea{suffix}", Grid(-ref.depth, ref.origin_east_m, ref.origin_north_m,
                                                       ref.cell_m, ref.cell_m, "export"))  # fmt: skip
    back = build_terrain(TerrainConfig(source="grid", grid_path=str(path), size_m=200.0, origin_north_m=-100.0,
                                       origin_east_m=-100.0), seed=99)  # fmt: skip
    assert np.abs(back.depth - ref.depth).max() < 1e-4


def test_the_simulator_flies_over_a_survey_grid(tmp_path):
    path = tmp_path / "g.tif"
    write_geotiff_area(path)
    w = World(SimConfig(terrain=grid_cfg(path)), seed=1)
    try:
        start = np.array([10.0, 20.0, 5.0])
        r = w.cast(start, np.array([[0.0, 0.0, 1.0]]), 200.0)[0]  # straight down, map NED
        want = 60.0 + 0.05 * (60 + 20) + 0.1 * (60 + 10)  # the plane under map (north 10, east 20)
        assert r == pytest.approx(want - 5.0, abs=0.02)
    finally:
        w.close()


def _asc_text(path, text):
    path.write_text(text)
    return path


def _hdf5_without_bag_root(path):
    import h5py

    with h5py.File(path, "w") as f:
        f.create_dataset("elevation", data=np.zeros((3, 3), dtype=np.float32))
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p / "g.xyz", "unknown format '.xyz'"),
        (lambda p: p / "none.asc", "not found"),
        (lambda p: _asc_text(p / "h.asc", "ncols 3\nnrows 2\ncellsize 1\n1 2 3\n4 5 6\n"), "header lacks xllcorner"),
        (lambda p: _asc_text(p / "n.asc", "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n-1 -2 -3\n"),
         "3 values for ncols 3 x nrows 2"),
        (lambda p: _asc_text(p / "t.tif", "not a tiff at all\n" * 20), "not a readable TIFF"),
        (lambda p: _asc_text(p / "t.bag", "not HDF5 at all\n" * 20), "not a readable BAG"),
        (lambda p: _hdf5_without_bag_root(p / "h.bag"), "not a BAG (no BAG_root/elevation)"),
        (lambda p: write_bag_plane(p / "c.bag", ne=(X0 + 400.0, Y0 + 250.0)),
         "cornerPoints span 400 x 250 m"),
    ],
)  # fmt: skip
def test_unreadable_grids_give_one_line_naming_the_file(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(TerrainError) as e:
        read_grid(path)
    assert message in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)


def test_grids_that_do_not_fit_the_terrain_square_are_refused(tmp_path):
    asc, tif, nc = tmp_path / "g.asc", tmp_path / "geo.tif", tmp_path / "ll.nc"
    bag, bag_ll = write_bag_plane(tmp_path / "g.bag", nodata_at=(100, 150)), tmp_path / "ll.bag"
    write_bag_plane(bag_ll, reference_systems=[("4326", "EPSG")])  # metres, it says, but a lat/lon CRS
    asc_ll = tmp_path / "ll.asc"
    write_ascii(asc_ll)
    asc_ll.with_suffix(".prj").write_text('GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",'
                                          '6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],'
                                          'UNIT["Degree",0.0174532925199433]]')  # fmt: skip
    write_ascii(asc, nodata_at=(100, 150))  # a hole inside the square
    write_geotiff_area(tif, model_type=2)  # latitude / longitude
    with netCDF4.Dataset(nc, "w") as ds:
        ds.createDimension("lat", 3)
        ds.createDimension("lon", 3)
        ds.createVariable("lat", "f8", ("lat",))[:] = [1, 2, 3]
        ds.createVariable("lon", "f8", ("lon",))[:] = [1, 2, 3]
        ds.createVariable("z", "f4", ("lat", "lon"))[:] = -np.ones((3, 3))
    cases = [
        (dict(grid_path=str(asc), grid_origin_m=(X0 + 250.0, Y0 + 60.0)), "spans easting"),  # beyond the east edge
        (dict(grid_path=str(asc)), "touch no-data cells"),
        (dict(grid_path=str(tif)), "latitude/longitude"),
        (dict(grid_path=str(nc)), "latitude/longitude"),
        (dict(grid_path=str(bag)), "touch no-data cells"),
        (dict(grid_path=str(bag_ll)), "latitude/longitude"),
        (dict(grid_path=str(asc_ll)), "latitude/longitude"),
    ]
    for kw, message in cases:
        with pytest.raises(TerrainError) as e:  # what the simulator itself would meet
            build_terrain(TerrainConfig.model_construct(**grid_kw(asc, **kw)), seed=1)
        assert message in str(e.value) and "\n" not in str(e.value)
        with pytest.raises(ValueError, match=message):  # the config is refused before that
            grid_cfg(asc, **kw)
    with pytest.raises(ValueError, match="needs grid_path"):
        TerrainConfig(source="grid")
    with pytest.raises(ValueError, match="a BAG holds elevation"):  # positive up, by the BAG specification
        grid_cfg(write_bag_plane(tmp_path / "d.bag"), grid_values="depth")


def test_a_bad_grid_stops_coopnav_up_before_anything_starts(tmp_path):
    path = tmp_path / "g.asc"
    write_ascii(path)
    sc = load_scenario("paper-high")
    sim_model = type(SimConfig())
    sc.nodes["sim"].config["terrain"] = {"source": "grid", "grid_path": str(path)}  # 1000 m square: too big
    with pytest.raises(ConfigError) as e:
        build_config(sim_model, sc, "sim")
    assert "spans easting" in str(e.value) and "nodes.sim.config.terrain" in str(e.value)
    proc = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--quiet", "--out", str(tmp_path / "run"),
         "--set", 'sim.terrain.source="grid"', "--set", f'sim.terrain.grid_path="{path}"'],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error")]
    assert len(errors) == 1 and "spans easting" in errors[0] and str(path) in errors[0]
    assert not (tmp_path / "run" / "run.mcap").exists()


def test_terrain_cli_info_and_export(tmp_path):
    out = tmp_path / "sea.asc"
    cli = [sys.executable, "-m", "coopnav.cli", "terrain"]
    proc = subprocess.run([*cli, "export", str(out), "--set", "sim.terrain.size_m=100"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "51 x 51 cells of 2 m" in proc.stdout and out.is_file()
    info = subprocess.run([*cli, "info", str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "ESRI ASCII grid, 51 x 51 cells of 2 x 2 m" in info.stdout
    assert "easting -100.00..0.00" in info.stdout and "looks like elevation" in info.stdout
    bad = subprocess.run([*cli, "info", str(tmp_path / "none.tif")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "not found" in bad.stderr


def test_a_grid_validated_then_built_is_read_once_and_again_when_it_changes(tmp_path, monkeypatch):
    import os

    from services.sim import terrain as terrain_mod

    path = tmp_path / "g.asc"
    write_ascii(path)
    reads = []
    real = terrain_mod.read_grid
    monkeypatch.setattr(terrain_mod, "read_grid", lambda p: reads.append(p) or real(p))
    cfg = grid_cfg(path)  # validation samples the grid
    first = build_terrain(cfg, seed=1)  # the simulator builds from the same grid: no second read
    assert len(reads) == 1
    first.depth[:] = 0.0  # the kept result is a copy
    assert np.abs(build_terrain(cfg, seed=1).depth - expected_depth(cfg)).max() < 1e-4 and len(reads) == 1
    write_ascii(path, nodata_at=(0, 0))
    os.utime(path, ns=(1, 1))  # a changed file (its mtime) is read again
    build_terrain(grid_cfg(path), seed=1)
    assert len(reads) == 2
