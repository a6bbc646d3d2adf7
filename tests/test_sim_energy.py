"""The vehicles' energy (services/sim/energy.py): actuator-disk power, its integration, sim/energy/<vehicle>."""

import math

import pytest

from services.sim import dynamics as dyn
from services.sim.config import SimConfig, TerrainConfig, UsvPower, UuvPower
from services.sim.core import SimCore
from services.sim.energy import EnergyMeter, uuv_mission_energy
from services.sim.world import World
from tests.test_sim_physics import still_water_config


def meter(hotel_w=0.0) -> EnergyMeter:
    return EnergyMeter("usv", [(1, 0, 0), (1, 0, 0)], UsvPower(propeller_diameter_m=0.25, efficiency=0.5,
                                                               hotel_power_w=hotel_w))


def test_bollard_power_is_thrust_to_the_three_halves_over_the_disk():
    m, area = meter(), math.pi * 0.25**2 / 4
    for thrust in (10.0, 75.0, 150.0):
        ideal = thrust**1.5 / math.sqrt(2 * dyn.RHO_WATER * area)
        assert m.thruster_power_w(thrust, 0.0) == pytest.approx(ideal / 0.5, rel=1e-12)
    assert m.thruster_power_w(150.0, 0.0) == pytest.approx(366.7, abs=0.5)  # the config's "~0.37 kW each"
    assert m.thruster_power_w(0.0, 2.0) == 0.0


def test_power_under_way_is_thrust_times_speed_plus_the_induced_loss():
    m = meter()
    # Fast inflow: the induced velocity vanishes, P -> T u / efficiency from above.
    fast = m.thruster_power_w(20.0, 50.0)
    assert 20.0 * 50.0 / 0.5 < fast < 1.001 * 20.0 * 50.0 / 0.5
    # Momentum balance: T = rho A (u + v_i) 2 v_i for the induced velocity the power implies.
    u, thrust, area = 1.2, 60.0, math.pi * 0.25**2 / 4
    v_i = m.thruster_power_w(thrust, u) * 0.5 / thrust - u
    assert dyn.RHO_WATER * area * (u + v_i) * 2 * v_i == pytest.approx(thrust, rel=1e-12)
    # Reverse thrust with the water coming from astern is the same as forward thrust with it from ahead;
    # braking (thrust against the inflow) is taken at bollard pull.
    assert m.thruster_power_w(-40.0, -1.0) == m.thruster_power_w(40.0, 1.0)
    assert m.thruster_power_w(-40.0, 1.0) == m.thruster_power_w(40.0, 0.0) < m.thruster_power_w(40.0, 1.0)


def test_meter_integrates_power_and_hotel_load_over_the_steps():
    m = meter(hotel_w=150.0)
    for _ in range(500):  # 10 s at 50 Hz
        m.step([50.0, 30.0], (1.0, 0.2, 0.0), 0.02)
    p = m.thruster_power_w(50.0, 1.0) + m.thruster_power_w(30.0, 1.0)
    msg = m.message()
    assert msg.propulsion_power_w == pytest.approx(p) and msg.thrust_n == [50.0, 30.0]
    assert msg.propulsion_energy_j == pytest.approx(10.0 * p, rel=1e-9)
    assert msg.hotel_energy_j == pytest.approx(1500.0, rel=1e-9) and msg.hotel_power_w == 150.0


def test_usv_cruising_uses_the_power_its_drag_takes():
    w = World(still_water_config(), seed=1)
    try:
        d = w.config.usv
        for _ in range(int(90 * w.config.physics_hz)):
            w.step((0, 0, 0), (0.5, 0.5))
        speed = w.usv_state().velocity_body[0]
        assert speed == pytest.approx(dyn.terminal_speed(150.0, d.drag_linear[0], d.drag_quadratic[0]), rel=0.01)
        # Steady: each thruster gives half the drag at the cruise speed, the water coming in at it.
        expected = 2 * w.usv_energy.thruster_power_w(75.0, speed)
        assert w.usv_energy.propulsion_power_w == pytest.approx(expected, rel=0.01)
        assert w.usv_energy.propulsion_power_w > 2 * 75.0 * speed / d.power.efficiency  # the induced loss
        e0 = w.usv_energy.propulsion_energy_j
        for _ in range(int(10 * w.config.physics_hz)):
            w.step((0, 0, 0), (0.5, 0.5))
        assert w.usv_energy.propulsion_energy_j - e0 == pytest.approx(10.0 * expected, rel=0.01)
        assert w.uuv_energy.propulsion_energy_j == 0.0  # its thrusters stayed off
        assert w.uuv_energy.hotel_energy_j == pytest.approx(100.0 * w.config.uuv.power.hotel_power_w, rel=1e-6)
    finally:
        w.close()


