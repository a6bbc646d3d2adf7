"""Table-5-style renderings of a report: report.md and the terminal summary."""

from __future__ import annotations

import io

from coopnav.analysis.autopilot import autopilot_section
from coopnav.analysis.config_changes import config_changes_section
from coopnav.analysis.gcs_view import gcs_view_section
from coopnav.analysis.modem_frames import modem_frames_section
from coopnav.analysis.operator import operator_section, operator_summary
from coopnav.analysis.paper import METHOD_LABELS, TABLE5

MAX_LEG_ROWS = 60  # path-following legs listed in report.md (report.json has them all)


def _f(x, fmt: str = ".3f") -> str:
    return "—" if x is None else format(x, fmt)


def _rows(report: dict) -> list[list[str]]:
    paper = TABLE5.get(report.get("sensor_grade", ""), {})
    rows = []
    for name, m in report.get("methods", {}).items():
        p = paper.get(name, {})
        label = METHOD_LABELS.get(name, name)
        if m.get("source") == "pose":  # no keyframe trajectory: numbers are from the online pose
            label += " (online pose)"
        if m.get("graph_owtt_ranges"):  # aided by one-way travel time ranges (acoustic_aiding owtt / both)
            label += f" + {m['graph_owtt_ranges']} OWTT ranges"
        rows.append(
            [
                label,
                _f(m.get("mean_pe_pct")),
                _f(p.get("mean_pe_pct")),
                _f(m.get("ate_rmse_m"), ".2f"),
                _f(p.get("ate_m"), ".2f"),
                _f(m.get("final_error_m"), ".2f"),
                _f(m.get("max_error_m"), ".2f"),
                str(m.get("keyframes", 0)),
                f"{m.get('loop_closures_accepted', 0)}/{m.get('loop_closures_rejected', 0)}",
                f"{m.get('usbl_fixes_used', 0)}/{m.get('usbl_fixes_gated', 0)}/{m.get('usbl_fixes_received', 0)}",
            ]
        )
    return rows


HEADER = [
    "method",
    "mean PE %",
    "paper PE %",
    "ATE RMSE m",
    "paper ATE m",
    "final m",
    "max m",
    "KF",
    "LC acc/rej",
    "USBL used/gated/rx",
]


