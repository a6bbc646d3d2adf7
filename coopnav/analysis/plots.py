"""Report figures (matplotlib, Agg): top views (paper Figs. 8/10), ATE over time
(Fig. 11), PE over distance (Fig. 12), acoustic link delivery and delay, the OWTT range bias, the
estimated ocean current, the survey's multibeam coverage (plot_coverage.py), the vehicles' energy."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coopnav.analysis.coverage import run_coverage  # noqa: E402
from coopnav.analysis.current import current_series  # noqa: E402
from coopnav.analysis.energy import VEHICLES, energy_series  # noqa: E402
from coopnav.analysis.figure_save import save  # noqa: E402
from coopnav.analysis.metrics import ErrorSeries  # noqa: E402
from coopnav.analysis.owtt_clock import bias_series, range_scale_series, true_bias_m  # noqa: E402
from coopnav.analysis.owtt_residuals import range_residuals  # noqa: E402
from coopnav.analysis.owtt_residuals import true_ranges as owtt_true_ranges  # noqa: E402
from coopnav.analysis.paper import METHOD_LABELS  # noqa: E402
from coopnav.analysis.run_data import RunData  # noqa: E402
from coopnav.analysis.usbl_residuals import mounting_series, scale_series, true_mounting_deg, true_ranges  # noqa: E402

COLORS = {"ins": "tab:red", "terrain": "tab:orange", "coop": "tab:blue"}
DPI = 110


def _color(name: str) -> str:
    return COLORS.get(name, "tab:purple")


def _seafloor(ax, run: RunData) -> None:
    g = run.terrain
    if g is None or not g.rows or not g.cols:
        return
    depth = np.asarray(g.depth_m, dtype=float).reshape(g.rows, g.cols)
    half = g.cell_size_m / 2
    extent = (
        g.origin_east_m - half,
        g.origin_east_m + (g.cols - 1) * g.cell_size_m + half,
        g.origin_north_m - half,
        g.origin_north_m + (g.rows - 1) * g.cell_size_m + half,
    )
    im = ax.imshow(
        depth, origin="lower", extent=extent, cmap="viridis_r", alpha=0.75, interpolation="nearest"
    )
    ax.figure.colorbar(im, ax=ax, shrink=0.7, label="depth (m)")


def _zoom_to_paths(ax, run: RunData, margin: float = 40.0) -> None:
    pts = [run.truth.p] + [m.keyframes.p for m in run.methods.values() if len(m.keyframes)]
    pts = [p for p in pts if len(p)]
    if not pts:
        return
    a = np.vstack(pts)
    lo, hi = a[:, :2].min(axis=0) - margin, a[:, :2].max(axis=0) + margin
    half = (hi - lo).max() / 2  # a square window: equal aspect without empty panel space
    mid = (lo + hi) / 2
    ax.set_xlim(mid[1] - half, mid[1] + half)
    ax.set_ylim(mid[0] - half, mid[0] + half)


def top_view(run: RunData, path: Path) -> None:
    """One panel per method over the seafloor: ground truth, the estimate, its accepted loop closures."""
    names = [n for n, m in run.methods.items() if len(m.keyframes) or len(m.pose_t)] or ["(none)"]
    fig, axes = plt.subplots(1, len(names), figsize=(6.2 * len(names), 5.8), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        _seafloor(ax, run)
        if len(run.usv_truth):
            ax.plot(
                run.usv_truth.p[:, 1],
                run.usv_truth.p[:, 0],
                color="0.5",
                lw=0.8,
                ls="--",
                label="USV (truth)",
            )
        if len(run.truth):
            ax.plot(run.truth.p[:, 1], run.truth.p[:, 0], color="k", lw=1.2, label="UUV ground truth")
        m = run.methods.get(name)
        if m is not None:
            if len(m.pose_t):
                p = m.pose.p
                ax.plot(p[:, 1], p[:, 0], color=_color(name), lw=0.7, alpha=0.6)
            kf = m.keyframes
            if len(kf):
                ax.plot(
                    kf.p[:, 1],
                    kf.p[:, 0],
                    "o-",
                    color=_color(name),
                    ms=3,
                    lw=1.0,
                    label=f"{METHOD_LABELS.get(name, name)} keyframes",
                )
                pos = {int(i): kf.p[k] for k, i in enumerate(m.keyframe_index)}
                first = True
                for e in m.loop_closures:
                    a, b = pos.get(int(e.source_index)), pos.get(int(e.target_index))
                    if e.accepted and a is not None and b is not None:
                        ax.plot(
                            [a[1], b[1]],
                            [a[0], b[0]],
                            color="magenta",
                            lw=1.0,
                            label="loop closure" if first else None,
                        )
                        first = False
            used = [e for e in m.usbl_factors if e.status == "used"]
            if used:
                ax.plot(
                    [e.position.y for e in used],
                    [e.position.x for e in used],
                    ".",
                    color="white",
                    mec="0.25",  # a dark rim: visible in the legend's white box too
                    mew=0.3,
                    ms=2.5,
                    alpha=0.7,
                    zorder=1.5,
                    label="USBL fixes used",
                )
        ax.set_title(METHOD_LABELS.get(name, name))
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        _zoom_to_paths(ax, run)
        ax.set_aspect("equal", adjustable="box")
        if ax.get_legend_handles_labels()[0]:
            # below the panel: never over a path, and no "best" placement, which scores every path vertex
            # (seconds on a full mission)
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=3, fontsize=7, frameon=False)
    fig.suptitle(f"{run.scenario_name or 'run'} ({run.sensor_grade or '?'}): top view")
    save(fig, path, DPI, rect=(0, 0, 1, 0.95), crop=True)


def _finish(fig, axes, path: Path) -> None:
    """Grid and legend (when something is labelled) on each axis, then save and close."""
    for a in axes:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    save(fig, path, DPI)


def ate_over_time(series: dict[str, ErrorSeries], path: Path) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for name, s in series.items():
        if not len(s.t):
            continue
        a1.plot(s.t / 60, s.error_m, "o-", ms=2.5, color=_color(name), label=METHOD_LABELS.get(name, name))
        a2.plot(s.t / 60, s.cumulative_ate_rmse(), color=_color(name), label=METHOD_LABELS.get(name, name))
    a1.set_ylabel("keyframe position error (m)")
    a2.set_ylabel("ATE RMSE so far (m)")
    a2.set_xlabel("time (min)")
    a1.set_title("Absolute trajectory error over time (final optimised keyframes)")
    _finish(fig, (a1, a2), path)


def pe_over_distance(series: dict[str, ErrorSeries], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, s in series.items():
        pe = s.pe_pct
        ok = np.isfinite(pe)
        if np.any(ok):
            ax.plot(
                s.distance_m[ok] / 1000,
                pe[ok],
                "o-",
                ms=2.5,
                color=_color(name),
                label=METHOD_LABELS.get(name, name),
            )
    ax.set_xlabel("distance traveled (km)")
    ax.set_ylabel("position error / distance (%)")
    ax.set_title("Percent error at distance traveled")
    _finish(fig, (ax,), path)


def link_timeline(run: RunData, path: Path, window_s: float = 60.0) -> None:
    tx = sorted(run.transmissions, key=lambda t: t.tx_ns)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for direction, color in (("usv_to_uuv", "tab:blue"), ("uuv_to_usv", "tab:green")):
        d = [t for t in tx if t.direction == direction]
        if not d:
            continue
        t = np.array([x.tx_ns for x in d]) * 1e-9 / 60
        ok = np.array([x.delivered for x in d], dtype=float)
        # delivery ratio over a trailing window of window_s seconds (cumulative sums, O(n log n))
        start = np.searchsorted(t, t - window_s / 60, side="left")
        csum = np.concatenate([[0.0], np.cumsum(ok)])
        end = np.arange(1, len(t) + 1)
        ratio = (csum[end] - csum[start]) / (end - start)
        a1.plot(t, ratio, color=color, label=f"{direction} (delivered, {window_s:.0f} s window)")
        lost = ok == 0
        a1.plot(t[lost], np.zeros(lost.sum()), "x", color=color, ms=3)
        dl = np.array([x.delay_s for x in d])
        a2.plot(t[~lost], dl[~lost], ".", ms=3, color=color, label=direction)
    a1.set_ylim(-0.05, 1.05)
    a1.set_ylabel("delivery ratio (x = lost)")
    a2.set_ylabel("delay (s)")
    a2.set_xlabel("time (min)")
    a1.set_title("Acoustic link: delivery and delay")
    _finish(fig, (a1, a2), path)


def energy_timeline(run: RunData, path: Path) -> bool:
    """Each vehicle's energy used so far and its propulsion power (sim/energy/<vehicle>); False without them."""
    curves = [(v, energy_series(run, v)) for v in VEHICLES]
    curves = [(v, c) for v, c in curves if len(c[0])]
    if not curves:
        return False
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for (v, (t, wh, w)), color in zip(curves, ("tab:blue", "tab:green"), strict=False):
        a1.plot(t / 60, wh, color=color, label=v.upper())
        a2.plot(t / 60, w, color=color, lw=0.8, label=f"{v.upper()} propulsion")
    a1.set_ylabel("energy used (Wh, propulsion + hotel)")
    a2.set_ylabel("propulsion power (W)")
    a2.set_xlabel("time (min)")
    a1.set_title("Energy: the vehicles' batteries (simulator's accounting)")
    _finish(fig, (a1, a2), path)
    return True


