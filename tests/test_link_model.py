"""The pure acoustic link model: delay, loss statistics, bursts, range, queue, oversize, determinism."""

import itertools

import numpy as np
import pytest

from services.acoustic_link.channel import delivery_probability, expected_delivery_ratio
from services.acoustic_link.core import LinkCore, Packet
from services.acoustic_link.params import PROFILES, LinkParams

S = 1_000_000_000


def lossless(**kw) -> LinkParams:
    base = dict(
        latency_s=0.0, bitrate_bps=None, max_range_m=None, p_max=1.0, bit_error_rate=0.0, queue_max=1000
    )
    base.update(kw)
    return LinkParams(**base)


def send(core, n, period_s=1.0, size=30, direction="usv_to_uuv", t0_s=0.0):
    for i in range(n):
        core.submit(direction, Packet(i, "test", size, int((t0_s + i * period_s) * S)))
    return core.advance(int((t0_s + n * period_s + 1000) * S))


@pytest.mark.parametrize("range_m", [10.0, 180.0, 950.0])
def test_delay_is_range_over_c_plus_latency_plus_serialization(range_m):
    p = lossless(sound_speed_mps=1480.0, latency_s=0.35, bitrate_bps=200.0)
    core = LinkCore(p, seed=3, range_fn=lambda t: range_m)
    core.submit("usv_to_uuv", Packet(1, "usbl_fix", 30, 5 * S))
    expected_ns = 5 * S + round((range_m / 1480.0 + 0.35 + 30 * 8 / 200.0) * 1e9)
    deliveries, records = core.advance(expected_ns - 1)
    assert deliveries == []  # not a nanosecond early
    deliveries, _ = core.advance(expected_ns)
    assert [d.rx_ns for d in deliveries] == [expected_ns]
    assert records[0].fate == "delivered" and records[0].rx_ns == expected_ns
    assert records[0].propagation_s == pytest.approx(range_m / 1480.0)
    assert records[0].serialization_s == pytest.approx(1.2)


def test_ideal_profile_delivers_everything_immediately():
    core = LinkCore(PROFILES["ideal"], seed=1, range_fn=lambda t: 250.0)
    deliveries, records = send(core, 200)
    assert len(deliveries) == 200 and all(d.rx_ns == d.packet.tx_ns for d in deliveries)
    assert {r.fate for r in records} == {"delivered"}


@pytest.mark.parametrize("range_m,size", [(100.0, 30), (600.0, 30), (300.0, 200)])
def test_loss_rate_matches_range_and_size_model(range_m, size):
    p = lossless(
        max_range_m=1000.0, p_max=0.95, range_exponent=1.5, bit_error_rate=3e-4, max_payload_bytes=256
    )
    core = LinkCore(p, seed=11, range_fn=lambda t: range_m)
    n = 6000
    deliveries, _ = send(core, n, size=size)
    expected = delivery_probability(p, range_m, size)
    assert expected == pytest.approx(0.95 * (1 - (range_m / 1000) ** 1.5) * (1 - 3e-4) ** (8 * size))
    tol = 4 * np.sqrt(expected * (1 - expected) / n)
    assert abs(len(deliveries) / n - expected) < tol


def test_bursts_have_the_configured_mean_length_and_fraction():
    p = lossless(burst_fraction=0.2, burst_mean_packets=4.0, burst_loss=1.0)
    core = LinkCore(p, seed=5, range_fn=lambda t: 50.0)
    _, records = send(core, 20000, period_s=0.1)
    lost = np.array([r.fate == "lost_burst" for r in records])
    assert {r.fate for r in records} <= {"delivered", "lost_burst"}
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert runs.mean() == pytest.approx(4.0, rel=0.08)
    assert lost.mean() == pytest.approx(0.2, abs=0.02)


def test_typical_profile_long_run_delivery_matches_stationary_formula():
    p = PROFILES["typical"].model_copy(update={"queue_max": 100000})
    core = LinkCore(p, seed=2, range_fn=lambda t: 150.0)
    n = 8000
    deliveries, _ = send(core, n)
    expected = expected_delivery_ratio(p, 150.0, 30)
    assert len(deliveries) / n == pytest.approx(expected, abs=0.015)


