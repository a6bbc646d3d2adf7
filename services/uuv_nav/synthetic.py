"""Synthetic survey for tests and benchmarks (not used by the service).

A fractal seafloor, a kinematic lawn-mower trajectory and the UUV sensor streams
(AHRS with constant-rate yaw drift, DVL, depth, GNSS while surfaced, MBES fan
ray-cast on the seafloor) with known, seeded noise, as coopnav.v1 messages, plus
USBL fixes of the transponder with a known covariance.  Ground truth is kept so
tests can check the estimator against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coopnav.acoustic.usbl_fix import UsblFixPayload
from coopnav.geometry import euler_to_rot, rot_to_quat, set_quat, set_vec
from coopnav.profiles import profile
from coopnav.schemas import msgs
from coopnav.vehicles import UuvGeometry

from .lie import so3_exp


class FractalTerrain:
    """Band-limited fractal depth grid (positive down, m) with bilinear lookup."""

    def __init__(self, rng: np.random.Generator, size_m=800.0, res_m=1.0, mean_depth_m=40.0, relief_m=4.0, beta=3.2):
        n = int(size_m / res_m)
        kx = np.fft.fftfreq(n, d=res_m)
        k = np.hypot(*np.meshgrid(kx, kx, indexing="ij"))
        k[0, 0] = 1.0
        spectrum = (rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))) * k ** (-beta / 2)
        spectrum[0, 0] = 0.0
        spectrum[k > 0.25] = 0.0  # nothing below 4 m wavelength
        h = np.real(np.fft.ifft2(spectrum))
        h = (h - h.mean()) / h.std() * relief_m
        self.grid = mean_depth_m + h
        self.res = res_m
        self.origin = -size_m / 2  # grid covers [-size/2, size/2) in x and y
        self.n = n

    def depth(self, x, y):
        gx = (np.asarray(x) - self.origin) / self.res
        gy = (np.asarray(y) - self.origin) / self.res
        # np.minimum/np.maximum rather than np.clip: the same values, without clip's overhead on small arrays
        i0 = np.minimum(np.maximum(np.floor(gx).astype(int), 0), self.n - 2)
        j0 = np.minimum(np.maximum(np.floor(gy).astype(int), 0), self.n - 2)
        fx = np.minimum(np.maximum(gx - i0, 0.0), 1.0)
        fy = np.minimum(np.maximum(gy - j0, 0.0), 1.0)
        g = self.grid
        return (
            g[i0, j0] * (1 - fx) * (1 - fy)
            + g[i0 + 1, j0] * fx * (1 - fy)
            + g[i0, j0 + 1] * (1 - fx) * fy
            + g[i0 + 1, j0 + 1] * fx * fy
        )

    def raycast(self, origin, dirs, max_range):
        """Slant range along each unit direction to the seafloor (fixed-point iteration)."""
        r = np.full(len(dirs), 20.0)
        for _ in range(12):
            p = origin + r[:, None] * dirs
            r = np.minimum(np.maximum((self.depth(p[:, 0], p[:, 1]) - origin[2]) / np.maximum(dirs[:, 2], 1e-3), 0.0),
                           2 * max_range)
        r[r > max_range] = np.nan
        return r


@dataclass
class Survey:
    t_ns: np.ndarray  # truth times
    p: np.ndarray  # (N, 3) body origin in map
    R: np.ndarray  # (N, 3, 3) body -> map
    v_body: np.ndarray
    w_body: np.ndarray
    messages: list = field(default_factory=list)  # (key, msg) sorted by sample time
    fixes: list = field(default_factory=list)  # UsblFixPayload at their measurement times
    yaw_drift_rps: float = 0.0

    def truth_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        i = int(np.clip(np.searchsorted(self.t_ns, t_ns), 0, len(self.t_ns) - 1))
        return self.p[i], self.R[i]


def _header(msg, t_ns: int, frame: str) -> None:
    msg.header.stamp_ns = t_ns
    msg.header.sample_ns = t_ns
    msg.header.frame_id = frame


def _euler_to_rots(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) of euler_to_rot, the same arithmetic element by element (bit for bit), built in one array."""
    rows = []
    for r, p, y in zip(roll.tolist(), pitch.tolist(), yaw.tolist(), strict=True):
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        rows.append((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
                     sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
                     -sp, cp * sr, cp * cr))  # fmt: skip
    return np.array(rows, dtype=float).reshape(-1, 3, 3)


def _step_logs(R: np.ndarray) -> np.ndarray:
    """so3_log(R[i]^T R[i+1]) for every i, in one pass (each step turns far less than pi)."""
    M = np.einsum("nlj,nlk->njk", R[:-1], R[1:])
    a = np.arccos(np.clip((M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2] - 1.0) / 2.0, -1.0, 1.0))
    if np.any(np.pi - a < 1e-6):
        raise ValueError("a step of the trajectory turns by about pi")
    small = a < 1e-7
    k = np.where(small, 0.5, a / (2 * np.sin(np.where(small, 1.0, a))))
    return k[:, None] * np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)