def owtt_bias(run: RunData, method: str, series: tuple, path: Path) -> None:
    """The range bias the navigation estimated (`series` = bias_series: before each range, +-2 sigma) and the
    clocks' truth."""
    t, b, s = series
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.fill_between(t / 60, b - 2 * s, b + 2 * s, color=_color(method), alpha=0.2, label="+-2 sigma")
    ax.plot(t / 60, b, color=_color(method), label=f"{METHOD_LABELS.get(method, method)}: estimated")
    truth = true_bias_m(run, method, t)
    if truth is not None:
        ax.plot(t / 60, truth, "k--", lw=1, label="sound speed x clock offset (the link's)")
    ax.set_xlabel("time (min)")
    ax.set_ylabel("OWTT range bias (m)")
    ax.set_title("One-way travel time: the modems' clock offset as a range bias")
    _finish(fig, (ax,), path)


def owtt_residuals(method: str, residuals: tuple, path: Path) -> None:
    """Every range minus the true transducer-to-transducer distance (`residuals` = range_residuals), used and
    gated."""
    t, r, used = residuals
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t[used] / 60, r[used], ".", ms=3, color=_color(method), label=f"used ({used.sum()})")
    ax.plot(t[~used] / 60, r[~used], "x", ms=4, color="tab:red", label=f"gated or refused ({(~used).sum()})")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time (min)")
    ax.set_ylabel("range - true distance (m)")
    ax.set_title(f"One-way travel time ranges against the truth ({METHOD_LABELS.get(method, method)})")
    _finish(fig, (ax,), path)


