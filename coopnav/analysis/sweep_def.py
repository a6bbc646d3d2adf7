"""Sweep definitions: a grid of scenario variations × seeds, expanded into runs.

[sweep]
name = "acoustic-delay"
base = "paper-high"            # scenario name or file (an axis may vary it: key = "base")
seeds = [1, 2, 3]              # every grid point is repeated with each seed (scenario.seed)
duration_s = 1800              # optional: scenario.duration_s of every run
jobs = 0                       # optional: runs in parallel (0 = by cores)
timeout_s = 7200               # optional: wall-clock limit of one run
retries = 1                    # optional: a run that failed (no report) or timed out is run again this
                               # many times; each failed attempt's files move to <run>/attempt-<k>/
command = [...]                # optional: launcher template ({scenario} {out} {port} {python})

[sweep.set]                    # fixed overrides, dotted paths into the scenario TOML
"nodes.acoustic_link.config.propagation_delay" = true

[[sweep.axis]]                 # one grid dimension: a key and its values ...
name = "latency_s"
key = "nodes.acoustic_link.config.latency_s"
values = [0, 1, 2, 5]

[[sweep.axis]]                 # ... or display values with one or more keys set in step
name = "loss_pct"
values = [0, 10, 30, 50]
set = { "nodes.acoustic_link.config.p_max" = [1.0, 0.9, 0.7, 0.5] }

[sweep.plot]                   # optional: x axis, one line per series value, one panel row per facet
x = "latency_s"
series = "loss_pct"
metrics = ["ate_rmse_m", "pose_rmse_m"]  # optional: one plot and one sweep.md table each (METRICS,
                                         # SURVEY_METRICS, USBL_METRICS)
"""

from __future__ import annotations

import copy
import itertools
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, model_validator

from coopnav.config import ConfigError, StrictModel, format_validation_error, scenario_path

BASE_KEY = "base"  # the axis key that varies the base scenario file itself
# The per-method numbers of report.json that a sweep tabulates and may plot (sweep.csv: <method>_<metric>).
METRICS = {
    "ate_rmse_m": "ATE RMSE of the final keyframes (m)",
    "ate_yaw_aligned_rmse_m": "ATE RMSE after the best rotation about the vertical and shift onto the truth (m)",
    "ate_se3_aligned_rmse_m": "ATE RMSE after the best rigid motion onto the truth, as evo_ape -a (m)",
    "mean_pe_pct": "mean PE (% of distance traveled)",
    "final_error_m": "final keyframe error (m)",
    "max_error_m": "largest keyframe error (m)",
    "pose_rmse_m": "RMSE of the online pose stream, each pose as published (m)",
    "loop_error_median_m": "median error of the accepted loop closures against the true relative pose (m)",
    "loop_nees_mean": "mean NEES of the accepted loop closures with their own information (6 if believable)",
    "pose_final_error_m": "error of the last online pose (m)",
    "pose_nees_xy_mean": "mean horizontal NEES of the online poses with their own covariance (2 if consistent)",
    "pose_within_95_pct": "online poses within the chi-square 95 % bound of their covariance (%, 95 if consistent)",
    "usbl_latency_mean_s": "mean delivery latency of the USBL fixes received (s)",
    "owtt_bias_rmse_m": "RMS error of the OWTT range bias estimated against the link's clocks (m)",
    "usbl_mounting_error_deg": "largest error of the USBL mounting error estimated at the last fix, of roll, pitch "
    "and yaw (deg)",
}
# The run's own figures of the survey flown (report.json path_following and coverage; sweep.csv:
# survey_<metric>), judged on the true path whatever the estimates: plotted as one more panel, "survey".
SURVEY_METRICS = {
    "cross_track_rms_m": "RMS distance of the true path from the planned survey legs, transit left out (m)",
    "coverage_pct": "planned survey area sounded by the usable multibeam swath (%)",
    "overlap_pct": "planned survey area sounded from two or more lines (%)",
    "hole_area_m2": "planned survey area left unsounded (m²)",
}
USBL_METRICS = {  # a run's too: the fixes the USV sends, how it moves, what it spends (report.json usbl, usv_motion, energy)
    "fix_error_rms_m": "RMS error of the USBL fixes against the true transponder position (m)",
    "fix_error_horizontal_rms_m": "horizontal RMS error of the USBL fixes (m)",
    "fix_nees_mean": "mean NEES of the USBL fixes with their own covariance (3 if consistent)",
    "fix_within_95_pct": "USBL fixes within the chi-square 95 % bound of their covariance (%, 95 if consistent)",
    "usv_roll_std_deg": "the USV's roll, standard deviation (deg)",
    "usv_pitch_std_deg": "the USV's pitch, standard deviation (deg)",
    "usv_heave_std_m": "the USV's heave, standard deviation (m)",
    "slant_range_mean_m": "mean slant range of the USBL pings answered (m)",
    "usv_propulsion_wh": "the USV's propulsion energy over the run (Wh)",
    "usv_energy_wh": "the USV's energy over the run, propulsion and hotel load (Wh)",
    "usv_distance_m": "the USV's distance sailed (m, true path)",
    "uuv_energy_wh": "the UUV's energy over the run, propulsion and hotel load (Wh)",
    "uuv_battery_left_pct": "the charge the UUV's battery monitor read last (%)",
    "uuv_cutoff_s": "when the UUV's battery cut-off left it dark (sim s; empty if it never did)",
}
OPERATOR_METRICS = {  # a scripted operator's commands (report.json operator; empty without one)
    "answer_s": "mean time from a command's first send to its COMMAND_ACK at the operator, of those answered (sim s)",
    "tries": "sends per command, mean",
    "unanswered": "commands given up or still unanswered at the end",
    "delivery_s": "mean time from an upload's first send to the relay's word that the UUV took it, of those the USV "
                  "stored and delivered (sim s)",
    "undelivered": "uploads the USV stored that the UUV refused, that it could not deliver, or still on their way",
}
GCS_METRICS = {  # what a ground station heard of the UUV (report.json ground_station, coopnav/analysis/gcs_view.py)
    "position_age_s": "mean age of the newest UUV position a ground station had, each second (sim s)",
    "position_age_radio_silent_s": "the same over the seconds without the UUV's radio (sim s; empty if always heard)",
    "heartbeat_gap_max_s": "the longest wait for a UUV HEARTBEAT at the ground station, by any path (sim s)",
}
MODEM_METRICS = {  # MAVLink frames through the modem (report.json modem_frames, coopnav/analysis/modem_frames.py)
    "frames_down": "MAVLink frames the UUV put together from the modem's fragments",
    "frames_up": "MAVLink frames the USV's relay put together from the modem's fragments",
    "rebuilt_pct": "of the frames put together, those rebuilt from their parity fragment, both ways (%)",
    "incomplete_pct": "of the frames begun, those never completed (more fragments lost than the parity covers), "
                      "both ways (%)",
}
RUN_METRICS = {"survey": SURVEY_METRICS, "usbl": USBL_METRICS, "operator": OPERATOR_METRICS,
               "gcs": GCS_METRICS, "modem": MODEM_METRICS}  # panels of a run's figures (sweep.csv: <panel>_<metric>)  # fmt: skip


