"""Each OWTT range against the true transducer-to-transducer distance (RangeFactorEvent vs ground truth).

The truth a range measures: the USV's transducer at the emission to the UUV's transponder at the arrival,
both from the recorded ground truth (position interpolated, attitude of the nearest sample) and the lever
arms of the recorded effective configs (usv_usbl's transceiver, the navigation's transponder). The
residual, range - truth, is what the link and the water did to it: timing jitter, a clock offset and its
drift, a sound-speed error, reflections. Its statistics go into report.json; the figure shows it over time.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.metrics import Trajectory
from coopnav.analysis.run_data import RunData
from coopnav.geometry import rotate_by_quats


def body_point(traj: Trajectory, lever: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Where a body point at `lever` is at times t_s: positions interpolated, attitude of the nearest sample."""
    p = np.column_stack([np.interp(t_s, traj.t, traj.p[:, k]) for k in range(3)])
    i = np.clip(np.searchsorted(traj.t, t_s), 1, len(traj) - 1)
    nearest = np.where(np.abs(traj.t[i - 1] - t_s) <= np.abs(traj.t[i] - t_s), i - 1, i)
    return p + rotate_by_quats(traj.q[nearest], lever)


def lever_arm(config: dict, part: str, geometry: str = "geometry") -> np.ndarray | None:
    position = config.get(geometry, {}).get(part, {}).get("position_m")
    return None if position is None else np.asarray(position, dtype=float)


def true_ranges(run: RunData, method: str):
    """(arrival time s, range m, true transducer-to-transponder distance m, used?) of every range the method was
    offered, each by its final status; None without the truth of both vehicles or the lever arms."""
    events = {e.emitted_ns: e for e in run.methods[method].range_factors}
    uuv_lever = lever_arm(run.node_config(f"uuv_nav-{method}"), "usbl_transponder")
    usv_lever = lever_arm(run.node_config("usv_usbl"), "usbl_transceiver")
    if not events or len(run.truth) < 2 or len(run.usv_truth) < 2 or uuv_lever is None or usv_lever is None:
        return None
    ev = sorted(events.values(), key=lambda e: e.arrival_ns)
    t_arrival = np.array([e.arrival_ns for e in ev]) * 1e-9
    t_emitted = np.array([e.emitted_ns for e in ev]) * 1e-9
    span = (max(run.truth.t[0], run.usv_truth.t[0]), min(run.truth.t[-1], run.usv_truth.t[-1]))
    inside = (t_emitted >= span[0]) & (t_arrival <= span[1])
    truth = np.linalg.norm(body_point(run.truth, uuv_lever, t_arrival) - body_point(run.usv_truth, usv_lever, t_emitted),
                           axis=1)  # fmt: skip
    measured = np.array([e.range_m for e in ev])
    used = np.array([e.status == "used" for e in ev])
    return t_arrival[inside], measured[inside], truth[inside], used[inside]


def range_residuals(run: RunData, method: str):
    """(arrival time s, residual m, used?) of every range the method was offered (true_ranges)."""
    found = true_ranges(run, method)
    if found is None:
        return None
    t, measured, truth, used = found
    return t, measured - truth, used


def residual_stats(run: RunData, method: str) -> dict:
    """owtt_residual_* entries of the method's report; {} without ranges or truth."""
    found = range_residuals(run, method)
    if found is None or not len(found[0]):
        return {}
    _, r, used = found
    out = {"owtt_residual_mean_m": float(np.mean(r)), "owtt_residual_std_m": float(np.std(r)),
           "owtt_residual_max_m": float(r[np.argmax(np.abs(r))])}  # fmt: skip
    if np.any(used):
        out |= {"owtt_residual_used_mean_m": float(np.mean(r[used])), "owtt_residual_used_std_m": float(np.std(r[used]))}
    return out
