"""Sweep outputs: sweep.csv (one row per run), per-metric plots, a markdown summary."""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coopnav.analysis.figure_save import save  # noqa: E402
from coopnav.analysis.gcs_view import gcs_figures  # noqa: E402
from coopnav.analysis.modem_frames import modem_figures  # noqa: E402
from coopnav.analysis.operator import operator_figures  # noqa: E402
from coopnav.analysis.paper import METHOD_LABELS  # noqa: E402
from coopnav.analysis.run_data import METHODS  # noqa: E402
from coopnav.analysis.sweep_def import COUNTS, METRICS, USBL_METRICS, all_metrics, run_panel  # noqa: E402
from services.acoustic_link.core import FATES  # noqa: E402

METHOD_FIELDS = (*METRICS, *COUNTS)
SURVEY = "survey"  # the columns' prefix and the panel of SURVEY_METRICS (a run's, not a method's)
USBL = "usbl"  # of USBL_METRICS
OPERATOR = "operator"  # of OPERATOR_METRICS
GCS = "gcs"  # of GCS_METRICS
MODEM = "modem"  # of MODEM_METRICS
PANELS = (*METHODS, SURVEY, USBL, OPERATOR, GCS, MODEM)
LABELS = METHOD_LABELS | {SURVEY: "Survey flown (true path)", USBL: "USBL fixes and the USV",
                          OPERATOR: "Operator's commands", GCS: "The ground station's view of the UUV",
                          MODEM: "MAVLink through the modem"}  # fmt: skip
LINK_FIELDS = ("transmissions", "delivered", "delivery_ratio", "delay_mean_s", "delay_p95_s", "delay_max_s")
LINK_FATES = tuple(f for f in FATES if f != "delivered")  # one column each (link_delivered above counts those)


def row_for(run, outcome) -> dict:
    """One CSV row: parameters, seed, each method's numbers, link statistics."""
    rep = outcome.report or {}
    row = {"run_id": run.run_id, "status": outcome.status, "base": run.base, "seed": run.seed}
    row.update(run.params)
    row.update(
        {
            "sensor_grade": rep.get("sensor_grade", ""),
            "distance_m": rep.get("distance_m"),
            "sim_time_s": rep.get("sim_time_s"),
            "wall_s": round(outcome.wall_s, 2),
            "returncode": outcome.returncode,
            "attempts": outcome.attempts,
        }
    )
    methods = rep.get("methods", {})
    for m in METHODS:
        for f in METHOD_FIELDS:
            row[f"{m}_{f}"] = methods.get(m, {}).get(f)
    path, coverage = rep.get("path_following", {}), rep.get("coverage", {})
    row[f"{SURVEY}_cross_track_rms_m"] = path.get("survey_cross_track_rms_m")
    for f in ("coverage_pct", "overlap_pct", "hole_area_m2"):
        row[f"{SURVEY}_{f}"] = coverage.get(f)
    usbl = rep.get("usbl", {}) | rep.get("usv_motion", {}) | rep.get("energy", {})
    for f in USBL_METRICS:
        row[f"{USBL}_{f}"] = usbl.get(f)
    for f, v in operator_figures(rep.get("operator", {})).items():
        row[f"{OPERATOR}_{f}"] = v
    for f, v in gcs_figures(rep.get("ground_station", {})).items():
        row[f"{GCS}_{f}"] = v
    for f, v in modem_figures(rep.get("modem_frames", {})).items():
        row[f"{MODEM}_{f}"] = v
    link = rep.get("link", {})
    for f in LINK_FIELDS:
        row[f"link_{f}"] = link.get(f)
    for fate in LINK_FATES:
        row[f"link_{fate}"] = link["fates"].get(fate, 0) if "fates" in link else None
    return row


def write_all(spec, out: Path, rows: list[dict]) -> list[str]:
    """sweep.csv, a plot per metric and sweep.md from the rows, with the definition's plot settings."""
    if not rows:
        return []
    write_csv(rows, out / "sweep.csv")
    files = ["sweep.csv"]
    names = [a.name for a in spec.axis]
    x = spec.plot.x or (names[0] if names else "")
    series = spec.plot.series or next((n for n in names if n != x), "")
    facets = [n for n in names if n not in (x, series)]
    for metric in spec.plot.metrics:
        if plot_metric(rows, x, series, facets, metric, out / f"sweep_{metric}.png"):
            files.append(f"sweep_{metric}.png")
    if x:
        (out / "sweep.md").write_text(markdown(rows, spec.name, x, series, facets, spec.plot.metrics))
        files.append("sweep.md")
    return [str(out / f) for f in files]


def write_csv(rows: list[dict], path: Path) -> None:
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def read_csv(path: Path, required: tuple[str, ...] = ()) -> list[dict]:
    """A sweep.csv's rows back with their types ("" -> None, True/False, int, float, text).

    ValueError: a `required` column is missing, or a line's cells do not match the header."""
    with open(path, newline="") as f:
        lines = csv.reader(f)
        columns = next(lines, [])
        missing = [c for c in required if c not in columns]
        if missing:
            raise ValueError(f"no column {missing[0]!r}")
        rows = []
        for cells in lines:
            if len(cells) != len(columns):
                raise ValueError(f"line {lines.line_num} has {len(cells)} cells, the header {len(columns)}")
            rows.append({k: _cell(v) for k, v in zip(columns, cells, strict=True)})
    return rows


