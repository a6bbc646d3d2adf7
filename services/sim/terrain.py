"""Seafloor: real bathymetry scaled to survey size, plus seeded multibeam-scale detail.

Provenance of the default: matplotlib's bundled `topobathy.npz` (a real 91 x 120
topography/bathymetry grid of the Pacific North-West coast, ~2.5 km cells). As the paper
did with GEBCO (its ~500 m cells are too coarse for terrain matching), an all-ocean crop
is scaled down so that each source cell spans a few tens of metres, its relief is mapped
to a survey depth range, and band-limited fractal detail (metres) is added so that
multibeam submaps have texture to register. A GEBCO NetCDF subset can replace the source.
Or your own survey grid at its true scale (source "grid": GeoTIFF, ESRI ASCII, NetCDF/GMT or BAG
in metres, `bathymetry.py`): the terrain square is resampled from it, with no fractal detail
unless asked for.

Grid convention: `depth[i, j]` is the seafloor depth (positive down, m) at map
north = origin_north + i * cell, east = origin_east + j * cell (cell centres / samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import map_coordinates

from services.sim.bathymetry import TerrainError, read_grid
from services.sim.config import TerrainConfig

__all__ = ["Terrain", "TerrainError", "build_terrain", "grid_depth"]


@dataclass
class Terrain:
    depth: np.ndarray  # (rows = north, cols = east), m, positive down
    cell_m: float
    origin_north_m: float
    origin_east_m: float
    source: str = ""

    @property
    def rows(self) -> int:
        return self.depth.shape[0]

    @property
    def cols(self) -> int:
        return self.depth.shape[1]

    @property
    def north_extent(self) -> tuple[float, float]:
        return self.origin_north_m, self.origin_north_m + (self.rows - 1) * self.cell_m

    @property
    def east_extent(self) -> tuple[float, float]:
        return self.origin_east_m, self.origin_east_m + (self.cols - 1) * self.cell_m

    def depth_at(self, north, east):
        """Seafloor depth (m) at map positions, on the same triangles as the Bullet heightfield.

        Each cell is split along its diagonal from (i, j) to (i+1, j+1), as the Bullet
        heightfield is triangulated in World (see world_build.build_heightfield). Outside: NaN.
        """
        n = (np.asarray(north, dtype=float) - self.origin_north_m) / self.cell_m
        e = (np.asarray(east, dtype=float) - self.origin_east_m) / self.cell_m
        rows, cols = self.depth.shape
        inside = (n >= 0) & (n <= rows - 1) & (e >= 0) & (e <= cols - 1)
        i = np.clip(np.floor(n).astype(np.intp), 0, rows - 2)
        j = np.clip(np.floor(e).astype(np.intp), 0, cols - 2)
        fn, fe = n - i, e - j
        # the four corners by flat index, a fraction of the time of d[i, j] (coverage prediction calls this with
        # millions of beam points)
        k = i * cols + j
        d = self.depth.ravel()
        z00, z01, z10, z11 = d.take(k), d.take(k + 1), d.take(k + cols), d.take(k + (cols + 1))
        z_n = z00 + (z10 - z00) * fn + (z11 - z10) * fe
        z_e = z00 + (z01 - z00) * fe + (z11 - z01) * fn
        out = np.where(fn >= fe, z_n, z_e)  # the north triangle, or the east one
        out = np.where(inside, out, np.nan)
        return float(out) if out.ndim == 0 else out

    def depth_at_point(self, north: float, east: float) -> float:
        """depth_at for one point, in plain floats (per-ping use in the sensors)."""
        n = (north - self.origin_north_m) / self.cell_m
        e = (east - self.origin_east_m) / self.cell_m
        if not (0.0 <= n <= self.rows - 1 and 0.0 <= e <= self.cols - 1):
            return math.nan
        i, j = min(int(n), self.rows - 2), min(int(e), self.cols - 2)
        fn, fe = n - i, e - j
        d = self.depth
        z00, z01, z10, z11 = float(d[i, j]), float(d[i, j + 1]), float(d[i + 1, j]), float(d[i + 1, j + 1])
        if fn >= fe:
            return z00 + (z10 - z00) * fn + (z11 - z10) * fe
        return z00 + (z01 - z00) * fe + (z11 - z01) * fn

    def shallowest_in(self, north_min: float, north_max: float, east_min: float, east_max: float) -> float:
        """Least depth (m) of the seafloor over a map box: the shallowest grid vertex of every cell
        the box touches (the triangles interpolate their vertices). NaN if the box misses the grid."""
        i0 = max(int(math.floor((north_min - self.origin_north_m) / self.cell_m)), 0)
        i1 = min(int(math.floor((north_max - self.origin_north_m) / self.cell_m)) + 1, self.rows - 1)
        j0 = max(int(math.floor((east_min - self.origin_east_m) / self.cell_m)), 0)
        j1 = min(int(math.floor((east_max - self.origin_east_m) / self.cell_m)) + 1, self.cols - 1)
        if i0 > i1 or j0 > j1:
            return math.nan
        return float(self.depth[i0 : i1 + 1, j0 : j1 + 1].min())

    def save_npz(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            depth_m=self.depth.astype(np.float32),
            cell_m=self.cell_m,
            origin_north_m=self.origin_north_m,
            origin_east_m=self.origin_east_m,
            source=self.source,
            frame="map NED; depth positive down; depth_m[i, j] at north=origin_north_m+i*cell_m, east=origin_east_m+j*cell_m",
        )
        return path


# ---------------------------------------------------------------------- sources
def load_topobathy() -> np.ndarray:
    """matplotlib's sample grid: elevation (m, positive up), rows = latitude (south first)."""
    import importlib.util

    # Found in matplotlib's package folder without importing matplotlib (0.3 s of the simulator's start).
    spec = importlib.util.find_spec("matplotlib")
    path = Path(spec.origin).parent / "mpl-data" / "sample_data" / "topobathy.npz" if spec and spec.origin else None
    if path is None or not path.is_file():
        from matplotlib import cbook

        return np.asarray(cbook.get_sample_data("topobathy.npz")["topo"], dtype=float)
    with np.load(path) as data:
        return np.asarray(data["topo"], dtype=float)


