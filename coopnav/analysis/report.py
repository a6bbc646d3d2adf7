"""The report of one run: per-method Table-5 numbers, events, link and map statistics."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from coopnav import __version__
from coopnav.analysis import paper
from coopnav.analysis.consistency import consistency_error, terrain_error
from coopnav.analysis.coverage import run_coverage
from coopnav.analysis.coverage_predict import run_predicted
from coopnav.analysis.current import current_stats
from coopnav.analysis.energy import vehicle_energy
from coopnav.analysis.loop_truth import loop_truth_stats
from coopnav.analysis.metrics import ErrorSeries, path_length, trajectory_metrics
from coopnav.analysis.modem_frames import modem_frames
from coopnav.analysis.motion import usv_motion
from coopnav.analysis.operator import operator_report
from coopnav.analysis.owtt_clock import bias_stats
from coopnav.analysis.owtt_residuals import residual_stats
from coopnav.analysis.path_following import path_following
from coopnav.analysis.pose_consistency import pose_consistency
from coopnav.analysis.run_data import METHODS, MethodData, RunData
from coopnav.analysis.submaps import optimized_submaps
from coopnav.analysis.usbl_residuals import (
    mounting_estimate_stats,
    scale_estimate_stats,
    true_mounting_deg,
    usbl_fix_stats,
    usbl_range_stats,
)

ATE_DEFINITION = (
    "ate_rmse_m = sqrt(mean_i |t_i^KF - t_i^GT|^2) over the final optimised keyframes, no alignment; "
    "ate_eq5_unnormalised_m = sqrt(sum_i |t_i^KF - t_i^GT|^2) (the paper's Eq. 5 as extracted, no 1/N); "
    "ate_se3_aligned_rmse_m and ate_yaw_aligned_rmse_m = the same RMSE after the best rigid motion of the keyframes "
    "onto the truth (SE(3), as evo_ape -a), or the best rotation about the vertical and shift (heading, 4 DoF): the "
    "error of the shape, without its placement"
)
PE_DEFINITION = (
    "mean_pe_pct = mean over keyframes (true distance >= 1 m) of |t_i^KF - t_i^GT| / d_i * 100, "
    "d_i = length of the ground-truth path up to keyframe i"
)


def _finite(x):
    """JSON-safe numbers (NaN/inf -> None)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def loop_closure_stats(events: list) -> dict:
    reasons = Counter(e.reason or ("accepted" if e.accepted else "rejected") for e in events)
    accepted = sum(1 for e in events if e.accepted)
    return {
        "loop_closures_attempted": len(events),
        "loop_closures_accepted": accepted,
        "loop_closures_rejected": len(events) - accepted,
        "loop_closure_reasons": dict(reasons),
    }


def _fates(final: dict, counted: str, short: str) -> dict:
    """Received / used / gated counts, every status and the mean and max latency of the measurements in
    `final` (id -> its last event), under keys <counted>_received ... and <short>_status, <short>_latency_*."""
    status = Counter(e.status for e in final.values())
    lat = np.array([e.latency_s for e in final.values()])
    return {
        f"{counted}_received": len(final),
        f"{counted}_used": status.get("used", 0),
        f"{counted}_gated": status.get("gated", 0),
        f"{short}_status": dict(status),
        f"{short}_latency_mean_s": float(np.mean(lat)) if len(lat) else float("nan"),
        f"{short}_latency_max_s": float(np.max(lat)) if len(lat) else float("nan"),
    }


def range_stats(events: list) -> dict:
    """Per OWTT range (emission time), its last reported status counts; {} without ranges."""
    final = {e.emitted_ns: e for e in events}
    return _fates(final, "owtt_ranges", "owtt") if final else {}


def usbl_stats(events: list) -> dict:
    """Per fix (ping_id), its last reported status counts."""
    return _fates({e.ping_id: e for e in events}, "usbl_fixes", "usbl")