def range_scale(method: str, series: tuple, reference: tuple | None, title: str, path: Path) -> None:
    """A range scale the navigation estimated (`series` = (t s, scale before each measurement, its 1-sigma):
    +-2 sigma) against each measurement's measured / true range (`reference` = (t s, measured m, true m)) and
    their least-squares scale."""
    t, k, s = series
    fig, ax = plt.subplots(figsize=(8, 4))
    if reference is not None and len(reference[0]):
        tr, measured, truth = reference
        ax.plot(tr / 60, measured / truth, ".", ms=1.5, color="0.6", label="each: measured / true range")
        ax.axhline(float(np.dot(measured, truth) / np.dot(truth, truth)), color="k", ls="--", lw=1,
                   label="least-squares scale of all")
    ax.fill_between(t / 60, k - 2 * s, k + 2 * s, color=_color(method), alpha=0.2, label="+-2 sigma")
    ax.plot(t / 60, k, color=_color(method), label=f"{METHOD_LABELS.get(method, method)}: estimated")
    settled = len(k) // 20  # the span of the estimate once past its first measurements (the prior is +-2 %)
    lo, hi = np.percentile(np.concatenate([k[settled:] - 2 * s[settled:], k[settled:] + 2 * s[settled:]]), [0, 100])
    pad = max(hi - lo, 2e-3)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("time (min)")
    ax.set_ylabel("range scale (-)")
    ax.set_title(title)
    _finish(fig, (ax,), path)


def usbl_mounting(method: str, series: tuple, truth_deg: list[float] | None, path: Path) -> None:
    """The USBL head's mounting error the navigation estimated (`series` = mounting_series: before each fix, rad,
    +-2 sigma), roll, pitch and yaw, against the simulated one."""
    t, m, s = series
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        v, w = np.degrees(m[:, k]), np.degrees(s[:, k])
        first = k == 0  # one legend, on the top panel
        ax.fill_between(t / 60, v - 2 * w, v + 2 * w, color=_color(method), alpha=0.2,
                        label="+-2 sigma" if first else None)
        ax.plot(t / 60, v, color=_color(method), label=f"{METHOD_LABELS.get(method, method)}: estimated" if first else None)
        if truth_deg is not None:
            ax.axhline(truth_deg[k], color="k", ls="--", lw=1, label="simulated" if first else None)
        settled = len(v) // 20  # past the first fixes (the prior is +-1.1 deg)
        lo, hi = np.percentile(np.concatenate([v[settled:] - 2 * w[settled:], v[settled:] + 2 * w[settled:]]), [0, 100])
        pad = max(hi - lo, 0.05)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{name} (deg)")
    axes[-1].set_xlabel("time (min)")
    axes[0].set_title("USBL: the transceiver's mounting error")
    _finish(fig, tuple(axes), path)


