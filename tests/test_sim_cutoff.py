"""A battery's cut-off: the pack disconnects for good and the vehicle goes dark (energy.py, core.py), its modem
goes silent (the acoustic link), its services stand for computers without power (coopnav.node)."""

import time

import pytest

from coopnav import bus
from coopnav.config import Scenario, StrictModel
from coopnav.node import Node, ServiceSpec
from coopnav.schemas import msgs
from services.acoustic_link.core import LinkCore, Packet
from services.sim.config import SimConfig, TerrainConfig, UuvPower
from services.sim.core import SimCore
from services.sim.energy import EnergyMeter
from tests.test_link_model import S, lossless
from tests.test_platform_node import CLOCK, drain, wait_matched


def test_the_meter_cuts_off_once_at_the_cutoff_charge_and_draws_nothing_after():
    m = EnergyMeter("uuv", [(1, 0, 0)], UuvPower(hotel_power_w=36.0, battery_wh=1.0, cutoff_pct=25.0))
    steps = 0
    while not m.cut_off(steps):
        m.step([0.0], (0.0, 0.0, 0.0), 1.0)  # 0.01 Wh a step
        steps += 1
    assert steps == 75 and m.dark_ns == 75  # 0.75 Wh drawn: 25 % left
    assert m.battery().remaining_pct == pytest.approx(25.0)
    m.step([40.0], (1.0, 0.0, 0.0), 100.0)
    assert m.consumed_wh == pytest.approx(0.75) and not m.cut_off(200) and m.dark_ns == 75
    assert m.message().dark_ns == 75 and m.message().hotel_power_w == 0.0
    with pytest.raises(ValueError, match="cutoff_pct"):
        SimConfig(uuv={"power": {"cutoff_pct": 100.0}})


@pytest.fixture(scope="module")
def dark_uuv():
    """The UUV at 20 m under way on a 1 Wh pack (cut off at 10 %), the USV beside it; 40 s."""
    t = TerrainConfig(source="flat", size_m=300, cell_m=2.0, flat_depth_m=60.0, origin_north_m=-150,
                      origin_east_m=-150)  # fmt: skip
    c = SimCore(SimConfig(terrain=t, uuv={"power": {"battery_wh": 1.0, "cutoff_pct": 10.0}}), seed=5)
    c.world.place("uuv", 0.0, 0.0, 20.0, surge_mps=1.0)
    outputs, depth, waits = [], [], []
    try:
        for k in range(int(40 * c.config.physics_hz)):
            if k % 10 == 0:  # unstamped commands, renewed before the 1 s command timeout
                c.command("uuv", [0.6, 0.6, 0.25])
                c.command("usv", [0.3, 0.3])
            outputs += [(c.now_ns, o) for o in c.step()]
            depth.append((c.now_ns, float(c.world.uuv_state().position[2])))
            waits.append((c.now_ns, c.must_wait("uuv")))
        yield c, outputs, depth, waits
    finally:
        c.close()


def test_the_uuv_goes_dark_at_its_cutoff_and_stays_dark(dark_uuv):
    c, outputs, depth, _ = dark_uuv
    cut = [(t, o.msg) for t, o in outputs if o.key == "uuv/failsafe" and o.msg.reason == "battery_cutoff"]
    assert len(cut) == 1
    t_cut, event = cut[0]
    assert event.active and event.vehicle == "uuv" and event.header.frame_id == "uuv"
    assert 15 * S < t_cut < 35 * S and c.world.uuv_energy.dark_ns == t_cut
    energy = [(t, o.msg) for t, o in outputs if o.key == "sim/energy/uuv"]
    before = [m for t, m in energy if t < t_cut][-1]
    after = [m for t, m in energy if t > t_cut]
    assert before.propulsion_power_w > 0 and before.dark_ns == 0
    drawn = (after[0].propulsion_energy_j + after[0].hotel_energy_j) / 3600
    assert drawn == pytest.approx(0.9, abs=0.002)  # 90 % of 1 Wh, to a step's draw
    assert all(m.dark_ns == t_cut and m.thrust_n == [0.0, 0.0, 0.0] and m.propulsion_power_w == 0.0 for m in after)
    assert after[-1].propulsion_energy_j == after[0].propulsion_energy_j  # nothing drawn after
    assert c.world.uuv_thrusters.thrust_n == [0.0, 0.0, 0.0]  # the commands kept coming: ignored
    # Dark: no UUV sensor, battery sample or USBL reply after the cut; the USV's sensors go on.
    uuv_keys = {o.key for t, o in outputs if t > t_cut and o.key.startswith("uuv/")}
    assert uuv_keys == set()
    assert {o.key for t, o in outputs if t < t_cut} >= {"uuv/sensors/ahrs", "uuv/sensors/dvl", "uuv/sensors/depth",
                                                        "uuv/sensors/mbes", "uuv/sensors/battery", "usv/sensors/usbl"}
    fixes = [o.msg for t, o in outputs if o.key == "usv/sensors/usbl"]
    assert fixes and all(f.header.sample_ns < t_cut for f in fixes)
    usv_after = {o.key for t, o in outputs if t > t_cut + 2 * S}
    assert {"usv/sensors/gnss", "usv/sensors/ahrs", "usv/sensors/battery", "sim/truth/uuv"} <= usv_after
    # Positively buoyant without its vertical thruster, it rises.
    at_cut = next(d for t, d in depth if t >= t_cut)
    assert depth[-1][1] < at_cut - 1.0