def markdown(report: dict) -> str:
    grade = report.get("sensor_grade", "unknown")
    link = report.get("link", {})
    out = [
        f"# coopnav run report: {report.get('scenario', '?')}",
        "",
        f"Sensor grade **{grade}**, link profile `{report.get('link_profile', '')}`, seed {report.get('seed')}; "
        f"{_f(report.get('sim_time_s'), '.0f')} s simulated, {_f(report.get('distance_m'), '.0f')} m traveled "
        f"(paper: ~2800 m, 57 keyframes besides the origin).",
        "",
        "## Table 5 (ours beside the paper's)",
        "",
        "| " + " | ".join(HEADER) + " |",
        "|" + "---|" * len(HEADER),
    ]
    out += ["| " + " | ".join(r) + " |" for r in _rows(report)]
    out += [
        "",
        f"- ATE: {report.get('ate_definition', '')}.",
        "  The paper's own ATE column comes from its Eq. 5; the extracted formula has no 1/N, "
        "our `ate_eq5_unnormalised_m` in report.json is that form.",
        f"- PE: {report.get('pe_definition', '')}.",
        "- Paper low-cost values use the magnitude-consistent reading of the garbled table "
        "(ATE and PE columns swapped in the extraction).",
        "",
    ]
    extra = []
    for name, m in report.get("methods", {}).items():
        mc = m.get("map_consistency", {})
        tv = m.get("map_vs_terrain", {})
        extra.append(
            f"| {METHOD_LABELS.get(name, name)} | {_f(m.get('ate_eq5_unnormalised_m'), '.2f')} | "
            f"{_f(m.get('ate_yaw_aligned_rmse_m'), '.2f')} / {_f(m.get('ate_se3_aligned_rmse_m'), '.2f')} | "
            f"{_f(m.get('dead_reckoning_ate_rmse_m'), '.2f')} | {_f(m.get('pose_rmse_m'), '.2f')} | "
            f"{_f(mc.get('rms_m'), '.3f')} ({mc.get('overlap_cells', 0)} cells) | {_f(tv.get('rms_m'), '.3f')} |"
        )
    if extra:
        out += [
            "## More per method",
            "",
            "| method | Eq.5 (no 1/N) m | ATE aligned m, heading / SE(3) | its INS part ATE m | online pose RMSE m | "
            "map consistency RMS m | map vs true terrain RMS m |",
            "|---|---|---|---|---|---|---|",
            *extra,
            "",
        ]
    out += survey_sections(report)
    if link.get("transmissions"):
        out += [
            "## Acoustic link",
            "",
            f"{link['transmissions']} transmissions, {link.get('delivered', 0)} delivered "
            f"({100 * link.get('delivery_ratio', 0):.1f} %), delay mean {_f(link.get('delay_mean_s'))} s, "
            f"p95 {_f(link.get('delay_p95_s'))} s; fates: "
            + ", ".join(f"{k} {v}" for k, v in sorted(link.get("fates", {}).items())),
            "",
        ]
    usbl = report.get("usbl", {})
    estimates = [(name, m) for name, m in report.get("methods", {}).items() if "usbl_range_scale_final" in m]
    if "fixes" in usbl:
        out += ["## USBL fixes", "",
                f"{usbl['fixes']} fixes (usv/usbl/fix) against the true transponder: error RMS "
                f"{_f(usbl['fix_error_rms_m'])} m (horizontal {_f(usbl['fix_error_horizontal_rms_m'])} m, p95 "
                f"{_f(usbl['fix_error_horizontal_p95_m'])} m; vertical {_f(usbl['fix_error_vertical_rms_m'])} m) where their "
                f"covariances claim {_f(usbl['fix_std_rms_m'])} m; NEES {usbl['fix_nees_mean']:.2f} on average (3 if the "
                f"covariances fit the errors), {usbl['fix_within_95_pct']:.1f} % within the 95 % bound.", ""]  # fmt: skip
        motion = report.get("usv_motion", {})
        if motion:
            out[-2] += (f" The USV rolled {motion['usv_roll_std_deg']:.2f}° and pitched {motion['usv_pitch_std_deg']:.2f}° "
                        f"(1σ; at most {motion['usv_roll_max_deg']:.1f}° and {motion['usv_pitch_max_deg']:.1f}°) and "
                        f"heaved {motion['usv_heave_std_m']:.3f} m (1σ).")  # fmt: skip
    out += energy_section(report.get("energy", {}), usbl)
    out += autopilot_section(report.get("autopilot", {}))
    out += operator_section(report.get("operator", {}))
    out += gcs_view_section(report.get("ground_station", {}))
    out += modem_frames_section(report.get("modem_frames", {}))
    out += config_changes_section(report.get("config_changes", []))
    mountings = [(name, m) for name, m in report.get("methods", {}).items() if "usbl_mounting_final_deg" in m]
    if "mounting_error_deg" in usbl or mountings:
        out += ["## USBL transceiver mounting", ""]
        if "mounting_error_deg" in usbl:
            out.append("The simulated transceiver was turned by a mounting error its processing did not know: roll, "
                       "pitch, yaw " + ", ".join(f"{a:.3f}" for a in usbl["mounting_error_deg"]) + "°.")
        for name, m in mountings:
            est, std = m["usbl_mounting_final_deg"], m["usbl_mounting_final_std_deg"]
            out.append(f"- {METHOD_LABELS.get(name, name)} estimated it (from {m['usbl_mounting_fixes']} fixes): "
                       + ", ".join(f"{a:.3f} (σ {b:.3f})" for a, b in zip(est, std, strict=True)) + "° at its last fix.")
        out.append("")
    if "range_scale" in usbl or estimates:
        out += ["## USBL ranges", ""]
        if "range_scale" in usbl:
            out.append(
                f"{usbl['valid']} of {usbl['measurements']} pings answered; slant range minus the true distance: "
                f"mean {_f(usbl['range_residual_mean_m'])} m, σ {_f(usbl['range_residual_std_m'])} m; range scale "
                f"{usbl['range_scale']:.5f} (a sound speed the device gets wrong by x % scales every range by x %)."
            )
        for name, m in estimates:  # a replay has the estimate without the raw measurements
            out.append(f"- {METHOD_LABELS.get(name, name)} estimated the range scale (from "
                       f"{m['usbl_range_scale_fixes']} fixes): {m['usbl_range_scale_final']:.5f} "
                       f"(σ {m['usbl_range_scale_final_std']:.5f}) at its last fix.")  # fmt: skip
        out.append("")
    ranges = [(name, m) for name, m in report.get("methods", {}).items() if m.get("owtt_ranges_received")]
    if ranges:
        out += ["## One-way travel time ranges", ""]
        for name, m in ranges:
            line = (f"- {METHOD_LABELS.get(name, name)}: {m.get('owtt_ranges_used', 0)} of "
                    f"{m['owtt_ranges_received']} used, {m.get('owtt_ranges_gated', 0)} gated")  # fmt: skip
            if "owtt_range_scale_final" in m:
                line += (f"; range scale at the end {m['owtt_range_scale_final']:.5f} "
                         f"(σ {m['owtt_range_scale_final_std']:.5f})")  # fmt: skip
            if "owtt_bias_final_m" in m:
                line += (f"; range bias at the end {_f(m['owtt_bias_final_m'])} m "
                         f"(σ {_f(m.get('owtt_bias_final_std_m'))})")  # fmt: skip
            if "owtt_bias_true_final_m" in m:
                line += (f", the clocks' {_f(m['owtt_bias_true_final_m'])} m; RMS error over the ranges "
                         f"{_f(m.get('owtt_bias_rmse_m'))} m, {100 * m.get('owtt_bias_within_2sigma', 0):.0f} % "
                         "within 2σ")  # fmt: skip
            out.append(line + ".")
        out.append("")
    currents = [(name, m) for name, m in report.get("methods", {}).items() if "current_rmse_mps" in m]
    if currents:
        out += ["## Ocean current (DVL water track)", ""]
        out += [f"- {METHOD_LABELS.get(name, name)}: RMS error {1000 * m['current_rmse_mps']:.1f} mm/s over "
                f"{m['current_samples']} poses; at the end {1000 * m['current_final_error_mps']:.1f} mm/s "
                f"(1-sigma {1000 * m['current_final_std_mps']:.1f} mm/s)." for name, m in currents]  # fmt: skip
        out.append("")
    judged = [(name, m["pose_consistency"]) for name, m in report.get("methods", {}).items()
              if m.get("pose_consistency", {}).get("samples")]
    if judged:
        out += ["## Is the published covariance believable?", "",
                "Horizontal NEES of each online pose against the truth, with its own covariance "
                "(`coopnav/analysis/pose_consistency.py`); a consistent estimate has a mean of 2, 95 % of "
                "the poses within the chi-square 95 % bound, and an RMS error equal to its RMS sigma.", "",
                "| method | poses | mean NEES (2) | within 95 % bound | RMS error m | RMS reported sigma m |",
                "|---|---|---|---|---|---|"]
        out += [f"| {METHOD_LABELS.get(name, name)} | {c['samples']} | {_f(c['nees_xy_mean'], '.2f')} | "
                f"{_f(c['within_95_pct'], '.1f')} % | {_f(c['error_xy_rms_m'])} | {_f(c['std_xy_rms_m'])} |"
                for name, c in judged]  # fmt: skip
        out.append("")
    out += loop_truth_section(report)
    if report.get("supervision"):
        out += ["## Supervision", "", "Nodes that did not run from start to end (supervisor events, sim time):", ""]
        out += [f"- {line}" for line in supervision_lines(report)] + [""]
    if report.get("missing") or report.get("problems"):
        out += (
            ["## Missing or damaged", ""]
            + [f"- {x}" for x in report.get("missing", []) + report.get("problems", [])]
            + [""]
        )
    figs = report.get("files", {}).get("plots", [])
    if figs:
        out += ["## Figures", ""] + [f"![{f}]({f})" for f in figs] + [""]
    return "\n".join(out)