def lawnmower(duration_s, dt=0.01, speed=1.0, leg_s=120.0, turn_s=40.0, depth_m=20.0, surface_s=20.0, dive_s=30.0):
    """Kinematic lawn-mower: legs along north joined by 180-degree turns, small roll/pitch wobble."""
    n = int(duration_s / dt) + 1
    t = np.arange(n) * dt
    period = leg_s + turn_s
    phase = t % period
    leg = np.floor(t / period).astype(int)
    turning = phase > leg_s
    sign = np.where(leg % 2 == 0, 1.0, -1.0)
    yaw_rate = np.where(turning, sign * math.pi / turn_s, 0.0)
    yaw = np.concatenate([[0.0], np.cumsum(yaw_rate[:-1]) * dt])
    roll = 0.02 * np.sin(2 * math.pi * t / 17.0)
    pitch = 0.015 * np.sin(2 * math.pi * t / 23.0)
    z = 0.5 * (1 - np.cos(math.pi * np.clip((t - surface_s) / dive_s, 0, 1))) * depth_m  # smooth dive
    vz = np.gradient(z, dt)
    vmap = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), vz], axis=1)
    p = np.concatenate([[np.zeros(3)], np.cumsum(vmap[:-1] * dt, axis=0)])
    p[:, 2] = z
    R = _euler_to_rots(roll, pitch, yaw)
    v_body = np.einsum("nji,nj->ni", R, vmap)
    w_body = np.zeros((n, 3))
    w_body[:-1] = _step_logs(R) / dt
    w_body[-1] = w_body[-2]
    a_map = np.gradient(vmap, dt, axis=0)
    return (np.round(t * 1e9).astype(np.int64), p, R, v_body, w_body, a_map)


