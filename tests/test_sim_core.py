"""SimCore: determinism by seed, sensor rates, command validation and the timeout failsafe."""

import math
from collections import Counter

import pytest

from services.sim.commands import CommandGate
from services.sim.config import SimConfig, TerrainConfig
from services.sim.core import SimCore


def small_core(seed=11, terrain=None) -> SimCore:
    t = terrain or TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)
    return SimCore(SimConfig(terrain=t), seed=seed, sensor_profile="low-cost")


def sensor_stream(seed: int, steps: int = 150) -> list[tuple[str, bytes]]:
    c = small_core(seed)
    out = []
    try:
        for k in range(steps):
            if k % 5 == 0:
                c.command("uuv", [0.6, 0.5, 0.4])
                c.command("usv", [0.4, 0.45])
            out += [(o.key, o.msg.SerializeToString(deterministic=True)) for o in c.step()]
    finally:
        c.close()
    return out


def test_same_seed_gives_identical_sensor_streams():
    a, b = sensor_stream(4), sensor_stream(4)
    assert len(a) > 200
    assert a == b
    c = sensor_stream(5)
    sensors = [x for x in a if "/sensors/" in x[0]]
    assert sensors != [x for x in c if "/sensors/" in x[0]]


def test_sensor_rates_follow_the_topic_table():
    c = small_core()
    try:
        counts, truth_t = Counter(), []
        for _ in range(int(10 * c.config.physics_hz)):  # 10 s
            out = c.step()
            counts.update(o.key for o in out)
            truth_t += [list(o.msg.sample_ns) for o in out if o.key == "sim/truth/uuv"]
    finally:
        c.close()
    # Ground truth: every physics step, in one series per vehicle per 0.1 s.
    assert counts["sim/truth/uuv"] == counts["sim/truth/usv"] == 100
    steps = [t for series in truth_t for t in series]
    assert steps == [20_000_000 * (k + 1) for k in range(500)]
    assert all(len(series) == 5 and series[-1] % 100_000_000 == 0 for series in truth_t)
    assert counts["uuv/sensors/ahrs"] == 200
    assert counts["uuv/sensors/dvl"] == counts["uuv/sensors/depth"] == counts["uuv/sensors/mbes"] == 50
    assert counts["uuv/sensors/gnss"] == 10
    assert counts["usv/sensors/gnss"] == 50 and counts["usv/sensors/ahrs"] == 100
    assert counts["usv/sensors/usbl"] in (9, 10)  # the 10th reply is still travelling or just arrived


@pytest.mark.parametrize(
    "setpoints, reason",
    [([0.1, 0.2], "wrong_size"), ([0.1, math.nan, 0.0], "not_finite"), ([0.1, 1.5, 0.0], "out_of_range"),
     ([math.inf, 0, 0], "not_finite"), ([], "wrong_size")],
)  # fmt: skip
def test_bad_commands_are_rejected_and_counted(setpoints, reason):
    gate = CommandGate("uuv", 3, timeout_s=1.0)
    gate.offer([0.3, 0.3, 0.1], 0)
    assert gate.offer(setpoints, 10) is None
    assert gate.rejected == 1 and gate.last_reject_reason.startswith(reason)
    assert gate.setpoints == [0.3, 0.3, 0.1]  # the last valid command stays


def test_command_timeout_zeroes_thrusters_and_publishes_failsafe():
    c = small_core()
    try:
        assert c.command("uuv", [0.5, 0.5, 0.3])
        assert not c.command("uuv", [0.5, float("nan"), 0.3])
        events = []
        for _ in range(int(1.5 * c.config.physics_hz)):
            events += [o.msg for o in c.step() if o.key == "uuv/failsafe"]
            c.command("usv", [0.1, 0.1])  # the USV keeps commanding: no USV failsafe
        assert len(events) == 1
        ev = events[0]
        assert (
            ev.active and ev.reason == "command_timeout" and ev.vehicle == "uuv" and ev.rejected_commands == 1
        )
        assert c.gates["uuv"].setpoints == [0.0, 0.0, 0.0]
        c.step()
        assert max(abs(f) for f in c.world.uuv_thrusters.target_n()) == 0.0
        assert c.command("uuv", [0.2, 0.2, 0.0])
        recovered = [o.msg for o in c.step() if o.key == "uuv/failsafe"]
        assert len(recovered) == 1 and not recovered[0].active and recovered[0].reason == "recovered"
    finally:
        c.close()


def test_speed_is_max_or_a_positive_factor():
    from coopnav.config import ConfigError, Scenario, build_config
    from services.sim.config import parse_speed

    assert parse_speed("max") is None and parse_speed("MAX") is None
    assert parse_speed("20") == 20.0 and parse_speed(2.5) == 2.5
    for bad in ("fast", "0", "-1", "inf", "nan"):
        with pytest.raises(ValueError):
            parse_speed(bad)
    scenario = Scenario.model_validate({"scenario": {"speed": "turbo"}})
    with pytest.raises(ConfigError, match="speed 'turbo'"):
        build_config(SimConfig, scenario, "sim")  # the scenario's speed is checked too
    assert build_config(SimConfig, scenario, "sim", ["speed=10"]).speed == 10


def test_foxglove_scene_and_transforms_encode():
    from services.sim import viz

    c = small_core()
    try:
        g = c.config
        scene = viz.scene(c.terrain, g.uuv_geometry, g.usv_geometry, 0, 12.0)
        assert len(scene.encode()) > 10_000  # terrain mesh + two vehicle models
        tf = viz.transforms(c.world.uuv_state(), c.world.usv_state(), 20_000_000).encode()
        assert b"uuv/base" in tf and b"usv/base" in tf and b"view" in tf
    finally:
        c.close()


def test_the_uuv_can_start_submerged_but_the_usv_always_floats():
    from pydantic import ValidationError

    t = TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)
    c = SimCore(SimConfig(terrain=t, uuv_start={"north_m": 10.0, "depth_m": 30.0}), seed=1)
    try:
        p = c.world.uuv_state().position
        assert p[0] == pytest.approx(10.0) and p[2] == pytest.approx(30.0)
        c.step()
        assert c.world.uuv_state().position[2] == pytest.approx(30.0, abs=0.01)  # near neutral: barely moves
    finally:
        c.close()
    with pytest.raises(ValidationError, match="the USV floats"):
        SimConfig(usv_start={"depth_m": 1.0})


def test_the_lockstep_lag_must_exceed_the_nodes_status_period():
    from pydantic import ValidationError

    assert SimConfig(lockstep_max_lag_s=0.3).lockstep_max_lag_s == 0.3
    with pytest.raises(ValidationError, match=r"must exceed the nodes' status period \(0.25 s"):
        SimConfig(lockstep_max_lag_s=0.25)