def link_stats(transmissions: list) -> dict:
    if not transmissions:
        return {"transmissions": 0}
    fates = Counter(t.fate or ("delivered" if t.delivered else "lost") for t in transmissions)
    delays = np.array([t.delay_s for t in transmissions if t.delivered])
    by_dir = Counter(t.direction for t in transmissions)
    out = {
        "transmissions": len(transmissions),
        "delivered": int(sum(t.delivered for t in transmissions)),
        "fates": dict(fates),
        "by_direction": dict(by_dir),
    }
    out["delivery_ratio"] = out["delivered"] / len(transmissions)
    if len(delays):
        out.update(
            delay_mean_s=float(np.mean(delays)),
            delay_p50_s=float(np.percentile(delays, 50)),
            delay_p95_s=float(np.percentile(delays, 95)),
            delay_max_s=float(np.max(delays)),
        )
    return out


def method_report(m: MethodData, run: RunData, mounting_deg: list[float] | None = None) -> tuple[dict, ErrorSeries | None]:
    """One method's report.json entry; mounting_deg, the simulated USBL mounting error (true_mounting_deg), judges
    the method's estimate of it."""
    out: dict = {
        "keyframes": len(m.keyframes),
        "trajectory_updates": m.trajectory_updates,
        "trajectory_time_s": m.last_trajectory_s,
        "graph_loop_closures": m.graph_loop_closures,
        "graph_usbl_factors": m.graph_usbl_factors,
        "graph_owtt_ranges": m.graph_owtt_ranges,
    }
    series = None
    if len(run.truth) >= 2:
        if len(m.keyframes):
            metrics, series = trajectory_metrics(m.keyframes, run.truth)
            out.update(metrics, source="keyframes")
            if len(m.ins_keyframes):
                out["dead_reckoning_ate_rmse_m"] = trajectory_metrics(m.ins_keyframes, run.truth)[0][
                    "ate_rmse_m"
                ]
        pose = m.pose
        if len(pose):
            pm, pseries = trajectory_metrics(pose, run.truth)
            out.update(
                pose_rmse_m=pm["ate_rmse_m"], pose_final_error_m=pm["final_error_m"], pose_samples=len(pose)
            )
            cov = np.array(m.pose_cov_xy, dtype=float).reshape(-1, 2, 2)  # one per pose kept (reader)
            c = out["pose_consistency"] = pose_consistency(pose.t, pose.p, cov, run.truth)
            out.update(pose_nees_xy_mean=c.get("nees_xy_mean", math.nan),
                       pose_within_95_pct=c.get("within_95_pct", math.nan))  # flat: sweep.csv columns
            if series is None:  # no keyframe trajectory (truncated early): judge the online pose instead
                out.update(pm, source="pose")
                series = pseries
    out.update(loop_closure_stats(m.loop_closures))
    if m.loop_closures and len(run.truth) >= 2:
        lt = out["loop_truth"] = loop_truth_stats(m.loop_closures, m.submap_infos, run.truth)
        out.update(loop_error_median_m=lt.get("translation_error_median_m", math.nan),
                   loop_nees_mean=lt.get("nees_mean", math.nan))  # flat: sweep.csv columns
    out.update(usbl_stats(m.usbl_factors))
    out.update(scale_estimate_stats(m))
    out.update(mounting_estimate_stats(m, mounting_deg))
    out.update(range_stats(m.range_factors))
    out.update(current_stats(m, run))
    out.update(bias_stats(run, m.name))
    out.update(residual_stats(run, m.name))
    submaps = optimized_submaps(m)
    if submaps:
        out["submaps"] = len(submaps)
        out["map_consistency"] = consistency_error(list(submaps.values()))
        te = terrain_error(list(submaps.values()), run.terrain)
        if te:
            out["map_vs_terrain"] = te
    return out, series


