"""Acoustic link and USBL fix benchmarks: what each profile does to 1 Hz USBL fixes, and cost.

    /work/venv/bin/python tools/bench/bench_link.py [--fixes 3600]

Prints, per link profile and range: delivered %, mean / p95 delay and the share of
losses by fate for 30-byte fixes at 1 Hz; then the model's cost per packet and the
USBL fix computation's cost per fix.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from coopnav import geometry
from coopnav.profiles import profile
from coopnav.vehicles import UsvGeometry
from services.acoustic_link.core import LinkCore, Packet
from services.acoustic_link.params import PROFILES
from services.usv_usbl.core import Measurement, UsblCore
from services.usv_usbl.fixmodel import FixNoise, Mounts

S = 1_000_000_000


def profile_table(n: int) -> None:
    print(f"{'profile':8} {'range m':>7} {'delivered':>9} {'delay mean':>10} {'p95':>6}  losses")
    for name, params in PROFILES.items():
        for rng in (50.0, 150.0, 300.0):
            core = LinkCore(params, seed=1, range_fn=lambda t, r=rng: r)
            for i in range(n):
                core.submit("usv_to_uuv", Packet(i, "usbl_fix", 30, i * S))
            deliveries, records = core.advance((n + 100) * S)
            delays = np.array([(d.rx_ns - d.packet.tx_ns) / 1e9 for d in deliveries if not d.duplicate])
            fates = Counter(r.fate for r in records if r.fate not in ("delivered", "duplicate"))
            share = ", ".join(f"{k} {v / n:.1%}" for k, v in sorted(fates.items())) or "-"
            print(
                f"{name:8} {rng:7.0f} {len(delays) / n:9.1%} {delays.mean():9.3f}s {np.percentile(delays, 95):5.2f}s  {share}"
            )


def model_cost(n: int) -> None:
    core = LinkCore(PROFILES["harsh"], seed=1, range_fn=lambda t: 150.0)
    t0 = time.perf_counter()
    for i in range(n):
        core.submit("usv_to_uuv", Packet(i, "x", 30, i * S))
        core.advance(i * S)
    dt = time.perf_counter() - t0
    print(f"link model (harsh): {dt / n * 1e6:.1f} us per packet")


def fix_cost(n: int) -> None:
    g = UsvGeometry()
    mounts = Mounts(
        np.array(g.usbl_transceiver.position_m),
        geometry.euler_to_rot(*g.usbl_transceiver.rpy_rad),
        np.array(g.gnss.position_m),
    )
    p = profile("low-cost")
    noise = FixNoise(
        p.usbl.range_std_m,
        p.usbl.horizontal_angle_std_rad,
        p.usbl.vertical_angle_std_rad,
        p.gnss.position_std_m,
        p.gnss.position_std_m,
        (p.ahrs.orientation_std_rad,) * 3,
    )
    core = UsblCore(mounts, noise)
    q = geometry.euler_to_quat(0.02, 0.01, 0.5)
    fixes, t_fix = 0, 0.0
    for i in range(n):  # one second: 10 AHRS, 5 GNSS samples, then one ping
        for k in range(10):
            core.add_ahrs(i * S + k * S // 10, q)
        for k in range(5):
            core.add_gnss(i * S + k * S // 5, [i + k * 0.2, 0.0, -1.2])
        t0 = time.perf_counter()
        core.add_measurement(Measurement(i, i * S + S // 3, 120.0, 0.3, 0.8))
        fixes += len(core.poll(i * S + S))
        t_fix += time.perf_counter() - t0
    print(
        f"usbl fix (interpolation + position + covariance): {t_fix / fixes * 1e6:.1f} us per fix ({fixes} fixes)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fixes", type=int, default=3600)
    args = ap.parse_args()
    profile_table(args.fixes)
    model_cost(20000)
    fix_cost(min(args.fixes, 2000))


if __name__ == "__main__":
    main()