def current_estimate(run: RunData, path: Path) -> bool:
    """Each method's current estimate (+-2 sigma) against the truth at the vehicle; False: no method has one."""
    estimates = {name: current_series(m) for name, m in run.methods.items() if m.current}
    if not estimates:
        return False
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, (t, c, s) in estimates.items():
        for k, ax in enumerate(axes):
            ax.fill_between(t / 60, c[:, k] - 2 * s[:, k], c[:, k] + 2 * s[:, k], color=_color(name), alpha=0.15)
            ax.plot(t / 60, c[:, k], color=_color(name), label=f"{METHOD_LABELS.get(name, name)} (+-2 sigma)")
    truth = np.array(run.truth_current).reshape(-1, 3)  # (t s, north, east) rows
    for k, ax in enumerate(axes):
        if len(truth):
            ax.plot(truth[:, 0] / 60, truth[:, 1 + k], "k--", lw=1, label="truth at the vehicle")
        ax.set_ylabel(f"current {'north' if k == 0 else 'east'} (m/s)")
        ax.set_ylim(*_current_limits(estimates, truth[:, 1:], k))
    axes[1].set_xlabel("time (min)")
    axes[0].set_title("Ocean current estimated with DVL water track")
    _finish(fig, axes, path)
    return True


def _current_limits(estimates: dict, truth: np.ndarray, k: int) -> tuple[float, float]:
    """The estimates after their first minute and the truth, with a margin (the prior's 0.3 m/s would hide them)."""
    values = [c[t >= t[0] + 60, k] for t, c, _ in estimates.values()] + [truth[:, k]]
    v = np.concatenate(values)
    v = v[np.isfinite(v)]
    if not len(v):
        return -0.5, 0.5
    lo, hi = float(v.min()), float(v.max())
    pad = max(0.2 * (hi - lo), 0.01)
    return lo - pad, hi + pad


def write_all(run: RunData, series: dict[str, ErrorSeries], out: Path) -> list[str]:
    files = []
    top_view(run, out / "top_view.png")
    files.append("top_view.png")
    if series:
        ate_over_time(series, out / "ate_over_time.png")
        pe_over_distance(series, out / "pe_over_distance.png")
        files += ["ate_over_time.png", "pe_over_distance.png"]
    if run.transmissions:
        link_timeline(run, out / "link.png")
        files.append("link.png")
    if energy_timeline(run, out / "energy.png"):
        files.append("energy.png")
    if current_estimate(run, out / "current.png"):
        files.append("current.png")
    figures, arrays = run_coverage(run)
    if figures:
        from coopnav.analysis.plot_coverage import coverage_map

        coverage_map(run, figures, arrays, out / "coverage.png", DPI)
        files.append("coverage.png")
    for method in run.methods:
        residuals = range_residuals(run, method)
        if residuals is not None and len(residuals[0]):
            owtt_residuals(method, residuals, out / f"owtt_residuals_{method}.png")
            files.append(f"owtt_residuals_{method}.png")
        bias = bias_series(run.methods[method])
        if len(bias[0]):
            owtt_bias(run, method, bias, out / f"owtt_bias_{method}.png")
            files.append(f"owtt_bias_{method}.png")
        scale = scale_series(run.methods[method])
        if len(scale[0]):
            pings = true_ranges(run)
            range_scale(method, scale, None if pings is None else pings[:3], "USBL: the sound-speed error as a range scale",
                        out / f"usbl_range_scale_{method}.png")
            files.append(f"usbl_range_scale_{method}.png")
        mounting = mounting_series(run.methods[method])
        if len(mounting[0]):
            usbl_mounting(method, mounting, true_mounting_deg(run), out / f"usbl_mounting_{method}.png")
            files.append(f"usbl_mounting_{method}.png")
        scale = range_scale_series(run.methods[method])
        if len(scale[0]):
            ranges = owtt_true_ranges(run, method)
            range_scale(method, scale, None if ranges is None else ranges[:3],
                        "One-way travel time: the sound-speed error as a range scale",
                        out / f"owtt_range_scale_{method}.png")
            files.append(f"owtt_range_scale_{method}.png")
    return files
