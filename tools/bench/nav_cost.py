"""CPU cost of uuv_nav's NavCore per simulated second, per method, from a recording.

    /work/venv/bin/python tools/bench/nav_cost.py RUN.mcap [--methods ins,terrain,coop] [--repeat 3]
        [--profile coop] [--dump OUT.npz] [--against REF.npz]

The recording's UUV sensor streams (uuv/sensors/*) and link deliveries (uuv/link/rx) are
decoded first (not timed), then fed to NavCore(NavConfig(method=M)).handle in log-time
order, exactly as the service's handlers would; CPU is time.process_time() around the
handle calls only (best of --repeat runs: the machine is shared).  --dump writes every
numeric output (poses, covariances, keyframe trajectories, loop-closure and USBL events)
to an .npz; --against compares this run's outputs with such a file (max abs difference per
topic), so an optimisation can be checked for unchanged results.  --package imports NavCore
from another copy of the service (e.g. a checkout of an older commit on PYTHONPATH).
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import pstats
import time

import numpy as np

from coopnav.recording import iter_records
from services.uuv_nav.messages import INPUTS


def load(path: str) -> list[tuple[str, object, int]]:
    return [(INPUTS[r.key], r.decode(), r.log_time_ns) for r in iter_records(path, set(INPUTS))]


def _pose(p) -> list[float]:
    return [p.position.x, p.position.y, p.position.z, p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z]


def numbers(topic: str, m) -> list[float] | None:
    """The numeric content of one output message (None: visualisation only)."""
    kind = topic.split("/", 3)[3]
    if kind == "pose":
        return [m.header.sample_ns * 1e-9, *_pose(m.pose), *m.covariance, m.velocity_body.x, m.velocity_body.y,
                m.velocity_body.z, m.angular_velocity_body.x, m.angular_velocity_body.y, m.angular_velocity_body.z]
    if kind == "keyframes":
        out = [len(m.keyframes), m.loop_closures, m.usbl_factors]
        for kf in m.keyframes:
            out += [kf.index, kf.stamp_ns * 1e-9, *_pose(kf.pose), *_pose(kf.ins_pose), *kf.position_covariance]
        return out
    if kind == "loop_closures":
        return [m.source_index, m.target_index, float(m.accepted), m.overlap, m.residual_m, m.prior_mahalanobis,
                *_pose(m.correction), *m.information]
    if kind == "usbl_factors":
        return [m.measured_ns * 1e-9, m.ping_id, float(m.status == "used"), m.mahalanobis, m.latency_s]
    if kind == "submaps":
        return [m.index, m.keyframe_ns * 1e-9, m.num_points, m.centroid.x, m.centroid.y, m.centroid.z,
                *_pose(m.keyframe_pose)]
    return None


def run(records, method: str, package: str, collect: bool, profile: bool = False):
    core_mod = importlib.import_module(f"{package}.core")
    cfg_mod = importlib.import_module(f"{package}.config")
    core = core_mod.NavCore(cfg_mod.NavConfig(method=method))
    outs: list[list] = []
    prof = cProfile.Profile() if profile else None
    t0 = time.process_time()
    if prof:
        prof.enable()
    for kind, msg, t_ns in records:
        out = core.handle(kind, msg, t_ns)
        if collect:
            outs.append(out)
    outs.append(core.flush())
    if prof:
        prof.disable()
    cpu = time.process_time() - t0
    if prof:
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    return cpu, core, outs


def flatten(outs) -> dict[str, np.ndarray]:
    per: dict[str, list] = {}
    for out in outs:
        for topic, m in out:
            v = numbers(topic, m)
            if v is not None:
                per.setdefault(topic.split("/", 3)[3], []).append(np.asarray(v, dtype=float))
    # Keyframe trajectories grow: pad rows to one width.
    res = {}
    for k, rows in per.items():
        w = max(len(r) for r in rows)
        res[k] = np.array([np.pad(r, (0, w - len(r)), constant_values=np.nan) for r in rows])
    return res


def compare(mine: dict[str, np.ndarray], ref: dict[str, np.ndarray], method: str) -> None:
    for k in sorted(set(mine) | set(ref)):
        a, b = mine.get(k), ref.get(k)
        if a is None or b is None or a.shape != b.shape:
            print(f"  {method}/{k}: DIFFERENT SHAPE {None if a is None else a.shape} vs {None if b is None else b.shape}")
            continue
        same_nan = np.array_equal(np.isnan(a), np.isnan(b))
        d = np.nanmax(np.abs(a - b)) if a.size else 0.0
        scale = np.nanmax(np.abs(b)) if b.size else 0.0
        print(f"  {method}/{k}: {len(a)} msgs, max |diff| {d:.3g} (max |value| {scale:.3g}){'' if same_nan else ' NaN MISMATCH'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("recording")
    ap.add_argument("--methods", default="ins,terrain,coop")
    ap.add_argument("--repeat", type=int, default=1, help="best of N timed runs")
    ap.add_argument("--profile", default="", help="cProfile this method (one extra run)")
    ap.add_argument("--dump", default="", help="write outputs to this .npz")
    ap.add_argument("--against", default="", help="compare outputs with this .npz")
    ap.add_argument("--package", default="services.uuv_nav")
    a = ap.parse_args()
    records = load(a.recording)
    sim_s = (records[-1][2] - records[0][2]) * 1e-9 if records else 0.0
    counts: dict[str, int] = {}
    for kind, _, _ in records:
        counts[kind] = counts.get(kind, 0) + 1
    print(f"{a.recording}: {sim_s:.1f} s of sim time, inputs {counts}")
    dumped, ref = {}, dict(np.load(a.against)) if a.against else {}
    print("| method | CPU (s) | CPU per sim second (ms/s) | keyframes | outputs |")
    print("|---|---|---|---|---|")
    for method in a.methods.split(","):
        best, core, outs = None, None, None
        for i in range(max(1, a.repeat)):
            cpu, core_i, outs_i = run(records, method, a.package, collect=i == 0)
            if i == 0:
                core, outs = core_i, outs_i
            best = cpu if best is None else min(best, cpu)
        n_out = sum(len(o) for o in outs)
        print(f"| {method} | {best:.3f} | {best / sim_s * 1e3:.2f} | {len(core.keyframes)} | {n_out} |", flush=True)
        flat = flatten(outs)
        dumped.update({f"{method}/{k}": v for k, v in flat.items()})
        if ref:
            compare(flat, {k.split("/", 1)[1]: v for k, v in ref.items() if k.startswith(method + "/")}, method)
        if a.profile == method:
            run(records, method, a.package, collect=False, profile=True)
    if a.dump:
        np.savez_compressed(a.dump, **dumped)


if __name__ == "__main__":
    main()
