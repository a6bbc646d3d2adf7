"""Re-run uuv_nav in-process on a recording and score it: ATE of the final keyframes vs ground truth.

    /work/venv/bin/python tools/nav_tune.py RUN.mcap [RUN2.mcap ...] [--methods ins,terrain,coop]
        [--set registration.min_overlap=0.1 ...] [--config deploy|recording] [--until 900] [--json OUT.json]

Each recording's UUV sensor streams (uuv/sensors/*) and link deliveries (uuv/link/rx) are fed to
NavCore in log-time order, as tools/bench/nav_cost.py does (no bus, no simulator); the result is
compared with sim/truth/uuv at the keyframe times (RMSE, no alignment: coopnav.analysis metrics),
and the online poses' covariances are judged as the analysis does (pose NEES, coopnav.analysis.pose_consistency).
The node config of each method is the `[nodes.uuv_nav-<method>.config]` block of the scenario:
from deploy/scenarios/<name>.toml in this checkout (--config deploy, default: scenario edits take
effect) or from the recording's own scenario text (--config recording); --set overrides are applied
on top, to every method.  --link-delay/--link-loss degrade the recorded link deliveries (each
message later by a constant, a seeded fraction dropped) to check robustness without re-simulating.  Prints one markdown row per (recording, method); --json writes the same numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np

from coopnav.analysis.metrics import interp_positions, path_length
from coopnav.analysis.run_data import POSE_DECIMATION_S
from coopnav.config import ScenarioMeta, apply_overrides, load_scenario
from coopnav.recording import iter_records, read_metadata
from coopnav.truth import truth_samples
from services.uuv_nav.messages import INPUTS, POSE

TRUTH = "sim/truth/uuv"


def load_inputs(path: str) -> tuple[list, np.ndarray, np.ndarray]:
    """(records [(kind, msg, log_time_ns)], truth times (s), truth positions (N,3))."""
    records, t_gt, p_gt = [], [], []
    for r in iter_records(path, set(INPUTS) | {TRUTH}):
        if r.key == TRUTH:
            series = truth_samples(r.decode(), r.log_time_ns)
            t_gt.extend((series.t_ns * 1e-9).tolist())
            p_gt.extend(series.position.tolist())
        else:
            records.append((INPUTS[r.key], r.decode(), r.log_time_ns))
    t = np.array(t_gt)
    order = np.argsort(t, kind="stable")
    return records, t[order], np.array(p_gt)[order]


def degrade_link(records: list, delay_s: float, loss: float, seed: int) -> list:
    """Deliver each link message delay_s later (stamp and log time) and drop a seeded fraction `loss` of them."""
    if delay_s <= 0 and loss <= 0:
        return records
    rng = np.random.default_rng(seed)
    out = []
    for kind, msg, t in records:
        if kind == "link":
            if rng.random() < loss:
                continue
            m = type(msg)()
            m.CopyFrom(msg)
            m.header.stamp_ns += int(delay_s * 1e9)
            msg, t = m, t + int(delay_s * 1e9)
        out.append((kind, msg, t))
    out.sort(key=lambda r: r[2])  # stable: same-time inputs keep their recorded order
    return out


def scenario_of(path: str, source: str) -> tuple[ScenarioMeta, dict[str, dict]]:
    """The recording's scenario header and the uuv_nav node config blocks (deploy file or recorded text)."""
    md = read_metadata(path).get("scenario", {})
    raw = tomllib.loads(md.get("toml", "")) if md.get("toml") else {}
    meta = ScenarioMeta.model_validate(raw.get("scenario", {}))
    if source == "deploy":
        sc = load_scenario(meta.name)
        nodes = {nid: dict(n.config) for nid, n in sc.nodes.items()}
    else:
        nodes = {nid: dict(n.get("config", {})) for nid, n in raw.get("nodes", {}).items()}
    return meta, nodes


def nav_config(meta: ScenarioMeta, nodes: dict[str, dict], method: str, overrides: list[str]):
    from services.uuv_nav.config import NavConfig

    data = dict(nodes.get(f"uuv_nav-{method}", {"method": method}))
    data["method"] = method
    data = apply_overrides(json.loads(json.dumps(data)), list(overrides))
    return NavConfig.model_validate(data, context={"scenario": meta})


def run_method(records, cfg, until_s: float | None = None):
    from gtsam.symbol_shorthand import X

    from services.uuv_nav.core import NavCore

    core = NavCore(cfg)
    t_end = None if until_s is None else records[0][2] + int(until_s * 1e9)
    poses = []  # (t s, position, north-east covariance) of the online poses, as the analysis keeps them
    t0 = time.process_time()
    for kind, msg, t_ns in records:
        if t_end is not None and t_ns > t_end:
            break
        for template, out in core.handle(kind, msg, t_ns):
            t_pose = (out.header.sample_ns or t_ns) * 1e-9 if template == POSE else None
            if t_pose is not None and (not poses or t_pose - poses[-1][0] >= POSE_DECIMATION_S) and len(out.covariance) == 36:
                C = out.covariance  # NavPose order: map x, y, z, then roll, pitch, yaw
                p = out.pose.position
                poses.append((t_pose, (p.x, p.y, p.z), ((C[0], C[1]), (C[6], C[7]))))
    core.flush()
    cpu = time.process_time() - t0
    t = np.array([kf.t_ns * 1e-9 for kf in core.keyframes])
    p = np.array([core.graph.pose(X(kf.index))[:3, 3] for kf in core.keyframes])
    return core, t, p, cpu, poses


