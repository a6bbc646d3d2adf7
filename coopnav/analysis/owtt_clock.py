"""The OWTT range bias a navigation estimated (RangeFactorEvent v2 bias_m) against the link's clocks.

The link stamps a beacon's arrival on the UUV's clock and its emission on the USV's, so every range
the UUV computes carries c_nav x (UUV clock - USV clock), with c_nav the sound speed the navigation
believes: that is the bias's truth (acoustic_link.clock_offset_s + clock_drift_ppm 1e-6 t, from the
recorded effective config).  A sound-speed error adds a bias proportional to the range, which this
does not count.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.run_data import MethodData, RunData, estimate_series, final_estimate


def true_bias_m(run: RunData, method: str, t_s: np.ndarray) -> np.ndarray | None:
    """c_nav x the clocks' offset at sim times t_s, m; None without the link's or the method's config."""
    link, nav = run.node_config("acoustic_link"), run.node_config(f"uuv_nav-{method}")
    if not link or not nav:
        return None
    offset_s = link.get("clock_offset_s", 0.0) + link.get("clock_drift_ppm", 0.0) * 1e-6 * np.asarray(t_s)
    return nav.get("owtt", {}).get("sound_speed_mps", 1500.0) * offset_s


def bias_series(m: MethodData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arrival time s, bias m, 1-sigma m) of every range offered to the graph with a bias, in time order."""
    return estimate_series(m.range_factors, lambda e: e.emitted_ns, lambda e: e.arrival_ns * 1e-9,
                           lambda e: e.bias_m, lambda e: e.bias_std_m)  # fmt: skip


def range_scale_series(m: MethodData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arrival time s, the graph's range scale before that range, its 1-sigma) of every range offered with a
    scale (graph.owtt_range_scale; RangeFactorEvent v3), in time order."""
    return estimate_series(m.range_factors, lambda e: e.emitted_ns, lambda e: e.arrival_ns * 1e-9,
                           lambda e: e.range_scale, lambda e: e.range_scale_std)  # fmt: skip


def bias_stats(run: RunData, method: str) -> dict:
    """owtt_bias_* (and owtt_range_scale_*) entries of the method's report; {} when it estimated neither."""
    out = final_estimate(range_scale_series(run.methods[method]), "owtt_range_scale")
    t, b, s = bias_series(run.methods[method])
    if not len(t):
        return out
    out |= {"owtt_bias_final_m": float(b[-1]), "owtt_bias_final_std_m": float(s[-1])}
    truth = true_bias_m(run, method, t)
    if truth is not None:
        err = b - truth
        out |= {"owtt_bias_true_final_m": float(truth[-1]), "owtt_bias_rmse_m": float(np.sqrt(np.mean(err**2))),
                "owtt_bias_within_2sigma": float(np.mean(np.abs(err) <= 2 * s))}  # fmt: skip
    return out