def test_a_dark_vehicles_commands_are_not_waited_for(dark_uuv):
    c, outputs, _, waits = dark_uuv
    t_cut = c.world.uuv_energy.dark_ns
    assert not any(w for t, w in waits if t >= t_cut)
    c.command("uuv", [0.5, 0.5, 0.0], sample_ns=39 * S, next_sample_ns=40 * S)  # stamped: still nothing moves
    assert not c.must_wait("uuv")
    c.step()
    assert c.world.uuv_thrusters.thrust_n == [0.0, 0.0, 0.0]


def test_the_modem_of_a_dark_vehicle_is_silent():
    p = lossless(sound_speed_mps=1500.0, latency_s=0.5, bitrate_bps=100.0)  # 1.2 s on air for 15 bytes
    plain, cut = LinkCore(p, seed=2, range_fn=lambda t: 300.0), LinkCore(p, seed=2, range_fn=lambda t: 300.0)
    cut.cut_off("uuv", 10 * S)
    for core in (plain, cut):
        for i, t_s in enumerate((1.0, 2.0, 9.0, 9.1, 9.2, 12.0)):
            core.submit("usv_to_uuv", Packet(i, "usbl_fix", 15, int(t_s * S)))
        core.submit("uuv_to_usv", Packet(9, "uuv_status", 15, 11 * S))
    _, records_plain = plain.advance(30 * S)
    deliveries, records = cut.advance(30 * S)
    fate = {(r.direction, r.seq): r.fate for r in records}  # the last record of each
    # 0, 1 arrive before the cut-off; 2 leaves at 9 s and would arrive at 10.9 s: in flight when the UUV goes dark;
    # 3 and 4 wait behind it until 10.2 s, when the receiver is dark; 5 and the UUV's own packet never leave.
    assert [d.packet.seq for d in deliveries] == [0, 1]
    assert fate[("usv_to_uuv", 2)] == "dark_in_flight" and cut.counters["usv_to_uuv:dark_in_flight"] == 1
    first, last = [r for r in records if r.seq == 2]
    assert (first.fate, last.fate, last.delivered) == ("delivered", "dark_in_flight", False)
    assert first.rx_ns == last.rx_ns == round(10.9 * S) and cut.counters["usv_to_uuv:delivered"] == 3
    assert [fate[("usv_to_uuv", i)] for i in (3, 4, 5)] == ["dark"] * 3 and fate[("uuv_to_usv", 9)] == "dark"
    assert [r.rx_ns for r in records_plain if r.seq in (0, 1, 2)] == [r.rx_ns for r in records if r.seq in (0, 1, 2)][:3]
    from coopnav.analysis.reader import final_fates
    from coopnav.analysis.report import link_stats

    stats = link_stats(final_fates(records))  # as the analysis reads them (the same fields)
    assert stats["fates"] == {"delivered": 2, "dark_in_flight": 1, "dark": 4} and stats["delivered"] == 2


VEHICLE = ServiceSpec("uuv_autopilot", "uuv", StrictModel)


def test_a_service_on_a_dark_vehicle_runs_and_sends_nothing_but_its_reports(router):
    heard, fired, out = [], [], []
    with bus.open_session(router) as s1, bus.open_session(router) as s2:
        sim = Node(CLOCK, s1, StrictModel(), Scenario())
        node = Node(VEHICLE, s2, StrictModel(), Scenario())
        node.subscribe("uuv/sensors/depth", heard.append)
        node.every(0.5, fired.append)
        node.start()
        probe = s1.declare_subscriber("uuv/autopilot/status", lambda s: out.append(str(s.key_expr)))
        reports = []
        status = s1.declare_subscriber("sys/status/uuv_autopilot", lambda s: reports.append(1))
        wait_matched(sim, "sim/clock", "uuv/sensors/depth", "uuv/failsafe")
        time.sleep(0.3)
        for k in range(1, 41):  # 4 s; the pack cut off at 2 s
            t = k * 100_000_000
            sim.set_time(t)
            sim.publish("sim/clock", msgs.Clock(sim_time_ns=t))
            sim.publish("uuv/sensors/depth", msgs.DepthSample(depth_m=float(k)))
            if t == 2 * S:
                sim.publish("uuv/failsafe", msgs.FailsafeEvent(vehicle="uuv", active=True, reason="battery_cutoff"))
            node.poll(timeout=0.2)
            if not node.dark:
                node.publish("uuv/autopilot/status", msgs.AutopilotStatus())
        drain(node, lambda: node.now_ns >= 4 * S)
        published = len(out)
        node.publish("uuv/autopilot/status", msgs.AutopilotStatus())  # dark: dropped
        n_reports = len(reports)
        node.poll(timeout=0.5)
        time.sleep(0.3)
        probe.undeclare()
        status.undeclare()
        node.close()
    assert node.dark and node.counters["battery_cutoff"] == 1
    assert [m.depth_m for m in heard] == [float(k) for k in range(1, 21)]  # up to the event, in wire order
    assert fired == [500_000_000 * i for i in range(1, 5)]  # no timer after 2 s
    assert len(out) == published and node.counters["dark_unsent"] == 1 and node.counters["dark_unheard"] == 20
    assert node.now_ns == 4 * S and node.processed_ns == 4 * S and n_reports >= 2  # its reports go on