def score(t: np.ndarray, p: np.ndarray, t_gt: np.ndarray, p_gt: np.ndarray) -> dict:
    inside = (t >= t_gt[0]) & (t <= t_gt[-1])
    e = np.linalg.norm(p[inside] - interp_positions_arr(t_gt, p_gt, t[inside]), axis=1)
    gt_path = path_length(p_gt)
    return {"ate_rmse_m": float(np.sqrt(np.mean(e**2))), "final_m": float(e[-1]), "max_m": float(e.max()),
            "keyframes": int(inside.sum()), "distance_m": float(gt_path[-1]), "errors_m": e.round(3).tolist()}


def consistency(poses: list, t_gt: np.ndarray, p_gt: np.ndarray) -> dict:
    """The analysis' pose_consistency of the online poses (coopnav.analysis.pose_consistency)."""
    from coopnav.analysis.metrics import Trajectory
    from coopnav.analysis.pose_consistency import pose_consistency

    if not poses:
        return {}
    t, p, cov = (np.array([x[i] for x in poses], float) for i in range(3))
    return pose_consistency(t, p, cov, Trajectory(t_gt, p_gt, np.zeros((len(t_gt), 4))))


def interp_positions_arr(t_gt: np.ndarray, p_gt: np.ndarray, t: np.ndarray) -> np.ndarray:
    from coopnav.analysis.metrics import Trajectory

    return interp_positions(Trajectory(t_gt, p_gt, np.zeros((len(t_gt), 4))), t)


def summary(core) -> dict:
    c = Counter(core.all_counters())
    loops_acc = c.get("loop:accepted", 0)
    loops = {k.split(":", 1)[1]: v for k, v in c.items() if k.startswith("loop:")}
    usbl = {k.split(":", 1)[1]: v for k, v in c.items() if k.startswith("usbl:")}
    return {"loops_accepted": loops_acc, "loops": loops, "usbl": usbl}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n\n", 2)[2])
    ap.add_argument("recordings", nargs="+", help="MCAP recordings (run directories work too)")
    ap.add_argument("--methods", default="ins,terrain,coop", help="comma-separated: ins,terrain,coop")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every method (TOML literal values), repeatable")
    ap.add_argument("--config", choices=("deploy", "recording"), default="deploy",
                    help="node config blocks from deploy/scenarios (this checkout) or the recording's scenario text")
    ap.add_argument("--until", type=float, default=None, help="only the first N seconds of each recording")
    ap.add_argument("--json", default="", help="write the results (per recording and method) here")
    ap.add_argument("--errors", action="store_true", help="also print each keyframe's error (m)")
    ap.add_argument("--link-delay", type=float, default=0.0, help="deliver every uuv/link/rx message this much later, s")
    ap.add_argument("--link-loss", type=float, default=0.0, help="drop this fraction of uuv/link/rx messages (seeded)")
    ap.add_argument("--link-seed", type=int, default=1, help="seed of the dropped-message draw")
    a = ap.parse_args(argv)
    results = []
    print("| recording | method | ATE RMSE m | final m | max m | KF | loops acc / tried | USBL used / gated "
          "| pose NEES xy (in 95 %) | pose error / sigma m | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for rec in a.recordings:
        path = str(Path(rec) / "run.mcap") if Path(rec).is_dir() else rec
        records, t_gt, p_gt = load_inputs(path)
        records = degrade_link(records, a.link_delay, a.link_loss, a.link_seed)
        meta, nodes = scenario_of(path, a.config)
        for method in a.methods.split(","):
            cfg = nav_config(meta, nodes, method.strip(), a.overrides)
            core, t, p, cpu, poses = run_method(records, cfg, a.until)
            s = score(t, p, t_gt, p_gt) | summary(core)
            s["pose_consistency"] = consistency(poses, t_gt, p_gt)
            s |= {"recording": path, "scenario": meta.name, "seed": meta.seed, "method": method, "cpu_s": cpu,
                  "overrides": a.overrides, "link_delay_s": a.link_delay, "link_loss": a.link_loss}
            results.append(s)
            tried = sum(s["loops"].values())
            pc = s["pose_consistency"]
            print(f"| {meta.name} s{meta.seed} | {method} | {s['ate_rmse_m']:.3f} | {s['final_m']:.2f} | {s['max_m']:.2f} "
                  f"| {s['keyframes']} | {s['loops_accepted']} / {tried} | {s['usbl'].get('used', 0)} / "
                  f"{s['usbl'].get('gated', 0)} | {pc.get('nees_xy_mean', float('nan')):.2f} "
                  f"({pc.get('within_95_pct', float('nan')):.0f} %) | {pc.get('error_xy_rms_m', float('nan')):.3f} / "
                  f"{pc.get('std_xy_rms_m', float('nan')):.3f} | {cpu:.0f} |", flush=True)
            if a.errors:
                print("    errors:", " ".join(f"{x:.2f}" for x in s["errors_m"]))
                print("    loops:", s["loops"])
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