def generate(
    duration_s=300.0,
    seed=1,
    sensor_profile="high-cost",
    terrain: FractalTerrain | None = None,
    geometry: UuvGeometry | None = None,
    dvl_loss=(),  # (t0_s, t1_s) windows without bottom lock
    usbl_period_s=1.0,
    usbl_std_m=(0.3, 0.3, 0.2),
    mbes=True,
    mbes_beams=256,
    terrain_size_m=800.0,
    current_mps: tuple[float, float] | None = None,  # a constant current (map north, east): DVL water track
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0),  # a constant accelerometer bias (body frame)
    **traj,
) -> Survey:
    rng = np.random.default_rng(seed)
    water_rng = np.random.default_rng(seed + 2000)  # its own stream: the other samples are the same without it
    prof = profile(sensor_profile)
    geo = geometry or UuvGeometry()
    terrain = terrain or (FractalTerrain(np.random.default_rng(seed + 1000), size_m=terrain_size_m) if mbes else None)
    t_ns, p, R, v_b, w_b, a_map = lawnmower(duration_s, **traj)
    dt = (t_ns[1] - t_ns[0]) * 1e-9
    survey = Survey(t_ns, p, R, v_b, w_b)
    drift = prof.ahrs.yaw_drift_rps * (1 if rng.random() < 0.5 else -1)
    survey.yaw_drift_rps = drift
    step = lambda hz: max(1, int(round(1 / (hz * dt))))  # noqa: E731
    ahrs_every, dvl_every, gnss_every = step(20), step(5), step(1)
    usbl_every = step(1 / usbl_period_s) if usbl_period_s else 0
    R_d, r_d = euler_to_rot(*geo.dvl.rpy_rad), np.array(geo.dvl.position_m)
    R_mb, r_mb = euler_to_rot(*geo.mbes.rpy_rad), np.array(geo.mbes.position_m)
    beams = np.linspace(-math.radians(60), math.radians(60), mbes_beams)
    dvl_lever_v = np.cross(w_b, r_d)  # w x r at the DVL head, every step at once
    out = []
    for i in range(0, len(t_ns)):
        t = int(t_ns[i])
        Ri, pi = R[i], p[i]
        if i % ahrs_every == 0:
            m = msgs.AhrsSample()
            _header(m, t, "uuv/ahrs")
            yaw_off = drift * t * 1e-9
            c, s = math.cos(yaw_off), math.sin(yaw_off)
            Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            R_meas = Rz @ Ri @ so3_exp(rng.normal(0, prof.ahrs.orientation_std_rad, 3))
            set_quat(m.orientation, rot_to_quat(R_meas))
            set_vec(m.angular_velocity, w_b[i] + rng.normal(0, prof.ahrs.angular_velocity_std_rps, 3))
            f = Ri.T @ (a_map[i] - np.array([0, 0, 9.81])) + accel_bias_mps2
            set_vec(m.linear_acceleration, f + rng.normal(0, prof.ahrs.linear_acceleration_std_mps2, 3))
            m.orientation_std_rad = prof.ahrs.orientation_std_rad
            m.angular_velocity_std = prof.ahrs.angular_velocity_std_rps
            m.linear_acceleration_std = prof.ahrs.linear_acceleration_std_mps2
            out.append(("uuv/sensors/ahrs", m))
        if i % dvl_every == 0:
            ts = t * 1e-9
            m = msgs.DvlSample()
            _header(m, t, "uuv/dvl")
            lost = any(a <= ts < b for a, b in dvl_loss)
            m.bottom_lock = not lost
            v_true = R_d.T @ (v_b[i] + dvl_lever_v[i])
            sd = math.hypot(prof.dvl.velocity_percent / 100 * np.linalg.norm(v_true), prof.dvl.velocity_std_mps)
            m.velocity_std_mps = sd
            if lost:
                set_vec(m.velocity, [math.nan] * 3)
                m.altitude_m = math.nan
            else:
                set_vec(m.velocity, v_true + rng.normal(0, sd, 3))
                m.altitude_m = 20.0
            if current_mps is not None:
                v_water = v_true - R_d.T @ (Ri.T @ np.array([current_mps[0], current_mps[1], 0.0]))
                sw = math.hypot(prof.dvl.water_track_percent / 100 * np.linalg.norm(v_water), prof.dvl.water_track_std_mps)
                m.water_track, m.water_velocity_std_mps = True, sw
                set_vec(m.water_velocity, v_water + water_rng.normal(0, sw, 3))
            out.append(("uuv/sensors/dvl", m))
            m = msgs.DepthSample()
            _header(m, t, "uuv/depth")
            m.depth_m = pi[2] + (Ri @ np.array(geo.depth.position_m))[2] + rng.normal(0, prof.depth.depth_std_m)
            m.std_m = prof.depth.depth_std_m
            out.append(("uuv/sensors/depth", m))
            if mbes and pi[2] > 2.0:
                o = pi + Ri @ r_mb
                dirs = np.stack([np.zeros_like(beams), np.sin(beams), np.cos(beams)], 1) @ (Ri @ R_mb).T
                rng_m = terrain.raycast(o, dirs, 120.0) + rng.normal(0, 0.05, len(beams))
                m = msgs.MbesPing()
                _header(m, t, "uuv/mbes")
                m.beam_angles_rad.extend((beams + rng.normal(0, 0.001, len(beams))).tolist())
                m.ranges_m.extend(rng_m.tolist())
                m.max_range_m, m.range_std_m, m.angle_std_rad = 120.0, 0.05, 0.001
                out.append(("uuv/sensors/mbes", m))
        if i % gnss_every == 0:
            m = msgs.GnssFix()
            _header(m, t, "uuv/gnss")
            m.valid = bool(pi[2] < 0.3)
            if m.valid:
                ant = pi + Ri @ np.array(geo.gnss.position_m)
                set_vec(m.position_map, ant + np.r_[rng.normal(0, prof.gnss.position_std_m, 2), 0])
                m.horizontal_std_m = prof.gnss.position_std_m
            out.append(("uuv/sensors/gnss", m))
        if usbl_every and i % usbl_every == 0 and i > 0:
            cov = np.diag(np.square(usbl_std_m))
            tp = pi + Ri @ np.array(geo.usbl_transponder.position_m)
            survey.fixes.append(UsblFixPayload(t, len(survey.fixes), tp + rng.multivariate_normal(np.zeros(3), cov), cov))
    survey.messages = out
    return survey


def swath_submap(terrain: FractalTerrain, rng: np.random.Generator, start_xy, heading_rad, length_m=60.0,
                 altitude_m=20.0, ping_spacing_m=0.2, range_std_m=0.05, beams=256, half_angle_deg=55.0):
    """Points (keyframe frame) and true keyframe pose of a straight swath, as a SubmapBuilder would make them."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    n = int(length_m / ping_spacing_m)
    a = np.linspace(-math.radians(half_angle_deg), math.radians(half_angle_deg), beams)
    pts = []
    for k in range(n):
        xy = np.asarray(start_xy) + k * ping_spacing_m * np.array([c, s])
        z = float(terrain.depth(xy[0], xy[1])) - altitude_m
        o = np.array([xy[0], xy[1], z])
        R = euler_to_rot(0.0, 0.0, heading_rad)
        dirs = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], 1) @ R.T
        r = terrain.raycast(o, dirs, 150.0) + rng.normal(0, range_std_m, beams)
        ok = np.isfinite(r)
        pts.append(o + r[ok, None] * dirs[ok])
    end = np.asarray(start_xy) + n * ping_spacing_m * np.array([c, s])
    T = np.eye(4)
    T[:3, :3] = euler_to_rot(0.0, 0.0, heading_rad)
    T[:3, 3] = [end[0], end[1], float(terrain.depth(end[0], end[1])) - altitude_m]
    P = np.concatenate(pts)
    return (P - T[:3, 3]) @ T[:3, :3], T