def test_max_range_is_a_hard_limit():
    # A steep range term (exponent 200): inside the limit nearly lossless, beyond it always lost.
    p = lossless(max_range_m=300.0, range_exponent=200.0)
    ranges = iter([250.0, 300.5, 280.0, 1000.0])
    core = LinkCore(p, seed=1, range_fn=lambda t: next(ranges))
    deliveries, records = send(core, 4)
    assert [r.fate for r in records] == ["delivered", "lost_range", "delivered", "lost_range"]
    assert [d.packet.seq for d in deliveries] == [0, 2]


def test_half_duplex_queue_serialises_transmissions():
    # 100 B at 400 bps = 2 s on air: three packets handed over together go out back to back.
    core = LinkCore(lossless(bitrate_bps=400.0), seed=1, range_fn=lambda t: 0.0)
    for i in range(3):
        core.submit("usv_to_uuv", Packet(i, "x", 100, 10 * S))
    core.submit("uuv_to_usv", Packet(9, "x", 100, 10 * S))  # the other direction has its own channel
    deliveries, records = core.advance(30 * S)
    by_dir = {d: [x.rx_ns for x in deliveries if x.direction == d] for d in ("usv_to_uuv", "uuv_to_usv")}
    assert by_dir["usv_to_uuv"] == [12 * S, 14 * S, 16 * S]
    assert by_dir["uuv_to_usv"] == [12 * S]
    assert [r.queue_s for r in records if r.direction == "usv_to_uuv"] == [0.0, 2.0, 4.0]


@pytest.mark.parametrize("policy,kept", [("drop-oldest", [0, 3, 4]), ("drop-newest", [0, 1, 2])])
def test_queue_policy(policy, kept):
    core = LinkCore(
        lossless(bitrate_bps=80.0, queue_max=2, queue_policy=policy), seed=1, range_fn=lambda t: 0.0
    )
    for i in range(5):  # 10 B at 80 bps = 1 s on air; all handed over within 0.4 s
        core.submit("usv_to_uuv", Packet(i, "x", 10, 10 * S + i * 100_000_000))
    deliveries, records = core.advance(60 * S)
    assert [d.packet.seq for d in deliveries] == kept
    dropped = sorted(r.seq for r in records if r.fate == "queue_drop")
    assert dropped == sorted(set(range(5)) - set(kept))
    assert core.counters["usv_to_uuv:queue_drop"] == 2


def test_priority_kinds_wait_ahead_of_the_others_and_are_not_displaced_by_them():
    core = LinkCore(lossless(bitrate_bps=80.0, queue_max=2), seed=1, range_fn=lambda t: 0.0)  # drop-oldest
    arrivals = [(0, "usbl_fix"), (1, "usbl_fix"), (2, "usbl_fix"), (10, "mavlink"), (11, "mavlink"), (3, "usbl_fix")]
    for i, (seq, kind) in enumerate(arrivals):  # 10 B at 80 bps: 1 s on air; 0 on air, the rest queue
        core.submit("usv_to_uuv", Packet(seq, kind, 10, 10 * S + i * 50_000_000))
    deliveries, records = core.advance(60 * S)
    # [1, 2] -> 10 takes 1's place, ahead of 2 -> 11 takes 2's -> 3 finds only commands: dropped
    assert [d.packet.seq for d in deliveries] == [0, 10, 11]
    assert sorted(r.seq for r in records if r.fate == "queue_drop") == [1, 2, 3]
    core = LinkCore(lossless(bitrate_bps=80.0, queue_max=2), seed=1, range_fn=lambda t: 0.0)
    for i, (seq, kind) in enumerate([(0, "x"), (1, "x"), (10, "mavlink"), (11, "mavlink"), (12, "mavlink")]):
        core.submit("usv_to_uuv", Packet(seq, kind, 10, 10 * S + i * 50_000_000))
    deliveries, records = core.advance(60 * S)
    # 10 ahead of 1 -> 11 takes 1's place -> 12 finds only commands: the oldest command gives way (drop-oldest)
    assert [d.packet.seq for d in deliveries] == [0, 11, 12]
    assert sorted(r.seq for r in records if r.fate == "queue_drop") == [1, 10]


