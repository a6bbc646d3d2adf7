"""Each USBL measurement's slant range against the true transceiver-to-transponder distance at its ping,
and each USBL fix (usv/usbl/fix: the measurement turned into a map position with the USV's GNSS and
AHRS) against the true transponder position, with its own covariance: the NEES says whether the derived
covariance (services/usv_usbl/fixmodel.py) covers the errors the fixes have (3 on average if it does).

The simulator's raw measurements (usv/sensors/usbl, recorded) against the recorded ground truth and the
simulator's own mounts (config/sim: usv_geometry's transceiver, uuv_geometry's transponder): the range
residual is the device's noise plus what the water did to it. A sound speed the device gets wrong is a
scale on every range, so the report gives the least-squares scale (measured = scale x true) beside the
residuals' mean and spread; a navigation that estimated that scale (graph.usbl_range_scale) reports its
last estimate beside it (UsblFactorEvent v2 range_scale). A simulated transceiver turned by a mounting
error (sensors.usbl_misalignment_*) is reported with it, and a navigation that estimated that error
(graph.usbl_mounting_error) with its last estimate (UsblFactorEvent v3 mounting_error).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import chdtri  # chi-square quantiles; scipy.stats costs ~2 s to import

from coopnav.analysis.owtt_residuals import body_point, lever_arm
from coopnav.analysis.run_data import MethodData, RunData, estimate_series, final_estimate


def scale_series(m: MethodData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ping time s, the graph's range scale before that fix, its 1-sigma) of every fix offered with a scale,
    in time order (the last fate of each ping id)."""
    return estimate_series(m.usbl_factors, lambda e: e.ping_id, lambda e: e.measured_ns * 1e-9,
                           lambda e: e.range_scale, lambda e: e.range_scale_std)  # fmt: skip


def scale_estimate_stats(m: MethodData) -> dict:
    """usbl_range_scale_* entries of a method's report: the scale its graph had at its last fix; {} when it
    estimated none."""
    return final_estimate(scale_series(m), "usbl_range_scale", "usbl_range_scale_fixes")


def true_ranges(run: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(ping time s, measured slant range m, true transceiver-to-transponder distance m) of every answered ping
    inside the truth's span; None without truth or the simulator's mounts."""
    sim = run.node_config("sim")
    tx, tp = lever_arm(sim, "usbl_transceiver", "usv_geometry"), lever_arm(sim, "usbl_transponder", "uuv_geometry")
    if len(run.truth) < 2 or len(run.usv_truth) < 2 or tx is None or tp is None:
        return None
    t = np.array([t_ns for t_ns, valid, _ in run.usbl if valid], dtype=float) * 1e-9
    measured = np.array([r for _, valid, r in run.usbl if valid], dtype=float)
    span = (max(run.truth.t[0], run.usv_truth.t[0]), min(run.truth.t[-1], run.usv_truth.t[-1]))
    inside = (t >= span[0]) & (t <= span[1]) & np.isfinite(measured)
    t, measured = t[inside], measured[inside]
    truth = np.linalg.norm(body_point(run.truth, tp, t) - body_point(run.usv_truth, tx, t), axis=1)
    return t, measured, truth


def usbl_range_stats(run: RunData) -> dict:
    """report.json's "usbl" entry; {} without measurements, truth or the simulator's mounts."""
    if not run.usbl:
        return {}
    slant = np.array([r for _, valid, r in run.usbl if valid], dtype=float)
    out = {"measurements": len(run.usbl), "valid": len(slant)}
    if len(slant):  # how far the USV kept from the UUV (its follower's standoff and the water depth)
        out |= {"slant_range_mean_m": float(np.mean(slant)), "slant_range_p95_m": float(np.percentile(slant, 95)),
                "slant_range_max_m": float(np.max(slant))}
    ranges = true_ranges(run)
    if ranges is None or not len(ranges[0]):
        return out
    _, measured, truth = ranges
    residual = measured - truth
    return out | {
        "range_residual_mean_m": float(np.mean(residual)),
        "range_residual_std_m": float(np.std(residual)),
        "range_residual_max_m": float(residual[np.argmax(np.abs(residual))]),
        "range_scale": float(np.dot(measured, truth) / np.dot(truth, truth)),
    }


def fix_errors(run: RunData) -> tuple[np.ndarray, np.ndarray] | None:
    """(N, 3) error of every fix inside the truth's span (fix minus the true transponder position, m map) and
    its (N, 3, 3) covariance; None without fixes, truth or the simulator's transponder mount."""
    tp = lever_arm(run.node_config("sim"), "usbl_transponder", "uuv_geometry")
    if not run.usbl_fixes or len(run.truth) < 2 or tp is None:
        return None
    t = np.array([t_ns for t_ns, _, _ in run.usbl_fixes], dtype=float) * 1e-9
    p = np.array([pos for _, pos, _ in run.usbl_fixes], dtype=float)
    cov = np.array([c if len(c) == 9 else (np.nan,) * 9 for _, _, c in run.usbl_fixes], dtype=float).reshape(-1, 3, 3)
    inside = (t >= run.truth.t[0]) & (t <= run.truth.t[-1]) & np.all(np.isfinite(p), axis=1)
    inside &= np.all(np.isfinite(cov.reshape(-1, 9)), axis=1)
    t, p, cov = t[inside], p[inside], cov[inside]
    return p - body_point(run.truth, tp, t), cov


def usbl_fix_stats(run: RunData) -> dict:
    """report.json's usbl "fix_*" entries: the fixes' errors against the truth and their consistency."""
    errors = fix_errors(run)
    if errors is None or not len(errors[0]):
        return {}
    e, cov = errors
    try:
        nees = np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])
        nees_xy = np.einsum("ni,ni->n", e[:, :2], np.linalg.solve(cov[:, :2, :2], e[:, :2, None])[..., 0])
    except np.linalg.LinAlgError:  # a singular covariance: errors without their consistency
        nees = nees_xy = np.full(len(e), np.nan)
    horizontal = np.hypot(e[:, 0], e[:, 1])
    return {
        "fixes": len(e),
        "fix_error_rms_m": float(np.sqrt(np.mean(np.sum(e * e, axis=1)))),
        "fix_error_horizontal_rms_m": float(np.sqrt(np.mean(horizontal**2))),
        "fix_error_horizontal_p95_m": float(np.percentile(horizontal, 95)),
        "fix_error_vertical_rms_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "fix_std_rms_m": float(np.sqrt(np.mean(np.trace(cov, axis1=1, axis2=2)))),  # what the covariances claim
        "fix_nees_mean": float(np.mean(nees)),
        "fix_within_95_pct": float(100.0 * np.mean(nees <= chdtri(3, 0.05))),
        "fix_nees_xy_mean": float(np.mean(nees_xy)),
    }