def test_core_publishes_each_vehicles_energy_once_a_second():
    t = TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)
    c = SimCore(SimConfig(terrain=t), seed=3)
    try:
        energy = []
        for k in range(int(5 * c.config.physics_hz)):
            if k % 10 == 0:  # unstamped commands, renewed before the 1 s command timeout
                c.command("uuv", [0.6, 0.6, 0.2])
                c.command("usv", [0.3, 0.4])
            energy += [(c.now_ns, o.msg) for o in c.step() if o.key.startswith("sim/energy/")]
        assert [(t_ns, m.vehicle) for t_ns, m in energy] == [
            (s * 1_000_000_000, v) for s in range(1, 6) for v in ("uuv", "usv")
        ]
        usv = [m for _, m in energy if m.vehicle == "usv"]
        assert all(b.propulsion_energy_j > a.propulsion_energy_j > 0 for a, b in zip(usv, usv[1:], strict=False))
        assert usv[-1].hotel_energy_j == pytest.approx(5.0 * c.config.usv.power.hotel_power_w)
        assert len(usv[-1].thrust_n) == 2 and len(energy[-2][1].thrust_n) == 3
        assert c.energy() == []  # this step's are out: the run's end adds none twice
        c.step()
        assert [o.msg.vehicle for o in c.energy()] == ["uuv", "usv"]
    finally:
        c.close()


def test_meter_takes_thrust_along_one_body_axis_only():
    with pytest.raises(ValueError, match="one body axis"):
        EnergyMeter("uuv", [(1, 0, 0), (0.7, 0.7, 0)], UuvPower())
    astern = EnergyMeter("usv", [(-1, 0, 0)], UsvPower(propeller_diameter_m=0.25, efficiency=0.5, hotel_power_w=0))
    astern.step([30.0], (-1.0, 0.0, 0.0), 1.0)  # pushing astern while going astern: the water comes in at 1 m/s
    assert astern.propulsion_power_w == pytest.approx(meter().thruster_power_w(30.0, 1.0))


def test_the_battery_monitor_reads_the_energy_drawn_from_the_pack():
    t = TerrainConfig(size_m=300, cell_m=2.0, origin_north_m=-150, origin_east_m=-150)
    c = SimCore(SimConfig(terrain=t), seed=3)
    try:
        batteries = {"uuv": [], "usv": []}
        for k in range(int(3 * c.config.physics_hz)):
            if k % 10 == 0:
                c.command("usv", [0.5, 0.5])
            for o in c.step():
                if o.key.endswith("/sensors/battery"):
                    batteries[o.key.split("/")[0]].append(o.msg)
        w = c.world
        assert [len(b) for b in batteries.values()] == [3, 3]  # 1 Hz each
        last, power = batteries["usv"][-1], c.config.usv.power
        assert last.consumed_wh == pytest.approx((w.usv_energy.propulsion_energy_j + w.usv_energy.hotel_energy_j) / 3600)
        charge = 1 - last.consumed_wh / power.battery_wh
        assert last.remaining_pct == pytest.approx(100 * charge) and last.capacity_wh == power.battery_wh
        assert last.voltage_v == pytest.approx(power.battery_empty_v + (power.battery_full_v - power.battery_empty_v) * charge)
        assert last.current_a * last.voltage_v == pytest.approx(w.usv_energy.propulsion_power_w + power.hotel_power_w)
        assert batteries["usv"][0].remaining_pct > last.remaining_pct
        assert batteries["uuv"][-1].current_a * batteries["uuv"][-1].voltage_v == pytest.approx(60.0)  # hotel only
    finally:
        c.close()
    drained = EnergyMeter("usv", [(1, 0, 0)], UsvPower(hotel_power_w=100.0, battery_wh=1.0, battery_full_v=50.0,
                                                       battery_empty_v=40.0))
    drained.step([0.0], (0.0, 0.0, 0.0), 7200.0)  # 200 Wh from a 1 Wh pack: empty, not below
    assert drained.battery().remaining_pct == 0.0 and drained.battery().voltage_v == 40.0
    with pytest.raises(ValueError, match="battery_full_v 39 must be above battery_empty_v 39"):
        SimConfig(usv={"power": {"battery_full_v": 39.0}})
    small = SimConfig(uuv={"power": {"battery_wh": 3.0}}).uuv.power  # one field alone: the rest the UUV's
    assert (small.battery_wh, small.hotel_power_w, small.battery_full_v) == (3.0, 60.0, 29.4)


def test_the_planners_cruise_power_is_what_the_physics_draws_at_that_speed():
    w = World(still_water_config(), seed=1)
    try:
        d, g = w.config.uuv, w.config.uuv_geometry
        w.place("uuv", 0.0, 0.0, 20.0)
        hold = g.mass_kg * dyn.GRAVITY * d.buoyancy_margin / d.max_thrust_n[2]  # the heave holding the depth
        for _ in range(int(90 * w.config.physics_hz)):
            w.step((0.6, 0.6, hold), (0, 0))
        speed = w.uuv_state().velocity_body[0]
        e = uuv_mission_energy(w.config, speed, 1000.0, 0.0)
        assert e["cruise_propulsion_w"] == pytest.approx(w.uuv_energy.propulsion_power_w, rel=0.01)
        assert e["duration_s"] == pytest.approx(1000.0 / speed) and e["dive_s"] == 0.0
        assert e["energy_wh"] == pytest.approx((e["cruise_propulsion_w"] + 60.0) * e["duration_s"] / 3600)
    finally:
        w.close()
    dive = uuv_mission_energy(still_water_config(), 1.0, 1000.0, 60.0)
    assert dive["descent_mps"] == pytest.approx(0.2, abs=0.01)  # the paper runs' dive, full vertical thrust
    assert dive["dive_s"] == pytest.approx(60.0 / dive["descent_mps"])
    assert dive["propulsion_wh"] > uuv_mission_energy(still_water_config(), 1.0, 1000.0, 0.0)["propulsion_wh"]
    assert dive["battery_pct"] == pytest.approx(100 * dive["energy_wh"] / 1400.0)