@pytest.mark.parametrize(("burst", "order"), [
    (4, [0, 10, 11, 12, 13, 1, 14, 15, 2]),  # after four commands in a row the waiting fix goes, then commands again
    (2, [0, 10, 11, 1, 12, 13, 2, 14, 15]),
    (1000, [0, 10, 11, 12, 13, 14, 15, 1, 2]),  # absolute priority: the fixes wait for the whole stream
])
def test_a_stream_of_priority_packets_lets_a_waiting_packet_through_after_priority_burst(burst, order):
    core = LinkCore(lossless(bitrate_bps=80.0, priority_burst=burst), seed=1, range_fn=lambda t: 0.0)
    arrivals = [(0, "usbl_fix"), (1, "usbl_fix"), (2, "usbl_fix"), *((10 + k, "mavlink") for k in range(6))]
    for i, (seq, kind) in enumerate(arrivals):  # 10 B at 80 bps: 1 s on air each; all but the first queue
        core.submit("usv_to_uuv", Packet(seq, kind, 10, 10 * S + i * 50_000_000))
    deliveries, records = core.advance(60 * S)
    assert [d.packet.seq for d in deliveries] == order
    assert all(r.fate == "delivered" for r in records)


def test_a_priority_packet_takes_the_newest_others_place_under_drop_newest():
    core = LinkCore(lossless(bitrate_bps=80.0, queue_max=2, queue_policy="drop-newest"), seed=1,
                    range_fn=lambda t: 0.0)  # fmt: skip
    for i, (seq, kind) in enumerate([(0, "usbl_fix"), (1, "usbl_fix"), (2, "usbl_fix"), (10, "mavlink"),
                                      (11, "mavlink"), (12, "mavlink")]):  # fmt: skip
        core.submit("usv_to_uuv", Packet(seq, kind, 10, 10 * S + i * 50_000_000))
    deliveries, records = core.advance(60 * S)
    assert [d.packet.seq for d in deliveries] == [0, 10, 11]  # 10 replaced 2, 11 replaced 1, 12 had no fix to take
    assert sorted(r.seq for r in records if r.fate == "queue_drop") == [1, 2, 12]


def test_a_packet_waiting_longer_than_its_kinds_ttl_expires_instead_of_being_sent():
    # 10 B at 80 bps: 1 s on air each; fixes handed over every 0.1 s all queue behind the first
    core = LinkCore(lossless(bitrate_bps=80.0, ttl_s={"usbl_fix": 2.5}), seed=1, range_fn=lambda t: 0.0)
    for i in range(6):
        core.submit("usv_to_uuv", Packet(i, "usbl_fix", 10, 10 * S + i * 100_000_000))
    core.submit("usv_to_uuv", Packet(9, "uuv_status", 10, 10 * S + 600_000_000))  # no ttl: waits as long as it must
    deliveries, records = core.advance(60 * S)
    # on air: 0 at 10 s, 1 at 11 s, 2 at 12 s (waited 1.8 s); at 13 s 3 has waited 2.7 s, 4 2.6 s, 5 2.5 s (goes)
    assert [d.packet.seq for d in deliveries] == [0, 1, 2, 5, 9]
    expired = [r for r in records if r.fate == "expired"]
    assert [r.seq for r in expired] == [3, 4]  # in the order they expired
    assert [r.queue_s for r in expired] == [2.5, 2.5] and not any(r.delivered for r in expired)
    assert core.counters["usv_to_uuv:expired"] == 2
    started = {r.seq: r.queue_s for r in records if r.fate == "delivered"}
    assert started[5] == pytest.approx(2.5) and started[9] == pytest.approx(3.4)


def test_expired_packets_make_room_in_a_full_queue_before_a_waiting_one_is_dropped():
    params = lossless(bitrate_bps=8.0, queue_max=2, ttl_s={"*": 1.0, "mavlink": 30.0})  # 10 B: 10 s on air
    core = LinkCore(params, seed=1, range_fn=lambda t: 0.0)
    core.submit("usv_to_uuv", Packet(0, "usbl_fix", 10, 10 * S))  # on air until 20 s
    core.submit("usv_to_uuv", Packet(1, "usbl_fix", 10, 11 * S))  # "*": expires after 12 s
    core.submit("usv_to_uuv", Packet(10, "mavlink", 10, 11 * S))  # its own 30 s
    core.submit("usv_to_uuv", Packet(2, "usbl_fix", 10, 15 * S))  # the queue is full, but 1 has expired: no drop
    deliveries, records = core.advance(60 * S)
    assert [d.packet.seq for d in deliveries] == [0, 10]  # 2 expired at 16 s, while 0 was still on air
    assert {r.seq: r.fate for r in records} == {0: "delivered", 1: "expired", 10: "delivered", 2: "expired"}
    assert core.counters["usv_to_uuv:queue_drop"] == 0


