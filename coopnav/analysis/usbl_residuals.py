"""Each USBL measurement's slant range against the true transceiver-to-transponder distance at its ping.

The simulator's raw measurements (usv/sensors/usbl, recorded) against the recorded ground truth and the
simulator's own mounts (config/sim: usv_geometry's transceiver, uuv_geometry's transponder): the range
residual is the device's noise plus what the water did to it. A sound speed the device gets wrong is a
scale on every range, so the report gives the least-squares scale (measured = scale x true) beside the
residuals' mean and spread.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.owtt_residuals import body_point, lever_arm
from coopnav.analysis.reader import RunData


def usbl_range_stats(run: RunData) -> dict:
    """report.json's "usbl" entry; {} without measurements, truth or the simulator's mounts."""
    if not run.usbl:
        return {}
    out = {"measurements": len(run.usbl), "valid": sum(1 for _, valid, _ in run.usbl if valid)}
    sim = run.node_config("sim")
    tx, tp = lever_arm(sim, "usbl_transceiver", "usv_geometry"), lever_arm(sim, "usbl_transponder", "uuv_geometry")
    if len(run.truth) < 2 or len(run.usv_truth) < 2 or tx is None or tp is None:
        return out
    t = np.array([t_ns for t_ns, valid, _ in run.usbl if valid]) * 1e-9
    measured = np.array([r for _, valid, r in run.usbl if valid])
    span = (max(run.truth.t[0], run.usv_truth.t[0]), min(run.truth.t[-1], run.usv_truth.t[-1]))
    inside = (t >= span[0]) & (t <= span[1]) & np.isfinite(measured)
    if not np.any(inside):
        return out
    t, measured = t[inside], measured[inside]
    truth = np.linalg.norm(body_point(run.truth, tp, t) - body_point(run.usv_truth, tx, t), axis=1)
    residual = measured - truth
    return out | {
        "range_residual_mean_m": float(np.mean(residual)),
        "range_residual_std_m": float(np.std(residual)),
        "range_residual_max_m": float(residual[np.argmax(np.abs(residual))]),
        "range_scale": float(np.dot(measured, truth) / np.dot(truth, truth)),
    }