def loop_truth_section(report: dict) -> list[str]:
    """The accepted loop closures against the true relative pose, and their NEES (coopnav/analysis/loop_truth.py)."""
    judged = [(name, m["loop_truth"]) for name, m in report.get("methods", {}).items()
              if m.get("loop_truth", {}).get("accepted")]  # fmt: skip
    if not judged:
        return []
    out = ["## Loop closures against the truth", "",
           "Each accepted registration's relative pose against the true one at its two keyframes' times, and its "
           "NEES with the information it entered the graph with (6 dof: a mean of 6 and 95 % within the chi-square "
           "95 % bound if that information is believable; a mean below 6: conservative), and the rejected attempts' "
           "errors by the gate that turned them away (those with no overlap to register left out).", "",
           "| method | accepted | error median m (p95) | error median deg (p95) | mean NEES (6) | within 95 % bound | "
           "rejected: count, median error m / deg |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, lt in judged:
        rejected = "; ".join(f"{reason} {r['count']}, {_f(r['translation_error_median_m'], '.2f')} / "
                             f"{_f(r['rotation_error_median_deg'], '.2f')}"
                             for reason, r in lt.get("rejected_by_reason", {}).items()) or "none"  # fmt: skip
        out.append(f"| {METHOD_LABELS.get(name, name)} | {lt['accepted']} | {_f(lt['translation_error_median_m'])} "
                   f"({_f(lt['translation_error_p95_m'])}) | {_f(lt['rotation_error_median_deg'])} "
                   f"({_f(lt['rotation_error_p95_deg'])}) | {_f(lt['nees_mean'], '.2f')} | "
                   f"{_f(lt['within_95_pct'], '.1f')} % | {rejected} |")  # fmt: skip
    return [*out, ""]


def supervision_lines(report: dict) -> list[str]:
    """One line per supervisor event that says a node did not run through: "12.3 s uuv_nav-coop crash (exit 1)"."""
    out = []
    for e in report.get("supervision", []):
        code = f" (exit {e['exit_code']})" if e["event"] in ("exit", "crash", "give_up") else ""
        detail = f": {e['detail']}" if e.get("detail") else ""
        out.append(f"{e['t_s']:.1f} s {e['node']} {e['event']}{code}{detail}")
    return out


def summary_table(report: dict) -> str:
    """The terminal summary `coopnav up` prints at the end (plain text, rich layout)."""
    from rich.console import Console
    from rich.table import Table

    title = (
        f"{report.get('scenario', '?')} · {report.get('sensor_grade', '?')} · "
        f"{_f(report.get('distance_m'), '.0f')} m traveled"
    )
    table = Table(title=title, title_justify="left")
    for i, h in enumerate(HEADER):
        table.add_column(h, justify="left" if i == 0 else "right")
    rows = _rows(report)
    for r in rows:
        table.add_row(*r)
    if not rows:
        table.add_row("(no navigation output)", *[""] * (len(HEADER) - 1))
    buf = io.StringIO()
    Console(file=buf, width=140, force_terminal=False, color_system=None).print(table)
    energy = report.get("energy", {})
    spent = [f"{v.upper()} {energy[f'{v}_energy_wh']:.0f} Wh (propulsion {energy[f'{v}_propulsion_wh']:.0f}) over "
             f"{_f(energy.get(f'{v}_distance_m'), '.0f')} m"
             + (f", battery cut off at {energy[f'{v}_cutoff_s']:.0f} s" if f"{v}_cutoff_s" in energy else "")
             for v in ("uuv", "usv") if f"{v}_energy_wh" in energy]  # fmt: skip
    notes = [f"energy: {', '.join(spent)}"] if spent else []
    notes += operator_summary(report.get("operator", {}))
    notes += [f"! {x}" for x in report.get("missing", []) + report.get("problems", []) + supervision_lines(report)]
    return buf.getvalue().rstrip() + ("\n" + "\n".join(notes) if notes else "")


def survey_sections(report: dict) -> list[str]:
    """report.md's sections on the survey flown: path following (per leg), coverage, the plan's own coverage."""
    out: list[str] = []
    pf = report.get("path_following", {})
    if pf:
        out += [
            "## Path following",
            "",
            f"The true path's horizontal distance from the planned track: RMS {_f(pf.get('cross_track_rms_m'), '.2f')} m, "
            f"p95 {_f(pf.get('cross_track_p95_m'), '.2f')} m, max {_f(pf.get('cross_track_max_m'), '.2f')} m "
            f"({pf.get('samples', 0)} samples, one per second; guidance on `{report.get('guidance_source', '?')}`); "
            f"on the survey legs alone (the transit left out) RMS {_f(pf.get('survey_cross_track_rms_m'), '.2f')} m, "
            f"max {_f(pf.get('survey_cross_track_max_m'), '.2f')} m.",
            "",
            "| leg | kind | length m | samples | RMS m | p95 m | max m |",
            "|---|---|---|---|---|---|---|",
            *(f"| {leg['leg']} | {leg['kind']} | {leg['length_m']:.0f} | {leg['samples']} | {_f(leg.get('rms_m'), '.2f')} | "
              f"{_f(leg.get('p95_m'), '.2f')} | {_f(leg.get('max_m'), '.2f')} |" for leg in pf.get("legs", [])[:MAX_LEG_ROWS]),
            *([f"\n({len(pf['legs']) - MAX_LEG_ROWS} more legs in report.json)"] if len(pf.get("legs", [])) > MAX_LEG_ROWS else []),
            "",
        ]
    cov = report.get("coverage", {})
    if cov:
        out += [
            "## Survey coverage",
            "",
            f"Multibeam soundings of the usable swath ({_f(cov.get('usable_swath_m'), '.1f')} m, {cov.get('usable_swath_source')}) "
            f"placed with the true pose on {_f(cov.get('cell_m'), '.1f')} m cells, against the planned area "
            f"({_f(cov.get('planned_area_m2'), '.0f')} m², half a swath either side of the survey lines): "
            f"**{_f(cov.get('coverage_pct'), '.2f')} % covered**, {_f(cov.get('overlap_pct'), '.1f')} % sounded from two or more "
            f"lines (the plan: {_f(cov.get('planned_overlap_pct'), '.1f')} %), {cov.get('holes', 0)} holes of {_f(cov.get('min_hole_m2'), '.0f')} m² or more; "
            f"unsounded {_f(cov.get('hole_area_m2'), '.0f')} m² in all, the largest gap {_f(cov.get('largest_hole_m2'), '.0f')} m²; "
            f"median {_f(cov.get('soundings_per_m2_median'), '.1f')} soundings per m² ({cov.get('pings', 0)} pings).",
            "",
        ]
    plan = report.get("planned_coverage", {})
    if plan:
        out += [
            "The plan flown exactly over this seafloor (level, on its lines, at its altitude as the DVL measures it): "
            f"{_f(plan.get('coverage_pct'), '.2f')} % covered, {_f(plan.get('overlap_pct'), '.1f')} % from two or more lines, "
            f"unsounded {_f(plan.get('hole_area_m2'), '.0f')} m²"
            + (f"; the narrowest overlap of adjacent lines {_f(plan.get('min_line_overlap_m'), '.1f')} m at north "
               f"{plan['min_line_overlap_at_m'][0]:.0f}, east {plan['min_line_overlap_at_m'][1]:.0f} m (on a flat seafloor "
               f"{_f(plan.get('flat_line_overlap_m'), '.1f')} m)" if "min_line_overlap_m" in plan else "")
            + ".",
            "",
        ]
    return out


def energy_section(energy: dict, usbl: dict) -> list[str]:
    """report.md's "Energy": what each vehicle spent over the distance it went (report.json energy)."""
    rows = [v for v in ("uuv", "usv") if f"{v}_energy_wh" in energy]
    if not rows:
        return []
    out = ["## Energy", "",
           "| vehicle | distance m | propulsion Wh | hotel Wh | total Wh | mean propulsion W | propulsion Wh/km | battery Wh | left % |",
           "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    columns = (("distance_m", ".0f"), ("propulsion_wh", ".1f"), ("hotel_wh", ".1f"), ("energy_wh", ".1f"),
               ("mean_propulsion_w", ".1f"), ("propulsion_wh_per_km", ".1f"), ("battery_wh", ".0f"),
               ("battery_left_pct", ".1f"))  # fmt: skip
    for v in rows:
        out.append(f"| {v.upper()} | " + " | ".join(_f(energy.get(f"{v}_{k}"), fmt) for k, fmt in columns) + " |")
    note = ("The simulator's accounting (sim/energy/<vehicle>): thrusters by actuator-disk theory over an "
            "efficiency, plus a constant hotel load (services/sim/energy.py).")
    if "slant_range_mean_m" in usbl:
        note += (f" The USV kept the UUV at {usbl['slant_range_mean_m']:.0f} m slant range on average "
                 f"(p95 {usbl['slant_range_p95_m']:.0f} m, at most {usbl['slant_range_max_m']:.0f} m).")
    for v in rows:
        if f"{v}_cutoff_s" in energy:
            note += (f" The {v.upper()}'s battery reached its cut-off at {energy[f'{v}_cutoff_s']:.1f} s: dark from "
                     "then on (no thrust, sensors or modem).")
    return [*out, "", note, ""]