def test_a_node_config_passes_its_ttl_to_the_model_beside_its_profile():
    from services.acoustic_link.config import AcousticLinkConfig

    params = AcousticLinkConfig.model_validate({"profile": "harsh", "ttl_s": {"usbl_fix": 2.0, "*": 30.0}}).params()
    assert params.queue_max == 2 and params.bitrate_bps == 250.0  # the profile's
    assert (params.ttl_ns("usbl_fix"), params.ttl_ns("uuv_status")) == (2 * S, 30 * S)
    dynamic = AcousticLinkConfig.model_validate({"profile": "typical", "scheduler": "dynamic",
                                                 "value_base": {"mavlink": 4.0}}).params()  # fmt: skip
    assert (dynamic.scheduler, dynamic.value_of("mavlink"), dynamic.value_of("usbl_fix")) == ("dynamic", 4.0, 1.0)
    assert LinkParams(ttl_s={"usbl_fix": 2.0}).ttl_ns("mavlink") is None and PROFILES["harsh"].ttl_s == {}


@pytest.mark.parametrize("ttl", [0.0, -1.0, float("inf"), float("nan")])
def test_a_ttl_that_is_not_a_positive_finite_time_is_refused(ttl):
    with pytest.raises(ValueError, match="ttl_s must be positive and finite"):
        LinkParams(ttl_s={"usbl_fix": ttl})


def test_oversize_is_refused_at_the_sender_and_counted():
    core = LinkCore(lossless(max_payload_bytes=32), seed=1, range_fn=lambda t: 10.0)
    core.submit("uuv_to_usv", Packet(1, "big", 33, S))
    core.submit("uuv_to_usv", Packet(2, "ok", 32, S))
    deliveries, records = core.advance(10 * S)
    assert [r.fate for r in records] == ["oversize", "delivered"]
    assert [d.packet.seq for d in deliveries] == [2]
    assert core.counters["uuv_to_usv:oversize"] == 1


