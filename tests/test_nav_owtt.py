"""One-way travel time: the usv_beacon payload, the USV's beacon schedule, ranges from delivered packets,
and the cooperative navigation aided by ranges alone (no USBL fix) on a synthetic survey."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopnav.acoustic import usv_beacon
from coopnav.analysis.report import range_stats
from coopnav.schemas import msgs
from services.usv_usbl.beacon import BeaconSchedule
from services.usv_usbl.fixmodel import Mounts
from services.usv_usbl.pose_buffer import SampleBuffer
from services.uuv_nav import synthetic
from services.uuv_nav.config import NavConfig, OwttConfig
from services.uuv_nav.core import NavCore
from services.uuv_nav.owtt import range_from_packet
from tests.test_nav_core import ate

S = 1_000_000_000
C = 1500.0
TRANSPONDER = np.array([-0.2, 0.0, -0.13])


def test_beacon_payload_round_trips_within_its_quantisation():
    b = usv_beacon.UsvBeacon(123_456_789_012, 512.3456, -88.1234, 0.6, 1.2345, -0.4321, 0.036, 0.05)
    data = usv_beacon.encode(b)
    assert len(data) == usv_beacon.SIZE == 27
    d = usv_beacon.decode(data)
    assert abs(d.sample_ns - b.sample_ns) <= 500_000
    assert max(abs(d.north_m - b.north_m), abs(d.east_m - b.east_m), abs(d.down_m - b.down_m)) <= 5e-4
    assert abs(d.velocity_north_mps - b.velocity_north_mps) <= 5e-4
    assert d.horizontal_std_m == pytest.approx(0.036, rel=2**-11)
    n, e, _ = d.position_at(d.sample_ns + 2 * S)  # carried on at its velocity
    assert n == pytest.approx(d.north_m + 2 * d.velocity_north_mps) and e == pytest.approx(d.east_m + 2 * d.velocity_east_mps)
    for bad, message in [(data[:-1], "27 bytes"), (data[:-1] + bytes([data[-1] ^ 1]), "CRC"),
                         (usv_beacon.encode(b)[:0] + bytes(27), "CRC")]:  # fmt: skip
        with pytest.raises(ValueError, match=message):
            usv_beacon.decode(bad)
    with pytest.raises(ValueError, match="finite"):
        usv_beacon.encode(usv_beacon.UsvBeacon(0, math.nan, 0, 0, 0, 0, 0.1, 0.1))


def test_the_usv_beacons_its_transceiver_every_period_once_its_pose_is_final():
    mounts = Mounts(transceiver_position_b=np.array([0.5, 0.0, 0.6]), transceiver_rotation_bT=np.eye(3),
                    gnss_position_b=np.array([0.0, 0.0, -1.2]))  # fmt: skip
    schedule = BeaconSchedule(2 * S, S, mounts, gnss_std_m=0.036, gnss_vertical_std_m=0.05, attitude_std_rad=0.01)
    gnss, attitude = SampleBuffer(10 * S), SampleBuffer(10 * S, quaternion=True)
    yaw = math.pi / 2  # heading east at 1.5 m/s
    q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    beacons = []
    for k in range(0, 26):  # GNSS 5 Hz, AHRS 10 Hz, up to 5 s
        t = k * 200_000_000
        gnss.add(t, [10.0, 1.5 * t / S, -1.2])
        attitude.add(t, q)
        attitude.add(t + 100_000_000, q)
        beacons += schedule.poll(gnss, attitude)
    assert [b.sample_ns for b in beacons] == [2 * S, 4 * S]
    b = beacons[0]
    assert b.ready_ns == 2 * S  # both streams had spoken at 2 s
    assert np.allclose(b.transceiver, [10.0, 3.0 + 0.5, -1.2 + 1.8])  # 0.5 m ahead (east), 1.8 m below the antenna
    assert np.allclose(b.velocity, [0.0, 1.5])
    assert b.horizontal_std_m == pytest.approx(math.hypot(0.036, math.hypot(0.5, 1.8) * 0.01))


def beacon_packet(sample_ns, position, velocity, emitted_ns, arrival_ns, std=(0.05, 0.05)):
    payload = usv_beacon.encode(usv_beacon.UsvBeacon(sample_ns, *position, *velocity, *std))
    return msgs.AcousticPacket(source="usv", kind=usv_beacon.KIND, payload=payload, emitted_ns=emitted_ns,
                               arrival_ns=arrival_ns)  # fmt: skip


def test_a_delivered_beacon_gives_the_range_at_its_arrival_from_the_usv_at_its_emission():
    cfg = OwttConfig(sound_speed_mps=1480.0, toa_std_s=1e-4)
    pkt = beacon_packet(10 * S, (100.0, 50.0, 0.6), (1.0, -0.5), emitted_ns=10 * S + 300_000_000,
                        arrival_ns=10 * S + 300_000_000 + 100_000_000)  # fmt: skip
    r = range_from_packet(pkt, cfg)
    assert r.arrival_ns == 10_400_000_000 and r.range_m == pytest.approx(148.0) and r.range_std_m == pytest.approx(0.148)
    assert np.allclose(r.usv_position, [100.3, 49.85, 0.6], atol=1e-3)  # carried 0.3 s on to the emission
    assert np.allclose(np.diag(r.usv_covariance), [0.0025, 0.0025, 0.0025], rtol=1e-3)
    untimed = beacon_packet(10 * S, (0, 0, 0), (0, 0), 0, 0)
    assert range_from_packet(untimed, cfg) == "owtt_untimed"
    assert range_from_packet(beacon_packet(10 * S, (0, 0, 0), (0, 0), S, 5 * S), cfg) == "owtt_too_far"
    garbled = beacon_packet(10 * S, (0, 0, 0), (0, 0), S, 2 * S)
    garbled.payload = garbled.payload[:-1] + b"\x00"
    assert range_from_packet(garbled, cfg) == "rejected:usv_beacon"


@pytest.fixture(scope="module")
def survey():
    """Two minutes without bottom lock: the INS alone drifts about a metre."""
    return synthetic.generate(duration_s=200.0, seed=11, sensor_profile="low-cost", leg_s=80, turn_s=40,
                              usbl_std_m=(0.1, 0.1, 0.1), mbes_beams=64, terrain_size_m=400.0,
                              dvl_loss=((40.0, 160.0),))  # fmt: skip


def usv_at(t_ns):
    """The USV circles 80 m from the survey start at 1.3 m/s."""
    a = 2 * math.pi * t_ns / S / 400.0
    return np.array([40.0 + 80.0 * math.cos(a), 80.0 * math.sin(a), 0.6]), 80.0 * 2 * math.pi / 400.0 * np.array(
        [-math.sin(a), math.cos(a)])


def beacons(survey, period_s=2.0, toa_std_s=2e-4, seed=3, water_mps=C):
    """(delivery ns, packet): emitted on the period, arriving at the transponder after the physical travel time
    (through water of speed water_mps; the UUV believes C)."""
    rng = np.random.default_rng(seed)
    out = []
    for t_e in range(int(period_s * S), int(survey.t_ns[-1]) - 2 * S, int(period_s * S)):
        u, v = usv_at(t_e)
        tau = 0.0
        for _ in range(4):  # the transponder where the wavefront meets it
            p, R = survey.truth_at(t_e + int(tau * 1e9))
            tau = float(np.linalg.norm(p + R @ TRANSPONDER - u)) / water_mps
        arrival = t_e + int((tau + rng.normal(0, toa_std_s)) * 1e9)
        position = u + rng.normal(0, 0.05, 3)
        out.append((arrival + 500_000_000, beacon_packet(t_e, position, v, t_e, arrival)))
    return out


def run(survey, aiding, packets, graph=None, until_ns=None):
    """The survey's messages (up to until_ns) and the packets at their delivery times through a coop NavCore."""
    core = NavCore(NavConfig.model_validate({"sensor_profile": "low-cost", "method": "coop",
                                             "acoustic_aiding": aiding, "graph": graph or {}}))  # fmt: skip
    out, i = [], 0
    for key, m in survey.messages:
        t = m.header.sample_ns
        if until_ns is not None and t > until_ns:
            break
        while i < len(packets) and packets[i][0] <= t:
            pkt = packets[i][1]
            pkt.header.stamp_ns = packets[i][0]
            out += core.handle("link", pkt, packets[i][0])
            i += 1
        out += core.handle(key.rsplit("/", 1)[1], m, t)
    return core, out