def build_report(run: RunData) -> tuple[dict, dict[str, ErrorSeries]]:
    sc = run.scenario.get("scenario", {})
    grade = run.sensor_grade or "unknown"
    report: dict = {
        "coopnav_version": __version__,
        "recording": run.path,
        "scenario": run.scenario_name or "unknown",
        "sensor_grade": grade,
        "link_profile": sc.get("link_profile", ""),
        "seed": sc.get("seed"),
        "guidance_source": run.node_config("uuv_autopilot").get("nav_source", ""),  # the estimate the UUV steered by
        "messages": run.messages,
        "indexed": run.indexed,
        "sim_time_s": float(run.truth.t[-1] - run.truth.t[0]) if len(run.truth) else 0.0,
        "distance_m": float(path_length(run.truth.p)[-1]) if len(run.truth) else 0.0,
        "ate_definition": ATE_DEFINITION,
        "pe_definition": PE_DEFINITION,
        "methods": {},
    }
    missing: list[str] = []
    if len(run.truth) < 2:
        missing.append("ground truth (sim/truth/uuv): no errors can be computed")
    if run.terrain is None:
        missing.append("terrain (sim/terrain): top view drawn without the seafloor")
    series: dict[str, ErrorSeries] = {}
    mounting = true_mounting_deg(run)  # once: every method's estimate is judged against it
    names = [m for m in METHODS if m in run.methods] + sorted(set(run.methods) - set(METHODS))
    for name in names:
        rep, s = method_report(run.methods[name], run, mounting)
        report["methods"][name] = rep
        if s is not None:
            series[name] = s
        if not len(run.methods[name].keyframes):
            missing.append(f"method {name}: no keyframe trajectory (uuv/nav/{name}/keyframes)")
    for name in METHODS:
        if name not in run.methods:
            missing.append(f"method {name}: not in the recording")
    report["path_following"] = path_following(run.scenario, run.truth.t, run.truth.p) if len(run.truth) else {}
    if len(run.truth) and not report["path_following"]:
        missing.append("the planned track ([scenario.mission] of the recorded scenario): no path-following error")
    report["coverage"] = run_coverage(run)[0]
    report["planned_coverage"] = run_predicted(run)  # the plan flown exactly over this seafloor
    if report["path_following"] and not run.mbes:
        missing.append("multibeam pings (uuv/sensors/mbes): no survey coverage")
    report["link"] = link_stats(run.transmissions)
    report["usbl"] = usbl_range_stats(run) | usbl_fix_stats(run)
    if mounting is not None and any(mounting):
        report["usbl"]["mounting_error_deg"] = mounting
    report["usv_motion"] = usv_motion(run.usv_truth)
    report["energy"] = vehicle_energy(run)
    report["autopilot"] = run.autopilot.report()
    if report["autopilot"] and "uuv" in run.cutoff_s:  # its status stops there: the computer went dark
        report["autopilot"]["dark_s"] = run.cutoff_s["uuv"]
    report["operator"] = operator_report(run.operator)
    report["ground_station"] = run.gcs.report(float(run.truth.t[-1]) if len(run.truth) else 0.0)
    report["modem_frames"] = modem_frames(run.node_counters)
    report["config_changes"] = run.configs.changes
    if len(run.truth) and not report["energy"]:
        missing.append("vehicle energy (sim/energy/*): no energy figures")
    if not run.transmissions:
        missing.append("link fates (link/transmissions): no link statistics")
    report["paper_table5"] = paper.TABLE5.get(grade, {})
    report["missing"] = missing
    report["problems"] = list(run.problems)
    report["supervision"] = [
        {"t_s": e.header.stamp_ns * 1e-9, "node": e.node, "event": e.event, "exit_code": e.exit_code, "detail": e.detail}
        for e in run.supervision
    ]
    recovery = run.metadata.get("recovery")
    report["recovered"] = recovery is not None
    if recovery is not None:  # written by `coopnav mcap recover`: the writer's last open chunk is gone
        report["problems"].append(
            f"recovered recording (from {recovery.get('source', '?')}, {recovery.get('messages', '?')} messages "
            "salvaged): the end of the run may be missing"
        )
    report["complete"] = run.indexed and not report["problems"]
    return _finite(report), series
