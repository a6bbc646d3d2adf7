"""Synthetic recordings in the real recording format (for tests, benchmarks and demos).

A UUV flies a lawn-mower at constant depth over a smooth seafloor; each method's
keyframes are the truth plus an error that grows along the mission (INS drift,
smaller for terrain, bounded for coop). Every message goes through
RecordingWriter exactly as the recorder writes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

from coopnav.analysis.pointcloud import encode_cloud
from coopnav.geometry import euler_to_quat, quat_to_rot, rot_to_quat, set_quat, set_vec
from coopnav.recording import RecordingWriter
from coopnav.schemas import msgs

NS = 1_000_000_000


def seafloor_depth(north, east):
    return 60.0 + 5.0 * np.sin(np.asarray(north) / 40.0) + 3.0 * np.cos(np.asarray(east) / 25.0)


@dataclass
class SyntheticRun:
    duration_s: float = 600.0
    speed_mps: float = 1.0
    leg_m: float = 150.0
    spacing_m: float = 40.0
    depth_m: float = 40.0
    truth_hz: float = 10.0
    keyframe_s: float = 60.0
    drift: dict[str, float] = field(default_factory=lambda: {"ins": 0.01, "terrain": 0.005, "coop": 0.0})
    coop_noise_m: float = 0.3
    pose_std_m: float = 0.0  # > 0: each NavPose carries this 1-sigma on every position axis (its covariance)
    coop_owtt_ranges_per_keyframe: int = 0  # > 0: coop's trajectory counts this many OWTT ranges per keyframe
    sensor_profile: str = "high-cost"
    mbes_hz: float = 1.0  # multibeam pings (64 beams over +-60 deg onto seafloor_depth), 1 Hz; 0: none
    loop_error_m: float = 0.1  # each loop closure's measured relative pose: the true one this far off along x
    loop_std_m: float = 0.1  # the translation 1-sigma its information claims (NEES (loop_error_m / this)^2)
    seed: int = 1

    def true_relative(self, t_target: float, t_source: float) -> np.ndarray:
        """The true T_target_source between the body poses at two times (4x4)."""
        (p_target, p_source), (yaw_target, yaw_source) = self.truth_at(np.array([t_target, t_source]))
        T = []
        for p, yaw in ((p_target, yaw_target), (p_source, yaw_source)):
            M = np.eye(4)
            M[:3, :3], M[:3, 3] = quat_to_rot(euler_to_quat(0.0, 0.0, float(yaw))), p
            T.append(M)
        return np.linalg.inv(T[0]) @ T[1]

    def truth_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (N,3) and yaw (N,) of a lawn-mower: legs north, then a shift east."""
        s = np.asarray(t, float) * self.speed_mps
        period = self.leg_m + self.spacing_m
        k, r = np.floor_divide(s, period), np.mod(s, period)
        on_leg = r < self.leg_m
        going_north = (k % 2) == 0
        along = np.where(on_leg, r, self.leg_m)
        north = np.where(going_north, along, self.leg_m - along)
        east = k * self.spacing_m + np.where(on_leg, 0.0, r - self.leg_m)
        yaw = np.where(on_leg, np.where(going_north, 0.0, math.pi), math.pi / 2)
        return np.column_stack([north, east, np.full_like(north, self.depth_m)]), yaw

    def estimate_at(self, method: str, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        p, _ = self.truth_at(t)
        d = np.asarray(t) * self.speed_mps
        k = self.drift.get(method, 0.0)
        err = np.column_stack([k * d, 0.5 * k * d, 0.1 * k * d])
        if method == "coop":
            err = err + rng.normal(0.0, self.coop_noise_m, size=p.shape) * [1, 1, 0]
        return p + err

    def scenario_toml(self) -> str:
        return (
            f'[scenario]\nname = "synthetic"\nseed = {self.seed}\nduration_s = {self.duration_s}\n'
            f'sensor_profile = "{self.sensor_profile}"\nlink_profile = "ideal"\n'
        )


def _pose(msg_pose, p, yaw) -> None:
    set_vec(msg_pose.position, p)
    set_quat(msg_pose.orientation, euler_to_quat(0.0, 0.0, float(yaw)))


def _truth_series():
    m = msgs.GroundTruthSeries(vehicle="uuv")
    m.header.frame_id = "map"
    return m


def write_synthetic(
    stream: BinaryIO,
    run: SyntheticRun,
    methods=("ins", "terrain", "coop"),
    finish: bool = True,
    chunk_size: int = 16 * 1024,
) -> dict[str, np.ndarray]:
    """Write a recording; returns the keyframe positions written per method (for checks)."""
    rng = np.random.default_rng(run.seed)
    w = RecordingWriter(stream, chunk_size=chunk_size)
    w.metadata("scenario", {"name": "synthetic", "toml": run.scenario_toml()})
    g = msgs.TerrainGrid(
        rows=60, cols=80, cell_size_m=5.0, origin_north_m=-50.0, origin_east_m=-50.0, source="synthetic"
    )
    nn, ee = np.meshgrid(-50.0 + 5.0 * np.arange(60), -50.0 + 5.0 * np.arange(80), indexing="ij")
    g.depth_m.extend(seafloor_depth(nn, ee).ravel().tolist())
    g.header.stamp_ns = 0
    w.write_msg("sim/terrain", g)
    kf_t = np.arange(0.0, run.duration_s + 1e-9, run.keyframe_s)
    written = {m: run.estimate_at(m, kf_t, rng) for m in methods}
    gt_t = np.arange(0.0, run.duration_s + 1e-9, 1.0 / run.truth_hz)
    gt_p, gt_yaw = run.truth_at(gt_t)
    next_kf = 0
    gt = _truth_series()
    for t, p, yaw in zip(gt_t, gt_p, gt_yaw, strict=True):
        ns = int(round(t * NS))
        gt.sample_ns.append(ns)
        gt.position_m.extend(float(v) for v in p)
        gt.orientation_wxyz.extend(float(v) for v in euler_to_quat(0.0, 0.0, float(yaw)))
        gt.velocity_map_mps.extend((0.0, 0.0, 0.0))
        if int(round(t * 10)) % 10 == 0 or t == gt_t[-1]:  # 1 Hz (as the simulator's series, coarser)
            gt.header.stamp_ns = ns
            w.write_msg("sim/truth/uuv", gt)
            gt = _truth_series()
        if int(round(t * 10)) % 10 == 0:  # 1 Hz: link fates and online poses, the UUV's energy
            _link(w, ns, int(t), rng)
            _energy(w, ns)
        if run.mbes_hz > 0 and int(round(t * 10)) % max(int(round(10 / run.mbes_hz)), 1) == 0:
            _ping(w, p, ns)
        while next_kf < len(kf_t) and kf_t[next_kf] <= t + 1e-9:
            _keyframe_update(w, run, methods, written, kf_t, next_kf, ns)
            next_kf += 1
    if finish:
        w.finish()
    return written


def _energy(w: RecordingWriter, ns: int, propulsion_w: float = 80.0, hotel_w: float = 60.0) -> None:
    """The UUV's energy used by ns at a steady power (sim/energy/uuv)."""
    e = msgs.VehicleEnergy(vehicle="uuv", propulsion_power_w=propulsion_w, propulsion_energy_j=propulsion_w * ns / NS,
                           hotel_power_w=hotel_w, hotel_energy_j=hotel_w * ns / NS)  # fmt: skip
    e.header.stamp_ns = ns
    w.write_msg("sim/energy/uuv", e)


def _ping(w: RecordingWriter, p: np.ndarray, ns: int) -> None:
    """A level fan onto the seafloor straight below (its slope ignored: a few percent at most)."""
    angles = np.radians(np.linspace(-60.0, 60.0, 64))
    altitude = float(seafloor_depth(p[0], p[1])) - float(p[2])
    m = msgs.MbesPing(max_range_m=200.0, range_std_m=0.02, angle_std_rad=0.001)
    m.header.stamp_ns = m.header.sample_ns = ns
    m.header.frame_id = "uuv/mbes"
    m.beam_angles_rad.extend(angles.tolist())
    m.ranges_m.extend((altitude / np.cos(angles)).tolist())
    w.write_msg("uuv/sensors/mbes", m)


def _link(w: RecordingWriter, ns: int, seq: int, rng: np.random.Generator) -> None:
    delivered = bool(rng.random() > 0.2)
    delay = 0.1 + 0.05 * rng.random()
    lt = msgs.LinkTransmission(
        direction="usv_to_uuv",
        seq=seq,
        kind="usbl_fix",
        size_bytes=30,
        tx_ns=ns,
        rx_ns=ns + int(delay * NS) if delivered else 0,
        delivered=delivered,
        fate="delivered" if delivered else "lost_random",
        range_m=100.0,
        delay_s=delay if delivered else 0.0,
        propagation_s=100 / 1500,
    )
    lt.header.stamp_ns = ns
    w.write_msg("link/transmissions", lt)


def _keyframe_update(w, run: SyntheticRun, methods, written, kf_t, k: int, ns: int) -> None:
    _, yaw = run.truth_at(kf_t[: k + 1])
    for m in methods:
        traj = msgs.KeyframeTrajectory(method=m, loop_closures=k // 2 if m != "ins" else 0)
        if m == "coop":
            traj.owtt_ranges = k * run.coop_owtt_ranges_per_keyframe
        traj.header.stamp_ns, traj.header.frame_id = ns, "map"
        for i in range(k + 1):
            kf = traj.keyframes.add(index=i, stamp_ns=int(round(kf_t[i] * NS)))
            _pose(kf.pose, written[m][i], yaw[i])
            _pose(kf.ins_pose, run.estimate_at("ins", kf_t[i : i + 1], np.random.default_rng(0))[0], yaw[i])
        w.write_msg(f"uuv/nav/{m}/keyframes", traj)
        pose = msgs.NavPose(method=m)
        pose.header.stamp_ns = ns
        _pose(pose.pose, written[m][k], yaw[k])
        if run.pose_std_m > 0:
            pose.covariance.extend(np.diag([run.pose_std_m**2] * 3 + [1e-4] * 3).ravel().tolist())
        w.write_msg(f"uuv/nav/{m}/pose", pose)
        info = msgs.SubmapInfo(method=m, index=k, keyframe_ns=ns)
        info.header.stamp_ns = ns
        _pose(info.keyframe_pose, written[m][k], yaw[k])
        w.write_msg(f"uuv/nav/{m}/submaps", info)
        w.write(
            f"uuv/nav/{m}/viz/submap",
            "foxglove.PointCloud",
            _swath(run, written[m][k], yaw[k], kf_t[k], ns).encode(),
            ns,
        )
        if m != "ins" and k >= 2:
            ev = msgs.LoopClosureEvent(
                method=m,
                source_index=k,
                target_index=k - 2,
                accepted=k % 2 == 0,
                reason="accepted" if k % 2 == 0 else "low_overlap",
                backend="gicp",
            )
            T = run.true_relative(kf_t[k - 2], kf_t[k])
            set_vec(ev.correction.position, T[:3, 3] + T[:3, :3] @ [run.loop_error_m, 0.0, 0.0])
            set_quat(ev.correction.orientation, rot_to_quat(T[:3, :3]))
            ev.information.extend(np.diag([1e4] * 3 + [run.loop_std_m**-2] * 3).ravel().tolist())
            ev.header.stamp_ns = ns
            w.write_msg(f"uuv/nav/{m}/loop_closures", ev)
        if m == "coop":
            for ping in range(3):
                ue = msgs.UsblFactorEvent(
                    method=m,
                    measured_ns=max(0, ns - NS * ping),
                    ping_id=3 * k + ping,
                    status="gated" if ping == 2 else "used",
                    latency_s=0.2,
                )
                ue.header.stamp_ns = ns
                set_vec(ue.position, written[m][k])
                w.write_msg(f"uuv/nav/{m}/usbl_factors", ue)


def _swath(run: SyntheticRun, kf_pos: np.ndarray, yaw: float, t: float, ns: int):
    """A submap patch around the true position at t, seafloor points placed with the estimated keyframe."""
    true_p, _ = run.truth_at(np.array([t]))
    n, e = np.meshgrid(np.linspace(-40, 40, 41), np.linspace(-40, 40, 41), indexing="ij")
    north, east = true_p[0, 0] + n.ravel(), true_p[0, 1] + e.ravel()
    pts_true = np.column_stack([north, east, seafloor_depth(north, east)])
    # uuv_nav's form: points in the keyframe frame, the cloud pose = the keyframe pose (estimate)
    q = euler_to_quat(0.0, 0.0, float(yaw))
    local = (pts_true - true_p[0]) @ quat_to_rot(q)
    return encode_cloud(local, "map", ns, position=tuple(kf_pos), orientation=tuple(q))
