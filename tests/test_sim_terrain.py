"""Seafloor: default real-bathymetry terrain, heightfield agreement, GEBCO NetCDF loader errors."""

import subprocess
import sys

import netCDF4
import numpy as np
import pytest

from services.sim.config import SimConfig, TerrainConfig
from services.sim.terrain import TerrainError, build_terrain
from services.sim.world import World


def test_default_terrain_is_scaled_real_bathymetry_with_texture():
    cfg = TerrainConfig()
    t = build_terrain(cfg, seed=7)
    assert t.rows == t.cols == int(cfg.size_m / cfg.cell_m) + 1
    assert 35.0 < t.depth.min() < 45.0 and 145.0 < t.depth.max() < 160.0
    # metre-scale texture: neighbouring cells differ (fractal detail), reproducible by seed
    assert np.std(np.diff(t.depth, axis=0)) > 0.05
    assert np.array_equal(t.depth, build_terrain(cfg, seed=7).depth)
    assert not np.array_equal(t.depth, build_terrain(cfg, seed=8).depth)
    assert "topobathy" in t.source


def marched_hit_fraction(terrain, start, end, samples=6000) -> float:
    """First fraction along start->end that is at or below the seafloor (1.0 = none)."""
    t = np.linspace(0.0, 1.0, samples)
    p = start[None, :] + (end - start)[None, :] * t[:, None]
    below = p[:, 2] >= terrain.depth_at(p[:, 0], p[:, 1])
    return float(t[np.argmax(below)]) if below.any() else 1.0


def test_seafloor_ray_casts_match_depth_at_on_the_full_size_terrain():
    # Full-size field: Bullet's ray cast is only reliable from the heightfield's upper side.
    w = World(SimConfig(), seed=2)
    try:
        rng = np.random.default_rng(0)
        n = 150
        starts = np.column_stack([rng.uniform(0, 800, (n, 2)), rng.uniform(0, 30, n)])
        tilt, azimuth = rng.uniform(-1.05, 1.05, n), rng.uniform(0, 2 * np.pi, n)
        dirs = np.column_stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
        ends = starts + dirs * 250.0
        got = w.ray_batch(starts.tolist(), ends.tolist())
        want = np.array([marched_hit_fraction(w.terrain, a, b) for a, b in zip(starts, ends, strict=True)])
        assert (want < 1).mean() > 0.9
        assert np.abs(got - want).max() * 250.0 < 0.1  # march step 4 cm
        # the segmented cast used by the DVL and MBES finds the same first hits
        for a, d, f in zip(starts[:40], dirs[:40], want[:40], strict=True):
            r = w.cast(a, d[None, :], 250.0)[0]
            assert (np.isinf(r) and f == 1.0) or abs(r - f * 250.0) < 0.1
        # the DVL's plain-float cast: the same segments, so exactly the same ranges
        for k in range(0, 40, 4):
            few = w.cast_few(starts[k], [tuple(d) for d in dirs[k : k + 4]], 250.0)
            assert few == [float(w.cast(starts[k], d[None, :], 250.0)[0]) for d in dirs[k : k + 4]]
        assert np.isnan(w.terrain.depth_at(-150.0, 30.0)) and np.isnan(w.terrain.depth_at_point(-150.0, 30.0))
        pts = rng.uniform(-90, 890, (200, 2))
        scalar = [w.terrain.depth_at_point(n, e) for n, e in pts]
        assert np.allclose(scalar, w.terrain.depth_at(pts[:, 0], pts[:, 1]))
    finally:
        w.close()


def write_gebco(path, elevation, lat0=37.0, lon0=129.0):
    rows, cols = elevation.shape
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lat", rows)
        ds.createDimension("lon", cols)
        ds.createVariable("lat", "f8", ("lat",))[:] = lat0 + np.arange(rows) / 240.0
        ds.createVariable("lon", "f8", ("lon",))[:] = lon0 + np.arange(cols) / 240.0
        ds.createVariable("elevation", "i2", ("lat", "lon"))[:] = elevation


def test_gebco_subset_loads_crops_and_scales(tmp_path):
    yy, xx = np.mgrid[0:20, 0:30]
    elev = -(300 + 20 * yy + 5 * xx)  # deeper towards the north-east
    elev[:, 25:] = 50  # land in the east
    path = tmp_path / "gebco.nc"
    write_gebco(path, elev.astype(np.int16))
    cfg = TerrainConfig(source="gebco", gebco_path=str(path), crop=(0, 0, 20, 25), size_m=200, cell_m=2.0,
                        fractal_amplitude_m=0.0)  # fmt: skip
    t = build_terrain(cfg, seed=1)
    assert t.depth.min() == pytest.approx(40.0, abs=0.5) and t.depth.max() == pytest.approx(150.0, abs=0.5)
    assert t.depth[-1, -1] > t.depth[0, 0]  # north-east is deeper, as in the source
    assert "GEBCO" in t.source


@pytest.mark.parametrize(
    "crop, content, message",
    [((0, 25, 20, 5), "grid", "no water"), ((0, 20, 20, 10), "grid", "contains land"),
     ((0, 0, 20, 10), "garbage", "not a readable NetCDF")],
)  # fmt: skip
def test_bad_gebco_input_gives_one_clear_error(tmp_path, crop, content, message):
    path = tmp_path / "g.nc"
    if content == "garbage":
        path.write_bytes(b"this is not netcdf\n" * 10)
    else:
        elev = np.full((20, 30), -200, dtype=np.int16)
        elev[:, 25:] = 40
        write_gebco(path, elev)
    cfg = TerrainConfig(source="gebco", gebco_path=str(path), crop=crop)
    with pytest.raises(TerrainError) as e:
        build_terrain(cfg, seed=1)
    text = str(e.value)
    assert message in text and "\n" not in text and str(path) in text


def test_missing_gebco_file_is_a_config_error_exit_2(tmp_path):
    missing = tmp_path / "none.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "services.sim", "--set", 'terrain.source="gebco"', "--set",
         f'terrain.gebco_path="{missing}"'],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1 and "not found" in lines[0] and "terrain" in lines[0]
