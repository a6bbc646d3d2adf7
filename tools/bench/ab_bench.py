"""Whole-system A/B: two variants of `coopnav up --speed max`, run in interleaved pairs.

    python tools/bench/ab_bench.py --base REV [--pairs 3] [--scenario paper-high] [--duration 300]
    python tools/bench/ab_bench.py --b-set uuv_nav-coop.ordered_inputs=off [--pairs 3]

A 2-core host's speed drifts by tens of percent within minutes (the same code ran at 18-28x
within a quarter of an hour), so one run of each variant says little. Runs A, B, B, A, A, B, ...
(the order flips every pair so neither side always runs on a warmer machine) and prints each
pair's real-time factors, both sides' ranges and the mean gain of B over A.

A is this checkout as it is (uncommitted changes included), or `--base REV` checked out into a
temporary git worktree; B is this checkout. `--a-set` / `--b-set` (repeatable) add
`coopnav up --set` overrides to one side, to compare settings on the same code; `--a-env` /
`--b-env` NAME=VALUE add to one side's environment (e.g. COOPNAV_ZENOH_SET, ZENOH_RUNTIME).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from up_run import ROOT, run_up  # tools/bench/up_run.py

from coopnav.proc_stats import host_cpu_shares, host_cpu_times


@contextmanager
def checkout(rev: str | None):
    """This checkout (rev None), or rev in a temporary worktree removed afterwards."""
    if rev is None:
        yield ROOT
        return
    tmp = Path(tempfile.mkdtemp(prefix="coopnav-ab-")) / "base"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp), rev], check=True,
                   capture_output=True)
    try:
        yield tmp
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp)], capture_output=True)


def run_once(tree: Path, args, sets: list[str], env: list[str]) -> tuple[float, float, float]:
    """(real-time factor, CPU s of all processes while the clock ran, the host's steal % over the
    whole command: CPU time the hypervisor gave to other guests) of one `coopnav up` in tree."""
    before = host_cpu_times()
    _, cpu = run_up(args.scenario, args.duration, tree, sets, dict(e.split("=", 1) for e in env))
    steal = host_cpu_shares(before, host_cpu_times()).get("steal", float("nan"))
    return cpu["real_time_factor"], sum(cpu["cpu_run_s"].values()), steal


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="git revision for side A (default: this checkout)")
    ap.add_argument("--a-set", action="append", default=[], help="coopnav up --set for side A")
    ap.add_argument("--b-set", action="append", default=[], help="coopnav up --set for side B")
    ap.add_argument("--a-env", action="append", default=[], help="NAME=VALUE in side A's environment")
    ap.add_argument("--b-env", action="append", default=[], help="NAME=VALUE in side B's environment")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--scenario", default="paper-high")
    ap.add_argument("--duration", type=float, default=300.0)
    args = ap.parse_args()
    if args.base is None and args.a_set == args.b_set and args.a_env == args.b_env:
        sys.exit("A and B are the same: give --base REV, --a-set / --b-set or --a-env / --b-env")
    results: dict[str, list[tuple[float, float, float]]] = {"A": [], "B": []}
    with checkout(args.base) as tree_a:
        sides = {"A": (tree_a, args.a_set, args.a_env), "B": (ROOT, args.b_set, args.b_env)}
        for i in range(args.pairs):
            order = ("A", "B") if i % 2 == 0 else ("B", "A")
            for side in order:
                tree, sets, env = sides[side]
                results[side].append(run_once(tree, args, sets, env))
            (ra, ca, sa), (rb, cb, sb) = results["A"][-1], results["B"][-1]
            print(f"pair {i + 1} ({order[0]} first): A {ra:5.1f}x {ca:5.1f} CPU s steal {sa:4.1f} % | "
                  f"B {rb:5.1f}x {cb:5.1f} CPU s steal {sb:4.1f} % | B/A {rb / ra:5.2f}", flush=True)
    for side, rows in results.items():
        rtf, cpu = [r for r, _, _ in rows], [c for _, c, _ in rows]
        print(f"{side}: real-time factor {min(rtf):.1f}-{max(rtf):.1f}x (mean {statistics.mean(rtf):.1f}), "
              f"CPU {min(cpu):.1f}-{max(cpu):.1f} s")
    gains = [b[0] / a[0] for a, b in zip(results["A"], results["B"], strict=True)]
    print(f"B over A: {100 * (statistics.mean(gains) - 1):+.1f} % mean of the pairs, "
          f"{100 * (statistics.median(gains) - 1):+.1f} % median ({100 * (min(gains) - 1):+.0f} to "
          f"{100 * (max(gains) - 1):+.0f} %)")


if __name__ == "__main__":
    main()