def load_gebco(path: str) -> np.ndarray:
    """Elevation (m, positive up) from a GEBCO-style NetCDF (lat, lon, elevation), south first."""
    import netCDF4

    p = Path(path)
    if not path or not p.is_file():
        raise TerrainError(f"GEBCO file {path!r} not found")
    try:
        with netCDF4.Dataset(p) as ds:
            names = {k.lower(): k for k in ds.variables}
            lat_name = names.get("lat") or names.get("latitude")
            elev_name = names.get("elevation") or names.get("z")
            if lat_name is None or elev_name is None or ("lon" not in names and "longitude" not in names):
                raise TerrainError(
                    f"GEBCO file {path}: needs lat, lon and elevation variables, has {sorted(ds.variables)}"
                )
            lat = np.asarray(ds.variables[lat_name][:], dtype=float)
            elev = np.ma.filled(np.ma.asarray(ds.variables[elev_name][:], dtype=float), np.nan)
    except TerrainError:
        raise
    except (OSError, ValueError, KeyError) as e:
        raise TerrainError(f"GEBCO file {path}: not a readable NetCDF ({e})") from None
    if elev.ndim != 2 or min(elev.shape) < 2:
        raise TerrainError(
            f"GEBCO file {path}: elevation must be a 2-D (lat, lon) grid, got shape {elev.shape}"
        )
    if lat.size > 1 and lat[0] > lat[-1]:
        elev = elev[::-1]
    return elev