def test_reordering_and_duplicates():
    p = lossless(reorder_probability=0.3, reorder_max_s=5.0, duplicate_probability=0.1, duplicate_delay_s=0.5)
    core = LinkCore(p, seed=8, range_fn=lambda t: 0.0)
    deliveries, records = send(core, 2000)
    seqs = [d.packet.seq for d in deliveries if not d.duplicate]
    assert sorted(seqs) == list(range(2000))  # nothing lost, only out of order
    inversions = sum(a > b for a, b in zip(seqs, seqs[1:], strict=False))
    assert inversions > 100
    dups = [d for d in deliveries if d.duplicate]
    assert len(dups) / 2000 == pytest.approx(0.1, abs=0.025)
    first = {d.packet.seq: d.rx_ns for d in deliveries if not d.duplicate}
    assert all(d.rx_ns - first[d.packet.seq] == S // 2 for d in dups)
    assert sum(r.fate == "duplicate" for r in records) == len(dups)


def test_deterministic_by_seed_and_directions_independent():
    def fates(seed, other_traffic):
        core = LinkCore(PROFILES["harsh"], seed=seed, range_fn=lambda t: 200.0)
        out = []
        for i in range(300):
            core.submit("usv_to_uuv", Packet(i, "x", 30, i * 2 * S))
            if other_traffic:
                core.submit("uuv_to_usv", Packet(i, "y", 20, i * 2 * S))
            _, recs = core.advance(i * 2 * S)
            out += [(r.fate, r.rx_ns) for r in recs if r.direction == "usv_to_uuv"]
        _, recs = core.advance(10_000 * S)
        return out + [(r.fate, r.rx_ns) for r in recs if r.direction == "usv_to_uuv"]

    assert fates(4, False) == fates(4, False)
    assert fates(4, False) == fates(4, True)
    assert fates(4, False) != fates(5, False)


def test_deliveries_carry_their_emission_and_first_arrival_times_for_one_way_travel_time():
    p = lossless(latency_s=0.4, bitrate_bps=1000.0, propagation_delay=False, clock_offset_s=1e-4)
    core = LinkCore(p, seed=3, range_fn=lambda t: 150.0, travel_fn=lambda d, t: 0.1 + t * 1e-12)
    core.submit("usv_to_uuv", Packet(1, "usv_beacon", 27, 5 * S))
    core.submit("usv_to_uuv", Packet(2, "usv_beacon", 27, 5 * S))  # waits for the channel: 0.216 s on air
    first, second = core.advance(20 * S)[0]
    assert first.emitted_ns == 5 * S and second.emitted_ns == 5 * S + 216_000_000
    for d in (first, second):  # physical travel time although the delivery models no propagation
        assert d.arrival_ns == d.emitted_ns + round((0.1 + d.emitted_ns * 1e-12 + 1e-4) * 1e9)
        assert d.rx_ns == d.emitted_ns + round((0.216 + 0.4) * 1e9)
    untimed = LinkCore(p, seed=3, range_fn=lambda t: 150.0)  # no travel time known: not timed, counted
    untimed.submit("usv_to_uuv", Packet(1, "usv_beacon", 27, 5 * S))
    assert untimed.advance(20 * S)[0][0].arrival_ns == 0 and untimed.counters["arrival_untimed"] == 1


def test_the_clock_offset_drifts_and_has_opposite_signs_in_the_two_directions():
    # UUV clock minus USV clock: 0.1 ms at t = 0, drifting 1 ppm (a TCXO): 0.1 ms + 1 us per s
    p = lossless(latency_s=0.4, bitrate_bps=None, clock_offset_s=1e-4, clock_drift_ppm=1.0)
    core = LinkCore(p, seed=3, range_fn=lambda t: 150.0, travel_fn=lambda d, t: 0.1)
    core.submit("usv_to_uuv", Packet(1, "usv_beacon", 27, 1000 * S))
    core.submit("uuv_to_usv", Packet(2, "uuv_status", 27, 1000 * S))
    by_direction = {d.direction: d for d in core.advance(1010 * S)[0]}
    at_uuv, at_usv = by_direction["usv_to_uuv"], by_direction["uuv_to_usv"]
    offset = 1e-4 + 1e-6 * 1000.0  # at the emission, 1000 s
    assert at_uuv.arrival_ns - at_uuv.emitted_ns == round((0.1 + offset) * 1e9)  # read on the UUV's clock
    assert at_usv.arrival_ns - at_usv.emitted_ns == round((0.1 - offset) * 1e9)  # on the USV's
    assert p.clock_offset_at(0.0) == 1e-4 and abs(p.clock_offset_at(2000.0) - 2.1e-3) < 1e-15


def test_arrival_jitter_has_its_sigma_and_never_moves_the_losses():
    typical = PROFILES["typical"]
    jittered = LinkCore(typical, seed=5, range_fn=lambda t: 400.0, travel_fn=lambda d, t: 0.25)
    plain = LinkCore(typical.model_copy(update={"toa_jitter_s": 0.0}), seed=5, range_fn=lambda t: 400.0)
    a, ra = send(jittered, 3000, period_s=2.0)
    b, rb = send(plain, 3000, period_s=2.0)
    assert [(r.seq, r.fate, r.rx_ns) for r in ra] == [(r.seq, r.fate, r.rx_ns) for r in rb]
    errors = np.array([(d.arrival_ns - d.emitted_ns) / 1e9 - 0.25 for d in a if not d.duplicate])
    assert len(errors) > 2500 and abs(errors.mean()) < 2e-5
    assert errors.std() == pytest.approx(typical.toa_jitter_s, rel=0.05)


@pytest.mark.parametrize("sound_speed_profile", [None, [(0.0, 1540.0), (40.0, 1500.0), (300.0, 1490.0)]])
def test_the_travel_time_meets_the_receiver_where_the_wavefront_reaches_it(sound_speed_profile):
    """The link service's travel time: USV transceiver at the emission to the UUV transponder at the arrival,
    at 1500 m/s or along a straight ray through a sound-speed profile."""
    from types import SimpleNamespace

    from coopnav.acoustic.sound_speed import SoundSpeedProfile
    from coopnav.schemas import msgs
    from services.acoustic_link.__main__ import LinkService
    from services.acoustic_link.config import AcousticLinkConfig

    cfg = AcousticLinkConfig.model_validate({"profile": "typical", "sound_speed_profile": sound_speed_profile})
    node = SimpleNamespace(config=cfg, scenario=SimpleNamespace(scenario=SimpleNamespace(seed=1)), now_ns=0,
                           counters={}, count=lambda name: None, publish=lambda *a, **k: None)  # fmt: skip
    svc = LinkService(node)
    yaw = 0.5  # the UUV heads 0.5 rad east of north at 2 m/s, 400 m away and 100 m down
    q = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    v = 2.0 * np.array([np.cos(yaw), np.sin(yaw), 0.0])

    def uuv_at(t_s):
        return np.array([400.0, 50.0, 100.0]) + v * t_s

    for vehicle, at, quat, vel in (("uuv", uuv_at, q, v), ("usv", lambda t: np.array([0.0, 0.0, 0.0]), (1, 0, 0, 0), 0 * v)):
        m = msgs.GroundTruthSeries(vehicle=vehicle, sample_ns=[k * 20_000_000 for k in range(51)])
        for k in range(51):
            m.position_m.extend(at(k * 0.02).tolist())
            m.orientation_wxyz.extend(quat)
            m.velocity_map_mps.extend(np.asarray(vel, float).tolist())
        svc.on_truth(vehicle, m)
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    source = np.array([0.5, 0.0, 0.6])  # the USV transceiver (identity attitude)
    taus = np.linspace(0.2, 0.4, 200001)  # brute force: |transponder(t + tau) - source| = c tau
    transponder = np.array([400.0, 50.0, 100.0]) + np.outer(0.5 + taus, v) + R @ [-0.2, 0.0, -0.13]
    c = 1500.0  # the ray's harmonic-mean speed (the UUV keeps its depth)
    if sound_speed_profile is not None:
        c = SoundSpeedProfile(sound_speed_profile).harmonic_mean_speed(source[2], transponder[0, 2])
        assert 1500.0 < c < 1520.0
    gap = np.abs(np.linalg.norm(transponder - source, axis=1) - c * taus)
    assert svc.travel_s("usv_to_uuv", 500_000_000) == pytest.approx(taus[np.argmin(gap)], abs=2e-6)
    assert svc.travel_s("usv_to_uuv", 500_000_000) > np.linalg.norm(uuv_at(0.5) + R @ [-0.2, 0.0, -0.13] - source) / c


def test_rotating_by_many_quaternions_matches_one_at_a_time():
    from coopnav.geometry import quat_to_rot, rotate_by_quats

    q = np.random.default_rng(1).normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = np.array([0.5, -0.2, 0.6])  # the link rotates each truth sample's transducer lever arm so
    assert np.allclose(rotate_by_quats(q, v), [quat_to_rot(qi) @ v for qi in q], atol=1e-14)
    w, u = q[:, :1], q[:, 1:]  # the vector form v + w t + u x t, t = 2 u x v: the same bits (runs stay identical)
    t = 2.0 * np.cross(u, v)
    np.testing.assert_array_equal(rotate_by_quats(q, v), v + w * t + np.cross(u, t))
    many = np.tile(q, (3, 1))  # more rows than SCALAR_ROWS: the array form, the same bits again
    np.testing.assert_array_equal(rotate_by_quats(many, v), np.tile(rotate_by_quats(q, v), (3, 1)))
    assert rotate_by_quats(q[:0], v).shape == (0, 3)


def test_late_arrivals_are_outliers_on_their_own_stream():
    """5 % of the arrivals lock onto a later path, up to 20 ms late; every other arrival keeps its jitter."""
    base = lossless(latency_s=0.4, toa_jitter_s=2e-4)
    late = base.model_copy(update={"late_arrival_probability": 0.05, "late_arrival_max_s": 0.02})

    def arrivals(p):
        core = LinkCore(p, seed=9, range_fn=lambda t: 150.0, travel_fn=lambda d, t: 0.1)
        for i in range(2000):
            core.submit("usv_to_uuv", Packet(i, "usv_beacon", 27, i * 2 * S))
        deliveries, _ = core.advance(5000 * S)
        return np.array([d.arrival_ns - d.emitted_ns for d in deliveries]) * 1e-9, core.counters

    plain, _ = arrivals(base)
    with_late, counters = arrivals(late)
    excess = with_late - plain
    outliers = excess > 1e-8
    assert counters["usv_to_uuv:late_arrival"] == outliers.sum()
    assert 0.035 < outliers.mean() < 0.065 and excess.max() <= 0.02 and excess[outliers].mean() > 0.007
    assert np.abs(excess[~outliers]).max() < 2e-9  # the same jitter (to the ns rounding) where no reflection
    with pytest.raises(ValueError, match="late_arrival_max_s"):
        LinkParams(late_arrival_probability=0.1)


def test_every_fate_the_link_records_is_one_the_schema_names_and_the_sweep_counts():
    import re
    from pathlib import Path

    from coopnav.analysis.sweep_out import LINK_FATES
    from services.acoustic_link.core import FATES

    root = Path(__file__).resolve().parents[1]
    proto = (root / "schemas" / "link.proto").read_text()
    fate_line = next(line for line in proto.splitlines() if "string fate" in line)
    assert tuple(re.findall(r'"(\w+)"', fate_line)) == FATES  # the schema's list, in its order
    emitted = set()
    for name in ("core.py", "fake.py", "channel.py"):
        src = (root / "services" / "acoustic_link" / name).read_text()
        emitted |= set(re.findall(r'_record\([^)]*?"(\w+)"', src)) | set(re.findall(r'return "(\w+)"', src))
    assert {"oversize", "queue_drop", "expired", "dark", "dark_in_flight", "duplicate", "lost_script",
            "lost_burst", "lost_random", "lost_range", "delivered"} <= emitted  # the patterns found them
    assert emitted <= set(FATES)
    assert set(LINK_FATES) == set(FATES) - {"delivered"}  # sweep.csv: a column per fate but the delivered count


def _backlog_order(params, kinds: dict[str, int], slots: int) -> list[str]:
    """Kinds in the order a backlogged channel sends them: `kinds` packets of each handed over at 10 s (1 s on air each)."""
    core = LinkCore(params, seed=1, range_fn=lambda t: 0.0)
    seq = itertools.count()
    for kind, n in kinds.items():
        for _ in range(n):
            core.submit("usv_to_uuv", Packet(next(seq), kind, 10, 10 * S))
    deliveries, _ = core.advance((12 + slots) * S)
    return [d.packet.kind for d in deliveries][:slots]


def test_the_dynamic_scheduler_shares_a_backlogged_channel_by_value():
    params = lossless(bitrate_bps=80.0, scheduler="dynamic", value_base={"usbl_fix": 3.0, "*": 1.0})
    order = _backlog_order(params, {"usbl_fix": 200, "uuv_status": 200}, 200)
    assert order[:2] == ["usbl_fix", "uuv_status"]  # neither went before: the higher value first, then the other
    fixes, statuses = order.count("usbl_fix"), order.count("uuv_status")
    assert 2.7 <= fixes / statuses <= 3.3  # each goes once value x its wait beats the other's
    run = max(len(r) for r in "".join("f" if k == "usbl_fix" else "s" for k in order).split("s"))
    assert run <= 3  # never starved: the status goes at least every fourth slot
    equal = _backlog_order(lossless(bitrate_bps=80.0, scheduler="dynamic"), {"a": 50, "b": 50}, 40)
    assert equal == ["a", "b"] * 20  # equal values take turns (a tie goes to the one handed over first)


def test_the_dynamic_scheduler_lets_a_waiting_kind_through_a_stream_the_priority_rule_gives_the_channel():
    stream = {"mavlink": 60, "usbl_fix": 5}
    absolute = lossless(bitrate_bps=80.0, priority_burst=1000)
    assert _backlog_order(absolute, stream, 60) == ["mavlink"] * 60  # the fixes wait for the whole stream
    dynamic = lossless(bitrate_bps=80.0, priority_burst=1000, scheduler="dynamic", value_base={"mavlink": 10.0})
    order = _backlog_order(dynamic, stream, 60)
    assert order.count("usbl_fix") == 5 and order.index("usbl_fix") == 1  # ranked by value x wait: soon, and again
    gaps = np.diff([i for i, k in enumerate(order) if k == "usbl_fix"])
    assert list(gaps) == [11] * 4  # a fix each time ten commands' worth of waiting has built up


def test_a_shorter_ttl_ranks_a_kind_up_faster_under_the_dynamic_scheduler():
    params = lossless(bitrate_bps=80.0, scheduler="dynamic", ttl_s={"fresh": 100.0, "*": 400.0})
    order = _backlog_order(params, {"fresh": 100, "slow": 100}, 100)  # none expires within the 100 s
    assert 3.6 <= order.count("fresh") / order.count("slow") <= 4.4  # value / ttl: 1/100 against 1/400


@pytest.mark.parametrize("value", [0.0, -1.0, float("inf")])
def test_a_value_that_is_not_positive_and_finite_is_refused(value):
    with pytest.raises(ValueError, match="value_base"):
        LinkParams(value_base={"usbl_fix": value})