def run_panel(metric: str) -> str | None:
    """The run-level panel a metric belongs to; None for a per-method one."""
    return next((panel for panel, metrics in RUN_METRICS.items() if metric in metrics), None)


def all_metrics() -> dict[str, str]:
    return METRICS | SURVEY_METRICS | USBL_METRICS | OPERATOR_METRICS | GCS_METRICS | MODEM_METRICS


COUNTS = ("keyframes", "loop_closures_accepted", "usbl_fixes_received", "usbl_fixes_used", "usbl_fixes_gated",
          "graph_owtt_ranges")


class SweepError(Exception):
    """A sweep that cannot start (one readable line)."""


class Axis(StrictModel):
    name: str
    key: str = ""
    values: list[Any] = Field(min_length=1)
    set: dict[str, list[Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _keys(self):
        if not self.key and not self.set:
            raise ValueError(f"axis {self.name!r}: needs `key` or `set`")
        for k, v in self.set.items():
            if len(v) != len(self.values):
                raise ValueError(
                    f"axis {self.name!r}: set {k!r} has {len(v)} values, `values` has {len(self.values)}"
                )
        return self


class PlotSpec(StrictModel):
    x: str = ""
    series: str = ""
    metrics: list[str] = Field(default_factory=lambda: ["ate_rmse_m", "mean_pe_pct"], min_length=1)

    @model_validator(mode="after")
    def _known(self):
        unknown = [m for m in self.metrics if m not in all_metrics()]
        if unknown:
            raise ValueError(f"plot.metrics: unknown {unknown}; one of {sorted(all_metrics())}")
        return self


class SweepSpec(StrictModel):
    name: str = "sweep"
    description: str = ""
    base: str = "paper-high"
    seeds: list[int] = Field(default_factory=lambda: [1], min_length=1)
    duration_s: float | None = Field(None, gt=0)
    jobs: int = Field(0, ge=0)
    timeout_s: float | None = Field(None, gt=0)
    retries: int = Field(1, ge=0)
    command: list[str] = Field(default_factory=list)
    set: dict[str, Any] = Field(default_factory=dict)
    axis: list[Axis] = Field(default_factory=list)
    plot: PlotSpec = Field(default_factory=PlotSpec)

    @model_validator(mode="after")
    def _unique(self):
        names = [a.name for a in self.axis]
        if len(set(names)) != len(names):
            raise ValueError(f"axis names must be unique: {names}")
        for ref in (self.plot.x, self.plot.series):
            if ref and ref not in names:
                raise ValueError(f"plot refers to axis {ref!r}, not one of {names}")
        return self


class SweepFile(StrictModel):
    sweep: SweepSpec


@dataclass
class RunSpec:
    run_id: str
    base: str
    seed: int
    params: dict[str, Any]  # axis name -> display value
    overrides: dict[str, Any]  # dotted scenario path -> value


def load_definition(
    path: str | Path, duration: float | None = None, seeds: list[int] | None = None
) -> SweepSpec:
    path = Path(path)
    if not path.exists():
        raise SweepError(f"{path}: sweep definition not found")
    try:
        raw = tomllib.loads(path.read_text())
        spec = SweepFile.model_validate(raw).sweep
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{path}: not valid TOML: {e}") from None
    except ValidationError as e:
        raise SweepError(format_validation_error(str(path), e)) from None
    if duration is not None:
        spec.duration_s = duration
    if seeds:
        spec.seeds = seeds
    return spec


def _fmt(v: Any) -> str:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    text = re.sub(r"[^A-Za-z0-9._+-]+", "-", str(v)).strip("-")
    return text or "x"


def expand(spec: SweepSpec) -> list[RunSpec]:
    """Every grid point × seed, with a stable id (resuming after editing the grid keeps finished runs)."""
    runs = []
    grids = [range(len(a.values)) for a in spec.axis]
    for combo in itertools.product(*grids):
        params, overrides, base = {}, dict(spec.set), spec.base
        for axis, i in zip(spec.axis, combo, strict=True):
            params[axis.name] = axis.values[i]
            if axis.key == BASE_KEY:
                base = str(axis.values[i])
            elif axis.key:
                overrides[axis.key] = axis.values[i]
            for key, vals in axis.set.items():
                if key == BASE_KEY:
                    base = str(vals[i])
                else:
                    overrides[key] = vals[i]
        if spec.duration_s is not None:
            overrides["scenario.duration_s"] = spec.duration_s
        for seed in spec.seeds:
            parts = [f"{_fmt(k)}={_fmt(v)}" for k, v in params.items()] + [f"seed={seed}"]
            runs.append(
                RunSpec("_".join(parts), base, seed, dict(params), {**overrides, "scenario.seed": seed})
            )
    return runs


def set_dotted(data: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    d = data
    for p in parts[:-1]:
        nxt = d.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SweepError(f"{dotted}: {p!r} is a value, not a table")
        d = nxt
    d[parts[-1]] = value


def scenario_for(run: RunSpec) -> dict:
    """The base scenario's TOML data with the run's overrides applied."""
    path = scenario_path(run.base)
    if not path.exists():
        raise SweepError(f"{run.run_id}: base scenario {run.base!r} not found ({path})")
    data = copy.deepcopy(tomllib.loads(path.read_text()))
    for key, value in run.overrides.items():
        set_dotted(data, key, value)
    meta = data.setdefault("scenario", {})
    meta["description"] = f"{meta.get('description', '')} [sweep run {run.run_id}]".strip()
    return data


def validate_scenario(path: Path, run: RunSpec) -> None:
    """The generated file loads, and every node config the sweep touches validates with its service's model."""
    from coopnav.config import build_config, load_scenario

    try:
        sc = load_scenario(str(path))
    except ConfigError as e:
        raise SweepError(f"{run.run_id}: {e}") from None
    touched = {k.split(".")[1] for k in run.overrides if k.startswith("nodes.") and k.count(".") >= 3}
    for node_id in sorted(touched):
        if node_id not in sc.nodes:
            raise SweepError(f"{run.run_id}: nodes.{node_id}: no such node in {run.base}")
        model = _config_model(sc.nodes[node_id].service)
        if model is not None:
            try:
                build_config(model, sc, node_id)
            except ConfigError as e:
                raise SweepError(f"{run.run_id}: {e}") from None


def _config_model(service: str):
    """The service's config model from its SPEC (None when the service is not importable here)."""
    import importlib

    try:
        mod = importlib.import_module(f"services.{service}.__main__")
    except Exception:
        return None
    spec = getattr(mod, "SPEC", None)
    return getattr(spec, "config", None)
