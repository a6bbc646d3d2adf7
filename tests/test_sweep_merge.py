"""`coopnav sweep DEF --merge A.csv --merge B.csv`: seeds from separate sweeps as one table."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from coopnav.analysis import sweep_out
from coopnav.analysis.sweep_def import SweepError, load_definition
from coopnav.analysis.sweep_merge import merge_sweeps
from coopnav.cli import app
from tests.test_sweep_run import DEF_2X2 as DEF  # latency_s x loss_pct


def ate(latency, loss, seed) -> float:
    return 0.03 + 0.001 * latency + 0.0002 * loss + 0.01 * seed


def row(latency, loss, seed, status="ok") -> dict:
    reported = status == "ok"
    return {
        "run_id": f"latency_s={latency:g}_loss_pct={loss}_seed={seed}",
        "status": status,
        "base": "paper-high",
        "seed": seed,
        "latency_s": latency,
        "loss_pct": loss,
        "wall_s": 12.5,
        "returncode": 0 if reported else 3,
        "coop_ate_rmse_m": ate(latency, loss, seed) if reported else None,
        "coop_pose_rmse_m": 2 * ate(latency, loss, seed) if reported else None,
        "coop_keyframes": 47 if reported else None,
    }


def grid(seed: int) -> list[dict]:
    return [row(lat, loss, seed) for lat in (0.0, 2.0) for loss in (0, 50)]


@pytest.fixture
def spec(tmp_path):
    (tmp_path / "d.toml").write_text(DEF)
    return load_definition(tmp_path / "d.toml")


def test_a_written_csv_reads_back_with_its_types(tmp_path):
    rows = grid(1) + [row(2.0, 50, 2, status="failed")]
    sweep_out.write_csv(rows, tmp_path / "s.csv")
    assert sweep_out.read_csv(tmp_path / "s.csv") == rows
    flags = [{"run_id": "a", "status": "ok", "seed": 1, "propagation": True, "base": "paper-low"}]
    sweep_out.write_csv(flags, tmp_path / "f.csv")
    assert sweep_out.read_csv(tmp_path / "f.csv") == flags


def test_two_sweeps_of_one_seed_each_merge_into_the_two_seed_table(tmp_path, spec):
    sweep_out.write_csv(grid(1), tmp_path / "one.csv")
    sweep_out.write_csv(grid(2), tmp_path / "two.csv")
    result = merge_sweeps(spec, [tmp_path / "one.csv", tmp_path / "two.csv"], tmp_path / "m")
    assert result.sources == {str(tmp_path / "one.csv"): 4, str(tmp_path / "two.csv"): 4}
    assert not result.duplicates
    merged = sweep_out.read_csv(tmp_path / "m" / "sweep.csv")
    # in grid order, each grid point's seeds together, as one sweep over both seeds writes them
    assert [(r["latency_s"], r["loss_pct"], r["seed"]) for r in merged] == [
        (lat, loss, s) for lat in (0.0, 2.0) for loss in (0, 50) for s in (1, 2)
    ]
    md = (tmp_path / "m" / "sweep.md").read_text()
    assert md.startswith("# Sweep two-by-two: Cooperative navigation, mean ± std over seeds 1, 2")
    ates = [ate(2.0, 50, 1), ate(2.0, 50, 2)]
    ate_table = md.split("## ate_rmse_m")[1].split("## pose_rmse_m")[0]
    assert f"| 2.0 | {np.mean([ate(2.0, 0, 1), ate(2.0, 0, 2)]):.4f} ± 0.0050 (n=2) |" in ate_table
    assert f"{np.mean(ates):.4f} ± {np.std(ates):.4f} (n=2)" in ate_table
    for f in ("sweep_ate_rmse_m.png", "sweep_pose_rmse_m.png"):  # mean_pe_pct has no rows here: no plot
        assert (tmp_path / "m" / f).stat().st_size > 0


def test_a_run_in_two_files_is_kept_once_and_a_failed_copy_never_replaces_a_report(tmp_path, spec):
    first = grid(1)
    later = [row(0.0, 0, 1) | {"coop_ate_rmse_m": 0.5}, row(2.0, 50, 1, status="failed")]
    sweep_out.write_csv(first, tmp_path / "a.csv")
    sweep_out.write_csv(later, tmp_path / "b.csv")
    result = merge_sweeps(spec, [tmp_path / "a.csv", tmp_path / "b.csv"], tmp_path / "m")
    by_id = {r["run_id"]: r for r in result.rows}
    assert len(by_id) == 4
    assert by_id["latency_s=0_loss_pct=0_seed=1"]["coop_ate_rmse_m"] == 0.5  # the file given last
    assert by_id["latency_s=2_loss_pct=50_seed=1"]["status"] == "ok"  # not its failed copy
    assert sorted(result.duplicates) == [
        f"latency_s=0_loss_pct=0_seed=1: kept from {tmp_path / 'b.csv'} (also in {tmp_path / 'a.csv'})",
        f"latency_s=2_loss_pct=50_seed=1: kept from {tmp_path / 'a.csv'} (failed in {tmp_path / 'b.csv'})",
    ]


def test_seeds_filter_the_merge(tmp_path, spec):
    sweep_out.write_csv(grid(1) + grid(2) + grid(3), tmp_path / "all.csv")
    result = merge_sweeps(spec, [tmp_path / "all.csv"], tmp_path / "m", seeds=[1, 3])
    assert {r["seed"] for r in result.rows} == {1, 3}
    with pytest.raises(SweepError, match=r"no rows of seeds \[9\]"):
        merge_sweeps(spec, [tmp_path / "all.csv"], tmp_path / "m", seeds=[9])


def test_merge_from_the_cli_and_its_one_line_errors(tmp_path, spec):
    (tmp_path / "d.toml").write_text(DEF)
    sweep_out.write_csv(grid(1), tmp_path / "one.csv")
    sweep_out.write_csv([{k: v for k, v in r.items() if k != "loss_pct"} for r in grid(2)], tmp_path / "other.csv")
    header, first = (tmp_path / "one.csv").read_text().splitlines()[:2]
    (tmp_path / "cut.csv").write_text(f"{header}\n{first[:40]}")  # a copy cut short in its first row
    runner = CliRunner()
    cli = ["sweep", str(tmp_path / "d.toml"), "--out", str(tmp_path / "m")]

    ok = runner.invoke(app, [*cli, "--merge", str(tmp_path / "one.csv")])
    assert ok.exit_code == 0, ok.output
    assert ok.output.startswith(f"merged 4 runs (4 from {tmp_path / 'one.csv'}) into {tmp_path / 'm'}")
    assert len(sweep_out.read_csv(tmp_path / "m" / "sweep.csv")) == 4

    for args, needle in [
        (["--merge", str(tmp_path / "absent.csv")], f"error: {tmp_path / 'absent.csv'}: no such file"),
        (
            ["--merge", str(tmp_path / "other.csv")],
            f"error: {tmp_path / 'other.csv'}: not a sweep.csv of sweep 'two-by-two' (no column 'loss_pct')",
        ),
        (["--merge", str(tmp_path / "cut.csv")], "not a sweep.csv of sweep 'two-by-two' (line 2 has"),
        (["--merge", str(tmp_path / "one.csv"), "--jobs", "2"], "error: --merge runs nothing, so --jobs does not apply"),
    ]:
        res = runner.invoke(app, [*cli, *args])
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2 and len(lines) == 1 and needle in lines[0], res.output