def true_mounting_deg(run: RunData) -> list[float] | None:
    """The simulated transceiver's mounting error this run (roll, pitch, yaw, deg: the recorded simulator config's
    sensors.usbl_misalignment_* with the scenario's seed, drawn as the simulator drew it; zeros for a perfect
    head); None if the recording does not say."""
    from services.sim.config import SensorModels
    from services.sim.sensors.usbl import usbl_misalignment

    sensors = run.node_config("sim").get("sensors")
    seed = run.scenario.get("scenario", {}).get("seed")
    if not isinstance(sensors, dict) or seed is None:
        return None
    try:
        m = usbl_misalignment(SensorModels.model_validate(sensors), int(seed))
    except ValueError:  # a recording made before these settings, or another version's config
        return None
    return [math.degrees(a) for a in m]


def mounting_series(m: MethodData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ping time s, (N, 3) the graph's mounting error before that fix, rad, (N, 3) its 1-sigma) of every fix
    offered with one (UsblFactorEvent v3), in time order, the last fate of each ping id."""
    return estimate_series(m.usbl_factors, lambda e: e.ping_id, lambda e: e.measured_ns * 1e-9,
                           lambda e: _xyz(e.mounting_error), lambda e: _xyz(e.mounting_error_std))  # fmt: skip


def _xyz(v) -> tuple[float, float, float]:
    return v.x, v.y, v.z


def mounting_estimate_stats(m: MethodData, truth_deg: list[float] | None = None) -> dict:
    """usbl_mounting_* entries of a method's report: the mounting error (roll, pitch, yaw, deg) its graph had at
    its last fix, with its 1-sigma, and with the simulated one (truth_deg) the largest error of the three
    (usbl_mounting_error_deg, a sweep column); {} when it estimated none."""
    t, v, s = mounting_series(m)
    if not len(t):
        return {}
    out = {"usbl_mounting_final_deg": np.degrees(v[-1]).tolist(), "usbl_mounting_final_std_deg": np.degrees(s[-1]).tolist(),
           "usbl_mounting_fixes": len(t)}  # fmt: skip
    if truth_deg is not None:
        out["usbl_mounting_error_deg"] = float(np.max(np.abs(np.degrees(v[-1]) - np.asarray(truth_deg))))
    return out
