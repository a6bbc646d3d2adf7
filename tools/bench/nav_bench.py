"""uuv_nav benchmarks: registration backends, per-keyframe cost, flat cost at 570 keyframes, latency.

    /work/venv/bin/python tools/bench/nav_bench.py [--quick]

Prints tables; numbers are wall time on this machine (shared 2 cores: expect noise).
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc

import numpy as np

from services.uuv_nav import synthetic
from services.uuv_nav.config import GraphConfig, NavConfig, RegistrationConfig
from services.uuv_nav.core import NavCore
from services.uuv_nav.graph import PoseGraph
from services.uuv_nav.lie import inv, pose, so3_exp, so3_log
from services.uuv_nav.registration import Registrar
from services.uuv_nav.submaps import Submap, voxel_filter


def _submap(i, terrain, rng, start, heading):
    P, T = synthetic.swath_submap(terrain, rng, start, heading)
    P = voxel_filter(P, 0.5)
    return Submap(i, 0, 0, P.astype(np.float32), P.mean(0), len(P), 0), T


def bench_backends(pairs: int):
    rng = np.random.default_rng(42)
    cases = []
    for k in range(pairs):
        terr = synthetic.FractalTerrain(np.random.default_rng(100 + k), size_m=400, relief_m=rng.uniform(1.5, 6.0))
        lateral = rng.uniform(15, 30)  # 30-65 % swath overlap
        A, TA = _submap(0, terr, rng, (-30, 0), 0.0)
        B, TB = _submap(5, terr, rng, (30, lateral), math.pi)
        off = pose(so3_exp([0, 0, math.radians(rng.uniform(-4, 4))]), np.r_[rng.uniform(-2, 2, 2), rng.uniform(-0.3, 0.3)])
        cases.append((A, B, inv(TA) @ TB, off))
    print(f"\n## Registration backends ({pairs} simulated submap pairs, prior off by up to 2.8 m / 4 deg)")
    print("| backend | transl. err median (m) | max (m) | rot. err median (deg) | max (deg) | accepted | time median (ms) |")
    print("|---|---|---|---|---|---|---|")
    for backend in ("gicp", "kiss_icp"):
        reg = Registrar(RegistrationConfig(backend=backend))
        et, er, ms, acc = [], [], [], 0
        for A, B, T_true, off in cases:
            reg.forget(A.index)
            reg.forget(B.index)
            t0 = time.perf_counter()
            a = reg.register(A, B, T_true @ off)
            ms.append((time.perf_counter() - t0) * 1e3)
            reg.decide(a, T_true @ off, np.diag([1e-3] * 3 + [4.0] * 3), A.num_points, B.num_points, 100)
            acc += a.accepted
            d = inv(T_true) @ a.T
            et.append(np.linalg.norm(d[:3, 3]))
            er.append(math.degrees(np.linalg.norm(so3_log(d[:3, :3]))))
        print(f"| {backend} | {np.median(et):.3f} | {np.max(et):.3f} | {np.median(er):.3f} | {np.max(er):.3f} | "
              f"{acc}/{len(cases)} | {np.median(ms):.1f} |")


def bench_core(duration_s: float, methods=("terrain", "coop"), memory=False):
    s = synthetic.generate(duration_s=duration_s, seed=3, sensor_profile="low-cost", leg_s=150, turn_s=40)
    for method in methods:
        core = NavCore(NavConfig.model_validate({"sensor_profile": "low-cost", "method": method}))
        fixes = list(s.fixes)
        lat, kf_ms, fi = [], [], 0
        if memory:
            tracemalloc.start()
        for key, m in s.messages:
            kind = key.rsplit("/", 1)[1]
            t = m.header.sample_ns
            while method == "coop" and fi < len(fixes) and fixes[fi].sample_ns + 200_000_000 <= t:
                core.add_fix(fixes[fi], t, [])
                fi += 1
            t0 = time.perf_counter()
            out = core.handle(kind, m, t)
            dt = (time.perf_counter() - t0) * 1e3
            if any(k.endswith("/submaps") for k, _ in out):
                kf_ms.append(core.last_keyframe_ms)
            elif any(k.endswith("/pose") for k, _ in out):
                lat.append(dt)
        cur, peak = tracemalloc.get_traced_memory() if memory else (0, 0)
        tracemalloc.stop()
        loops = core.all_counters().get("loop:accepted", 0)
        print(f"\n## NavCore {method}, {duration_s:.0f} s low-cost survey ({len(core.keyframes)} keyframes, {loops} loop closures)")
        print(f"per-keyframe cost (submap close + registration of all candidates + iSAM2): median {np.median(kf_ms):.1f} ms, "
              f"max {np.max(kf_ms):.1f} ms")
        print(f"sensor->pose latency (AHRS in -> NavPose out, wall): p50 {np.percentile(lat, 50):.3f} ms, "
              f"p99 {np.percentile(lat, 99):.3f} ms; + merge horizon ~0.2 s of sim time")
        if memory:
            print(f"python heap (tracemalloc): current {cur / 1e6:.1f} MB, peak {peak / 1e6:.1f} MB")


def bench_flat_graph(n_keyframes: int):
    """Synthetic long mission: 60 s keyframes with AHRS heading factors, USBL fix nodes every 10 s, a loop closure
    every 5 keyframes."""
    S = 1_000_000_000
    g = PoseGraph(GraphConfig(), RegistrationConfig(), np.array([-0.2, 0.0, -0.13]))

    def truth(t):
        u = t / S
        return pose(so3_exp([0, 0, 0.001 * u]), [u, 20 * math.sin(u / 300), 20.0])

    def odo(t1, t2):
        dt = (t2 - t1) / S
        return inv(truth(t1)) @ truth(t2), np.diag([1e-8 * dt] * 3 + [1e-4 * dt] * 3)

    g.initialize(0, truth(0), np.diag([1e-8] * 3 + [1e-4] * 3), ahrs_offset=(0.0, 0.0, 2e-3, 1.5e-4))
    rng = np.random.default_rng(0)
    costs = []
    for k in range(1, n_keyframes + 1):
        t0 = time.perf_counter()
        R = truth(k * 60 * S)[:3, :3]  # AHRS yaw with the low-cost drift (1.5e-4 rad/s) and noise (2e-3 rad)
        yaw = math.atan2(R[1, 0], R[0, 0]) + 1.5e-4 * k * 60 + rng.normal(0, 2e-3)
        g.add_keyframe(k, k * 60 * S, odo, ahrs_yaw=(yaw, 2e-3))
        if k > 5 and k % 5 == 0:
            j = k - 5
            g.add_loop_closure(j, k, inv(truth(j * 60 * S)) @ truth(k * 60 * S), np.diag([1e4] * 3 + [1e2] * 3))
        for f in range(1, 6):
            tf = (k - 1) * 60 * S + f * 10 * S
            T = truth(tf)
            g.add_usbl_fix(tf, k * 10 + f, T[:3, :3] @ g.lever + T[:3, 3] + rng.normal(0, 0.1, 3), np.eye(3) * 0.01,
                           tf + S, odo, 0)
        costs.append((time.perf_counter() - t0) * 1e3)
    c = np.array(costs)
    print(f"\n## Flat cost: synthetic {n_keyframes}-keyframe graph (+{g.n_usbl_nodes} USBL nodes, {g.n_loops} loops)")
    for lo, hi in ((1, 50), (n_keyframes // 2 - 25, n_keyframes // 2 + 25), (n_keyframes - 50, n_keyframes)):
        print(f"keyframes {lo}-{hi}: graph work per keyframe median {np.median(c[lo:hi]):.2f} ms, "
              f"max {np.max(c[lo:hi]):.2f} ms")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    bench_backends(4 if a.quick else 10)
    bench_core(400 if a.quick else 900)
    bench_core(400, methods=("coop",), memory=True)  # tracemalloc slows everything: separate pass
    bench_flat_graph(120 if a.quick else 570)


if __name__ == "__main__":
    main()