def _cell(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def sort_key(v):
    return (0, float(v)) if isinstance(v, int | float) else (1, str(v))


REPORTED = ("ok", "skipped", "incomplete")  # run statuses whose metrics count (the run has a report)


def aggregate(rows: list[dict], x: str, series: str, facets: list[str], metric: str, method: str) -> dict:
    """(facet values, series value) -> sorted [(x, mean, std, n)] across seeds."""
    groups: dict = defaultdict(list)
    for r in rows:
        v = _num(r.get(f"{method}_{metric}"))
        if r.get("status") in REPORTED and math.isfinite(v):
            groups[(tuple(r.get(f) for f in facets), r.get(series) if series else "", r.get(x))].append(v)
    out: dict = defaultdict(list)
    for (fv, sv, xv), vals in groups.items():
        out[(fv, sv)].append((xv, float(np.mean(vals)), float(np.std(vals)), len(vals)))
    for k in out:
        out[k].sort(key=lambda t: sort_key(t[0]))
    return dict(out)


def plot_metric(rows: list[dict], x: str, series: str, facets: list[str], metric: str, path: Path) -> bool:
    reported = [r for r in rows if r.get("status") in REPORTED]
    methods = [m for m in PANELS if any(math.isfinite(_num(r.get(f"{m}_{metric}"))) for r in reported)]
    if not methods or not x:
        return False
    facet_vals = sorted(
        {tuple(r.get(f) for f in facets) for r in rows}, key=lambda t: [sort_key(v) for v in t]
    )
    fig, axes = plt.subplots(
        len(facet_vals), len(methods), figsize=(4.6 * len(methods), 3.6 * len(facet_vals)), squeeze=False
    )
    for col, m in enumerate(methods):
        agg = aggregate(rows, x, series, facets, metric, m)
        for row_i, fv in enumerate(facet_vals):
            ax = axes[row_i][col]
            for (gfv, sv), pts in sorted(agg.items(), key=lambda kv: sort_key(kv[0][1])):
                if gfv != fv:
                    continue
                xs = [p[0] for p in pts]
                ax.errorbar(
                    xs,
                    [p[1] for p in pts],
                    yerr=[p[2] for p in pts],
                    marker="o",
                    ms=3,
                    capsize=3,
                    label=f"{series} = {sv}" if series else None,
                )
            title = LABELS.get(m, m)
            if facets:
                title += " · " + ", ".join(f"{f}={v}" for f, v in zip(facets, fv, strict=True))
            ax.set_title(title, fontsize=9)
            ax.set_xlabel(x)
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
            if series:
                ax.legend(fontsize=7)
    fig.suptitle(f"{metric} vs {x} (mean ± std over seeds)")
    save(fig, path, 100, rect=(0, 0, 1, 0.96))
    return True


def _decimals(values: list[float]) -> int:
    """Decimals that show the smallest non-zero value with 3 significant digits (0 to 4)."""
    nonzero = [abs(v) for v in values if v and math.isfinite(v)]
    if not nonzero:
        return 2
    return min(4, max(0, 2 - math.floor(math.log10(min(nonzero)))))


def markdown(
    rows: list[dict], name: str, x: str, series: str, facets: list[str], metrics: list[str], method: str = "coop"
) -> str:
    """One table per metric for the method (a survey metric: the survey flown), mean ± std over seeds, x down,
    series across."""
    seeds = sorted({r.get("seed") for r in rows if r.get("status") in REPORTED} - {None}, key=sort_key)
    over = f"seed{'s' if len(seeds) > 1 else ''} {', '.join(str(s) for s in seeds)}" if seeds else "no runs"
    out = [f"# Sweep {name}: {LABELS.get(method, method)}, mean ± std over {over}", ""]
    for metric in metrics:
        of = run_panel(metric) or method
        agg = aggregate(rows, x, series, facets, metric, of)
        if not agg:
            continue
        spreads = [p[2] for pts in agg.values() for p in pts if p[2] > 0 and math.isfinite(p[2])]
        # enough decimals for the means, and for the smallest spread's first digit (99.72 ± 0.03, not 99.7 ± 0.0)
        nd = max(_decimals([p[1] for pts in agg.values() for p in pts]),
                 min(4, -math.floor(math.log10(min(spreads)))) if spreads else 0)
        what = all_metrics().get(metric, metric)
        out += [f"## {metric}: {what}" + (f" ({LABELS[of]})" if of != method else ""), ""]
        for fv in sorted({k[0] for k in agg}, key=lambda t: [sort_key(v) for v in t]):
            cols = sorted({k[1] for k in agg if k[0] == fv}, key=sort_key)
            xs = sorted({p[0] for k, pts in agg.items() if k[0] == fv for p in pts}, key=sort_key)
            if facets:
                out += [f"### {', '.join(f'{f} = {v}' for f, v in zip(facets, fv, strict=True))}", ""]
            out.append(f"| {x} | " + " | ".join(f"{series} = {c}" if series else metric for c in cols) + " |")
            out.append("|---" * (len(cols) + 1) + "|")
            for xv in xs:
                cells = []
                for c in cols:
                    p = next((p for p in agg.get((fv, c), []) if p[0] == xv), None)
                    cells.append(f"{p[1]:.{nd}f} ± {p[2]:.{nd}f} (n={p[3]})" if p else "—")
                out.append(f"| {xv} | " + " | ".join(cells) + " |")
            out.append("")
    return "\n".join(out)
