"""usv_usbl core: a fix depends on the data, not on how the input streams interleave.

Each stream (GNSS, AHRS, USBL) arrives in its own time order, but the three are handled in
whatever order their subscriptions deliver them, and the clock may run ahead of them all.
Every interleaving (and any clock) must give the same fixes, with the same ready time.
"""

import itertools

import numpy as np
import pytest

from coopnav import geometry
from services.usv_usbl.core import Measurement, UsblCore
from tests.test_usbl_fix import MOUNTS, measure, noise_of, usv_truth

S = 1_000_000_000
P_TRUE = np.array([60.0, -25.0, 45.0])


def streams():
    """(kind, t_ns, payload) per stream, each in time order: GNSS 5 Hz, AHRS 10 Hz, 2 pings."""
    gnss = [("gnss", int(k * 0.2 * S), usv_truth(k * 0.2)[0]) for k in range(16)]
    gnss[7] = ("gnss_invalid", gnss[7][1], None)  # 1.4 s: flagged invalid, no position
    ahrs = [("ahrs", int(k * 0.1 * S), geometry.euler_to_quat(*usv_truth(k * 0.1)[1])) for k in range(31)]
    pings = []
    for ping, t_ping, release in ((1, 1.05, 1.13), (2, 2.05, 2.15)):
        antenna, rpy = usv_truth(t_ping)
        m = Measurement(ping, int(t_ping * S), *measure(P_TRUE, antenna, rpy), released_ns=int(release * S))
        pings.append(("usbl", m.released_ns, m))
    return [gnss, ahrs, pings]


def run(order, clock_ns):
    core = UsblCore(MOUNTS, noise_of("high-cost"))
    queues = [list(s) for s in streams()]
    fixes = []
    for which in order:
        kind, t, x = queues[which].pop(0)
        if kind == "gnss":
            core.add_gnss(t, x)
        elif kind == "gnss_invalid":
            core.gnss_invalid(t)
        elif kind == "ahrs":
            core.add_ahrs(t, x)
        else:
            core.add_measurement(x)
        fixes += core.poll(clock_ns(t))
    return core, fixes


def orders(rng, n):
    sizes = [len(s) for s in streams()]
    yield [i for i, k in enumerate(sizes) for _ in range(k)]  # GNSS, then AHRS, then the pings
    yield [i for i, k in reversed(list(enumerate(sizes))) for _ in range(k)]  # pings first
    for _ in range(n):
        seq = [i for i, k in enumerate(sizes) for _ in range(k)]
        rng.shuffle(seq)
        yield seq


def key(fix):
    return (fix.ping_id, fix.sample_ns, fix.ready_ns, fix.position.tobytes(), fix.covariance.tobytes())


@pytest.mark.parametrize("clock", ["with_data", "far_ahead"])
def test_any_interleaving_gives_the_same_fixes(clock):
    # "far_ahead": the clock is 0.9 s past each sample when it is handled (a lagging subscription)
    clock_ns = (lambda t: t) if clock == "with_data" else (lambda t: t + int(0.9 * S))
    _, reference = run(next(orders(np.random.default_rng(0), 0)), lambda t: t)
    assert [f.ping_id for f in reference] == [1, 2]
    for f in reference:
        assert np.linalg.norm(f.position - P_TRUE) < 0.02
    # ready = the first 5 Hz GNSS sample after the ping (later than the release and the AHRS),
    # not when the fix happened to be computed
    assert [f.ready_ns for f in reference] == [int(1.2 * S), int(2.2 * S)]
    for order in orders(np.random.default_rng(1), 40):
        core, fixes = run(order, clock_ns)
        assert [key(f) for f in fixes] == [key(f) for f in reference]
        assert core.counters["pose_timeout"] == core.counters["no_pose"] == 0


def test_ready_time_waits_for_the_first_pose_sample_after_the_ping():
    core = UsblCore(MOUNTS, noise_of("high-cost"))
    antenna, rpy = usv_truth(0.95)
    core.add_measurement(Measurement(5, int(0.95 * S), *measure(P_TRUE, antenna, rpy), released_ns=int(0.99 * S)))
    for t in (0.6, 0.8, 1.0):
        core.add_gnss(int(t * S), usv_truth(t)[0])
    for t, _ in zip(np.arange(0.5, 0.95, 0.1), itertools.count()):
        core.add_ahrs(int(t * S), geometry.euler_to_quat(*usv_truth(t)[1]))
    assert core.poll(int(3.0 * S)) == []  # AHRS has not reached 0.95 s: wait (the clock does not matter)
    core.add_ahrs(int(1.0 * S), geometry.euler_to_quat(*usv_truth(1.0)[1]))
    (fix,) = core.poll(int(3.0 * S))
    assert fix.ready_ns == int(1.0 * S)


def test_a_pose_stream_invalid_past_the_ping_is_final_and_extrapolated():
    core = UsblCore(MOUNTS, noise_of("high-cost"), max_extrapolation_ns=S // 4)
    for k in range(6):
        t = 0.2 * k
        core.add_gnss(int(t * S), usv_truth(t)[0])
        core.add_ahrs(int(t * S), geometry.euler_to_quat(*usv_truth(t)[1]))
    antenna, rpy = usv_truth(1.1)
    core.add_measurement(Measurement(6, int(1.1 * S), *measure(P_TRUE, antenna, rpy), released_ns=int(1.15 * S)))
    core.add_ahrs(int(1.2 * S), geometry.euler_to_quat(*usv_truth(1.2)[1]))
    assert core.poll() == []  # GNSS still at 1.0 s
    core.gnss_invalid(int(1.2 * S))  # the stream passed the ping without a position
    (fix,) = core.poll()
    assert core.counters["extrapolated_pose"] == 1 and fix.ready_ns == int(1.2 * S)
    assert np.linalg.norm(fix.position - P_TRUE) < 0.05


def test_a_silent_pose_stream_is_given_up_after_max_wait():
    core = UsblCore(MOUNTS, noise_of("high-cost"), max_wait_ns=5 * S)
    core.add_gnss(0, usv_truth(0.0)[0])
    core.add_ahrs(0, geometry.euler_to_quat(*usv_truth(0.0)[1]))
    core.add_measurement(Measurement(7, int(1.0 * S), 60.0, 0.1, 0.5, released_ns=int(1.1 * S)))
    assert core.poll(int(5.9 * S)) == [] and core.pending
    assert core.poll(int(6.0 * S)) == [] and not core.pending
    assert core.counters["pose_timeout"] == 1 and core.counters["no_pose"] == 1