def crop_water(elev: np.ndarray, crop: tuple[int, int, int, int], what: str) -> np.ndarray:
    r0, c0, nr, nc = crop
    sub = elev[r0 : r0 + nr if nr else None, c0 : c0 + nc if nc else None]
    if sub.shape[0] < 2 or sub.shape[1] < 2:
        raise TerrainError(f"{what}: crop {crop} leaves {sub.shape} cells of a {elev.shape} grid")
    if not np.isfinite(sub).all():
        raise TerrainError(f"{what}: crop {crop} contains missing elevation values")
    if (sub >= 0).all():
        raise TerrainError(f"{what}: crop {crop} contains no water (all elevations >= 0)")
    if (sub >= 0).any():
        raise TerrainError(f"{what}: crop {crop} contains land ({int((sub >= 0).sum())} cells >= 0 m)")
    return sub


# ---------------------------------------------------------------------- building
def fractal_detail(
    shape: tuple[int, int], cell_m: float, rms_m: float, cfg: TerrainConfig, rng: np.random.Generator
) -> np.ndarray:
    """Band-limited k^-beta Gaussian field with RMS rms_m (spectral synthesis)."""
    if rms_m == 0:
        return np.zeros(shape)
    kn = np.fft.fftfreq(shape[0], d=cell_m)
    ke = np.fft.rfftfreq(shape[1], d=cell_m)
    k = np.hypot(kn[:, None], ke[None, :])
    lo, hi = sorted(cfg.fractal_wavelengths_m)
    band = (k >= 1.0 / hi) & (k <= 1.0 / lo)
    amp = np.zeros_like(k)
    amp[band] = k[band] ** (-cfg.fractal_beta / 2.0)
    spec = amp * (rng.standard_normal(k.shape) + 1j * rng.standard_normal(k.shape))
    field = np.fft.irfft2(spec, s=shape)
    std = field.std()
    return field * (rms_m / std) if std > 0 else field


_last_grid: tuple[tuple, np.ndarray, str] | None = None  # (key, depth, source) of the last grid_depth


def grid_depth(cfg: TerrainConfig, n: int) -> tuple[np.ndarray, str]:
    """The n x n terrain square (map SW corner at cfg.origin_*, cell_m apart) sampled from cfg.grid_path.

    The last result is kept: a process validates its config (which checks the grid) and then builds the
    terrain from the same grid, and a survey grid can be large."""
    global _last_grid
    try:
        st = Path(cfg.grid_path).stat()
        key = (str(Path(cfg.grid_path).resolve()), st.st_mtime_ns, st.st_size, cfg.grid_values, cfg.grid_origin_m,
               cfg.origin_north_m, cfg.origin_east_m, cfg.cell_m, cfg.size_m, n)  # fmt: skip
    except OSError:
        key = None  # missing: read_grid says so
    if key is not None and _last_grid is not None and _last_grid[0] == key:
        return _last_grid[1].copy(), _last_grid[2]
    depth, source = _sample_grid(cfg, n)
    if key is not None:
        _last_grid = (key, depth.copy(), source)
    return depth, source


