"""Sweep definitions: grid expansion, validation against the services' config models."""

from __future__ import annotations

import pytest

from coopnav import DEPLOY_DIR
from coopnav.analysis.sweep import run_sweep
from coopnav.analysis.sweep_def import SweepError, expand, load_definition, scenario_for

DEF = """
[sweep]
name = "t"
base = "paper-high"
seeds = [1, 2]
duration_s = 60
[sweep.set]
"nodes.acoustic_link.config.propagation_delay" = true
[[sweep.axis]]
name = "grade"
key = "base"
values = ["paper-high", "paper-low"]
[[sweep.axis]]
name = "latency_s"
key = "nodes.acoustic_link.config.latency_s"
values = [0, 2.5]
[[sweep.axis]]
name = "loss_pct"
values = [0, 30]
set = { "nodes.acoustic_link.config.p_max" = [1.0, 0.7] }
"""


def _write(tmp_path, text: str):
    p = tmp_path / "sweep.toml"
    p.write_text(text)
    return p


def test_grid_expands_axes_times_seeds_with_stable_ids(tmp_path):
    spec = load_definition(_write(tmp_path, DEF))
    runs = expand(spec)
    assert len(runs) == 2 * 2 * 2 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    r = next(
        r
        for r in runs
        if r.params == {"grade": "paper-low", "latency_s": 2.5, "loss_pct": 30} and r.seed == 2
    )
    assert r.base == "paper-low"
    assert r.run_id == "grade=paper-low_latency_s=2.5_loss_pct=30_seed=2"
    assert r.overrides["nodes.acoustic_link.config.p_max"] == 0.7
    assert r.overrides["nodes.acoustic_link.config.latency_s"] == 2.5
    assert r.overrides["scenario.seed"] == 2 and r.overrides["scenario.duration_s"] == 60
    data = scenario_for(r)
    assert data["scenario"]["sensor_profile"] == "low-cost"
    assert data["nodes"]["acoustic_link"]["config"]["propagation_delay"] is True
    assert data["scenario"]["seed"] == 2


def test_cli_overrides_shorten_and_reseed(tmp_path):
    spec = load_definition(_write(tmp_path, DEF), duration=30, seeds=[7])
    runs = expand(spec)
    assert len(runs) == 8 and {r.seed for r in runs} == {7}
    assert all(r.overrides["scenario.duration_s"] == 30 for r in runs)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            DEF.replace(
                'set = { "nodes.acoustic_link.config.p_max" = [1.0, 0.7] }',
                'set = { "nodes.acoustic_link.config.p_max" = [1.0] }',
            ),
            "has 1 values",
        ),
        (DEF + '[sweep.plot]\nx = "nope"\n', "nope"),
        (DEF + '[sweep.plot]\nmetrics = ["ate_rmse_m", "ate_rmsee_m"]\n', "ate_rmsee_m"),
        ("[sweep\n", "not valid TOML"),
        (DEF.replace("seeds = [1, 2]", "seedz = [1]"), "seedz"),
    ],
)
def test_bad_definitions_give_one_readable_error(tmp_path, text, needle):
    with pytest.raises(SweepError) as e:
        load_definition(_write(tmp_path, text))
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_unknown_link_key_is_refused_before_any_run_starts(tmp_path):
    bad = DEF.replace("nodes.acoustic_link.config.latency_s", "nodes.acoustic_link.config.latency_mean_s")
    spec = load_definition(_write(tmp_path, bad))
    with pytest.raises(SweepError) as e:
        run_sweep(spec, tmp_path / "out", command=["false"], progress=False)
    assert "latency_mean_s" in str(e.value)
    assert not list((tmp_path / "out").rglob("up.log"))  # nothing was launched


@pytest.mark.parametrize("name", ["acoustic-delay", "acoustic-delay-quick"])
def test_ready_definitions_match_the_link_service_config(tmp_path, name):
    spec = load_definition(DEPLOY_DIR / "sweeps" / f"{name}.toml")
    result = run_sweep(spec, tmp_path / name, dry_run=True)  # writes and validates every scenario
    latencies = {r.params["latency_s"] for r in result.runs}
    losses = {r.params["loss_pct"] for r in result.runs}
    assert min(latencies) == 0 and max(latencies) == 5
    assert min(losses) == 0 and max(losses) == 50


@pytest.mark.parametrize("path", sorted((DEPLOY_DIR / "sweeps").glob("*.toml")), ids=lambda p: p.stem)
def test_every_ready_definition_writes_valid_scenarios(tmp_path, path):
    spec = load_definition(path)
    result = run_sweep(spec, tmp_path / path.stem, dry_run=True)  # raises on any run's invalid config
    assert len(result.runs) >= 2 and len({r.run_id for r in result.runs}) == len(result.runs)
    assert len({tuple(sorted(r.params.items())) for r in result.runs}) == len(result.runs) // len(spec.seeds)
