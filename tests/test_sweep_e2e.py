"""A sweep through the real `coopnav up`: router + every service per run, each on its own port."""

from __future__ import annotations

import csv
import json

import pytest

from coopnav.analysis.sweep import run_sweep
from coopnav.analysis.sweep_def import load_definition

pytestmark = pytest.mark.system

DEF = """
[sweep]
name = "e2e"
base = "paper-high"
seeds = [3]
duration_s = 15
timeout_s = 400
[sweep.set]
"nodes.acoustic_link.config.propagation_delay" = true
[[sweep.axis]]
name = "latency_s"
key = "nodes.acoustic_link.config.latency_s"
values = [0.0, 2.0]
[[sweep.axis]]
name = "loss_pct"
values = [50]
set = { "nodes.acoustic_link.config.p_max" = [0.5] }
"""


def test_two_real_runs_in_parallel_write_reports_and_the_csv(tmp_path):
    (tmp_path / "d.toml").write_text(DEF)
    result = run_sweep(load_definition(tmp_path / "d.toml"), tmp_path / "s", jobs=2, progress=False)
    assert not result.failed, result.summary()
    with open(tmp_path / "s" / "sweep.csv") as f:
        rows = {r["run_id"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"latency_s=0_loss_pct=50_seed=3", "latency_s=2_loss_pct=50_seed=3"}
    for run_id, row in rows.items():
        rep = json.loads((tmp_path / "s" / "runs" / run_id / "report.json").read_text())
        assert rep["scenario"] == "paper-high" and rep["seed"] == 3
        assert rep["sim_time_s"] == pytest.approx(15, abs=1.0)
        link = rep["link"]
        assert link["transmissions"] > 5 and link["delivered"] < link["transmissions"]  # 50 % loss
        assert (
            float(row["coop_ate_rmse_m"]) >= 0 and float(row["link_transmissions"]) == link["transmissions"]
        )
    slow = json.loads(
        (tmp_path / "s" / "runs" / "latency_s=2_loss_pct=50_seed=3" / "report.json").read_text()
    )
    assert slow["link"]["delay_mean_s"] >= 2.0  # the swept latency reached the link emulator