def _sample_grid(cfg: TerrainConfig, n: int) -> tuple[np.ndarray, str]:
    grid = read_grid(cfg.grid_path)
    what = f"{grid.kind} {cfg.grid_path}"
    if grid.kind == "BAG" and cfg.grid_values != "elevation":
        raise TerrainError(f"{what}: a BAG holds elevation (positive up, by its specification); "
                           "leave terrain.grid_values = 'elevation'")  # fmt: skip
    x_origin, y_origin = cfg.map_origin_in_grid(grid.x0, grid.y0)
    xs = x_origin + cfg.origin_east_m + cfg.cell_m * np.arange(n)
    ys = y_origin + cfg.origin_north_m + cfg.cell_m * np.arange(n)
    (x_lo, x_hi), (y_lo, y_hi) = grid.x_extent, grid.y_extent
    tol = 1e-6 * max(grid.dx, grid.dy)
    if xs[0] < x_lo - tol or xs[-1] > x_hi + tol or ys[0] < y_lo - tol or ys[-1] > y_hi + tol:
        raise TerrainError(
            f"{what}: the {cfg.size_m:g} m terrain square spans easting {xs[0]:.1f}..{xs[-1]:.1f}, northing "
            f"{ys[0]:.1f}..{ys[-1]:.1f}; the grid's samples span {x_lo:.1f}..{x_hi:.1f}, {y_lo:.1f}..{y_hi:.1f} "
            "(move terrain.grid_origin_m or shrink terrain.size_m)"
        )
    rows = np.clip((ys - grid.y0) / grid.dy, 0.0, grid.values.shape[0] - 1)
    cols = np.clip((xs - grid.x0) / grid.dx, 0.0, grid.values.shape[1] - 1)
    # Only the cells under the square, in float64 (a survey grid may be far larger than the square)
    r0, c0 = int(rows[0]), int(cols[0])
    r1, c1 = min(int(rows[-1]) + 2, grid.values.shape[0]), min(int(cols[-1]) + 2, grid.values.shape[1])
    window = np.asarray(grid.values[r0:r1, c0:c1], dtype=np.float64)
    rr, cc = np.meshgrid(rows - r0, cols - c0, indexing="ij")
    stored = map_coordinates(window, [rr, cc], order=1, mode="nearest")  # bilinear; NaN spreads to neighbours
    depth = -stored if cfg.grid_values == "elevation" else stored
    if not np.isfinite(depth).all():
        raise TerrainError(f"{what}: {int((~np.isfinite(depth)).sum())} of the terrain square's {depth.size} cells "
                           "touch no-data cells")  # fmt: skip
    if (depth <= 0).any():
        sign = "elevation >= 0" if cfg.grid_values == "elevation" else "depth <= 0"
        raise TerrainError(f"{what}: the terrain square contains land ({int((depth <= 0).sum())} cells with {sign}; "
                           f"terrain.grid_values = {cfg.grid_values!r})")  # fmt: skip
    source = (f"{what} at true scale ({grid.dx:g} x {grid.dy:g} m cells), square SW corner at easting "
              f"{xs[0]:.1f}, northing {ys[0]:.1f}")  # fmt: skip
    return depth, source


def build_terrain(cfg: TerrainConfig, seed: int) -> Terrain:
    """The survey terrain described by cfg; raises TerrainError with one readable line."""
    n = int(round(cfg.size_m / cfg.cell_m)) + 1
    if cfg.source == "flat":
        depth = np.full((n, n), float(cfg.flat_depth_m))
        source = f"flat {cfg.flat_depth_m} m"
    elif cfg.source == "grid":
        depth, source = grid_depth(cfg, n)
    else:
        if cfg.source == "gebco":
            elev, what = load_gebco(cfg.gebco_path), f"GEBCO file {cfg.gebco_path}"
        else:
            elev, what = load_topobathy(), "matplotlib topobathy.npz"
        sub = -crop_water(elev, cfg.crop, what)  # depth, positive down
        # Scale: the crop's cells are stretched over size_m (km cells -> metres).
        rows = np.linspace(0, sub.shape[0] - 1, n)
        cols = np.linspace(0, sub.shape[1] - 1, n)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        relief = map_coordinates(sub, [rr, cc], order=3, mode="nearest")
        lo, hi = cfg.depth_range_m
        span = relief.max() - relief.min()
        depth = lo + (relief - relief.min()) * ((hi - lo) / span if span > 0 else 0.0)
        source = (
            f"{what}, crop {cfg.crop} scaled to {cfg.size_m:.0f} m, relief mapped to {lo:.0f}-{hi:.0f} m"
        )
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E77A1]))
    amplitude = cfg.fractal_rms_m()
    if cfg.source != "flat" and amplitude > 0:
        depth = depth + fractal_detail(depth.shape, cfg.cell_m, amplitude, cfg, rng)
        source += f", + fractal {amplitude} m RMS ({cfg.fractal_wavelengths_m[0]}-{cfg.fractal_wavelengths_m[1]} m)"
    depth = np.maximum(depth, 1.0)
    return Terrain(depth, cfg.cell_m, cfg.origin_north_m, cfg.origin_east_m, source)
