"""Scenario files that name a base: its tables laid over the base's, key by key."""

import pytest

from coopnav.config import ConfigError, load_scenario


def test_a_scenario_with_a_base_changes_only_what_it_sets(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('base = "paper-low"\n[scenario]\nname = "mine"\n[nodes.uuv_nav-coop.config]\npose_rate_hz = 0.0\n'
                 '[nodes.uuv_autopilot]\nafter = ["uuv_nav-coop"]\n')  # fmt: skip
    mine, low = load_scenario(str(f)), load_scenario("paper-low")
    assert mine.scenario.name == "mine" and mine.scenario.sensor_profile == low.scenario.sensor_profile == "low-cost"
    assert mine.scenario.mission == low.scenario.mission and set(mine.nodes) == set(low.nodes)
    coop = mine.nodes["uuv_nav-coop"].config
    assert coop["pose_rate_hz"] == 0.0 and coop["method"] == "coop" and coop["ordered_inputs"] == "all"  # merged
    assert mine.nodes["uuv_autopilot"].after == ["uuv_nav-coop"]  # a list is replaced, not extended
    assert mine.nodes["uuv_autopilot"].config == low.nodes["uuv_autopilot"].config


def test_the_feedback_scenario_is_paper_low_steering_by_the_cooperative_estimate():
    from coopnav.launch import validate

    fb, low = load_scenario("paper-low-feedback"), load_scenario("paper-low")
    assert fb.nodes["uuv_autopilot"].config["nav_source"] == "uuv/nav/coop/pose"
    assert fb.nodes["uuv_nav-coop"].config["ordered_inputs"] == "delayed_link"
    assert fb.nodes["sim"] == low.nodes["sim"] and fb.scenario.seed == low.scenario.seed
    validate(fb)
    high_fb, high = load_scenario("paper-high-feedback"), load_scenario("paper-high")
    assert high_fb.scenario.sensor_profile == high.scenario.sensor_profile == "high-cost"
    for node in ("uuv_nav-coop", "uuv_autopilot"):  # the same feedback settings over each paper scenario
        changed = {k: v for k, v in fb.nodes[node].config.items() if low.nodes[node].config.get(k) != v}
        assert changed and all(high_fb.nodes[node].config[k] == v for k, v in changed.items())
    assert high_fb.nodes["uuv_nav-terrain"] == high.nodes["uuv_nav-terrain"] != low.nodes["uuv_nav-terrain"]
    validate(high_fb)


def test_a_base_relative_to_the_file_a_missing_one_and_a_cycle_are_one_line_each(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\n[scenario]\nname = "a"\n')
    (tmp_path / "b.toml").write_text('base = "paper-high"\n[scenario]\nseed = 3\n')
    a = load_scenario(str(tmp_path / "a.toml"))
    assert (a.scenario.name, a.scenario.seed, a.scenario.sensor_profile) == ("a", 3, "high-cost")
    (tmp_path / "c.toml").write_text('base = "nowhere.toml"\n')
    with pytest.raises(ConfigError, match=r"nowhere.toml: scenario file not found"):
        load_scenario(str(tmp_path / "c.toml"))
    (tmp_path / "d.toml").write_text('base = "e.toml"\n')
    (tmp_path / "e.toml").write_text('base = "d.toml"\n')
    with pytest.raises(ConfigError, match=r"e.toml: base: 'd.toml' includes itself"):
        load_scenario(str(tmp_path / "d.toml"))
    (tmp_path / "f.toml").write_text("base = 3\n")
    with pytest.raises(ConfigError, match=r"f.toml: base: expected a scenario name or file, got 3"):
        load_scenario(str(tmp_path / "f.toml"))