def test_ranges_alone_bound_the_drift_the_ins_alone_accumulates(survey):
    packets = beacons(survey)
    ins_core, ins_out = run(survey, "usbl", [])  # coop without any fix: the INS + submap graph
    core, out = run(survey, "owtt", packets)
    ate_without, _ = ate(survey, ins_out)
    ate_ranges, traj = ate(survey, out)
    counters = core.all_counters()
    assert counters["owtt:used"] > 0.9 * len(packets) and counters.get("owtt:gated", 0) < 0.05 * len(packets)
    # 0.53 against 0.91 m. With the inflated velocity noise without bottom lock (ekf.dvl_loss_velocity_random_walk
    # 0.5, the default before 2026-12-15) the INS drifted 1.27 m here and the ranges held 0.45 m.
    assert ate_without > 0.7 and ate_ranges < 0.6 * ate_without, (ate_ranges, ate_without)
    events = [m for k, m in out if k.endswith("/range_factors")]
    stats = range_stats(events)
    assert stats["owtt_ranges_used"] == counters["owtt:used"] and stats["owtt_ranges_received"] == len(events)
    assert all(e.arrival_ns > e.emitted_ns and 0.4 < e.latency_s < 0.6 for e in events)  # delivered 0.5 s after arrival
    assert traj.owtt_ranges == counters["owtt:used"]
    # with fixes on the same link the USBL method ignores beacons, the owtt one ignores fixes
    until = 40 * S  # a part of the survey is enough to see every beacon ignored
    usbl_core, _ = run(survey, "usbl", packets, until_ns=until)
    last = max(m.header.sample_ns for _, m in survey.messages if m.header.sample_ns <= until)
    assert usbl_core.all_counters()["usv_beacon_ignored"] == len([p for p in packets if p[0] <= last]) >= 15


def test_ranges_in_faster_water_are_rescaled_by_the_estimated_range_scale(survey):
    """The water is 1517 m/s, the UUV believes 1500: every range 1.1 % short. With graph.owtt_range_scale each
    range's event carries the graph's scale, which ends near 1500 / 1517, and the trajectory is better."""
    packets = beacons(survey, water_mps=1517.0)
    _, out_plain = run(survey, "owtt", packets)
    core, out = run(survey, "owtt", beacons(survey, water_mps=1517.0), graph={"owtt_range_scale": True})
    used = [m for k, m in out if k.endswith("/range_factors") and m.status == "used"]
    assert len(used) > 0.9 * len(packets) and all(np.isfinite(e.range_scale) and e.range_scale_std > 0 for e in used)
    assert abs(used[-1].range_scale - 1500.0 / 1517.0) < 3 * used[-1].range_scale_std + 1e-3, used[-1]
    plain = [m for k, m in out_plain if k.endswith("/range_factors")]
    assert all(np.isnan(e.range_scale) for e in plain)
    assert ate(survey, out)[0] < 0.6 * ate(survey, out_plain)[0]  # 0.47 against 1.16 m when written
