"""USV follower stepper: status snapshots, fix and link waiting and the fix-margin counter follow data times."""

from coopnav.uuv_status import UuvStatus
from tests.test_determinism_commanders import MS, usv_events
from tests.test_determinism_commanders import feed_follower as run


def with_pings(events, lost=()):
    """The simulator's raw USBL ping k (k s) heard 0.1 s after it; fixes of pings in `lost` never come."""
    events = [e for e in events if not (e[0] == "fix" and e[1] // (1000 * MS) in lost)]
    for k in range(1, 20):
        pos = next(i for i, e in enumerate(events) if e[0] != "fix" and e[1] >= k * 1000 * MS + 100 * MS)
        events.insert(pos, ("ping", k * 1000 * MS, True))
    return events


def commands(out):
    return [(c.sample_ns, c.next_sample_ns, c.setpoints) for c in out]


def test_a_fix_later_than_its_use_is_waited_for_when_its_ping_is_known():
    reference, _ = run(with_pings(usv_events(seconds=20.0, fix_delays_ns=[300 * MS] * 30)))
    slow, stepper = run(with_pings(usv_events(seconds=20.0, fix_delays_ns=[2600 * MS] * 30)))
    assert commands(slow) == commands(reference) and len(reference) >= 190
    assert stepper.late_fixes == 0 and stepper.held_commands >= 15
    unheard, stepper = run(usv_events(seconds=20.0, fix_delays_ns=[2600 * MS] * 30))  # no pings: late
    assert stepper.late_fixes > 0 and commands(unheard) != commands(reference)


def test_a_fix_that_never_comes_is_given_up_and_control_goes_on():
    reference, _ = run(with_pings(usv_events(seconds=20.0)))
    out, stepper = run(with_pings(usv_events(seconds=20.0), lost={5}))
    assert stepper.fixes_given_up == 1 and stepper.late_fixes == 0 and stepper.held_commands == 1
    # held ~3 s of AHRS time at 7 s, then every command is still made, in order
    assert [c.sample_ns for c in out] == [c.sample_ns for c in reference]
    # (the synthetic UUV moves on a straight line, so predicting from fix 4 steers as from fix 5)


def test_status_is_taken_once_per_status_period_of_sample_time_whatever_the_fix_latency():
    quick, _ = run(usv_events(seconds=20.0, fix_delays_ns=[100 * MS] * 30))
    slow, _ = run(usv_events(seconds=20.0, fix_delays_ns=[1700 * MS] * 30))
    status = [(c.sample_ns, c.status) for c in quick if c.status is not None]
    assert [t for t, _ in status] == [k * 1000 * MS for k in range(len(status))] and len(status) >= 19
    assert status == [(c.sample_ns, c.status) for c in slow if c.status is not None]
    assert status[-1][1]["state"] == "follow" and 0.0 <= status[-1][1]["fix_age_s"] <= 1.0


def test_fix_margin_counts_how_close_a_fix_came_to_its_use():
    _, early = run(usv_events(seconds=20.0, fix_delays_ns=[300 * MS] * 30))
    _, later = run(usv_events(seconds=20.0, fix_delays_ns=[1500 * MS] * 30))
    _, late = run(usv_events(seconds=20.0, fix_delays_ns=[2300 * MS] * 30))
    # margin = ping - use horizon at arrival = fix_age_s (2 s) - latency, to the 0.1 s command grid
    assert 1600 * MS <= early.min_fix_margin_ns <= 1800 * MS and early.late_fixes == 0
    assert 400 * MS <= later.min_fix_margin_ns <= 600 * MS and later.late_fixes == 0
    assert late.min_fix_margin_ns < 0 and late.late_fixes > 0


def with_link(events, lag_ns, horizons=True):
    """The UUV's uuv_status every 2 s (delivered at 0.5 + 2k s; estimate 0.3 s older) and the link's
    delivery horizon every 0.1 s, each published lag_ns after its time (a delivery before the horizon
    that covers it, as the link does). Fixes removed: the follower has only the statuses to go by."""
    events = [e for e in events if e[0] != "fix"]
    link = []
    for k in range(1, 200):
        through = k * 100 * MS
        if through % (2000 * MS) == 500 * MS:
            est_ms = through // MS - 300
            status = UuvStatus(0, 0, 1, est_ms, 40 + est_ms / 1000, 10.0, 30.0, None, 0.0, 0.9)
            link.append(("status", through, status))
        if horizons:
            link.append(("horizon", through, None))
    for kind, t, p in link:
        pos = next((i for i, e in enumerate(events) if e[0] in ("ahrs", "gnss") and e[1] >= t + lag_ns), len(events))
        events.insert(pos, (kind, t, p))
    return events


def test_status_packets_steer_from_their_delivery_plus_status_age_however_late_they_arrive():
    reference, quick = run(with_link(usv_events(seconds=20.0), lag_ns=50 * MS), await_link=True)
    states = [c.status["state"] for c in reference if c.status is not None]
    assert states[0] == "wait" and states[-1] == "seek" and states.index("seek") == 5  # 0.5 s + 4 s, 1 s grid
    assert quick.late_statuses == 0 and quick.held_commands == 0 and len(reference) >= 190
    # later than status_age_s (4 s): the commands wait for the link's horizon and come out the same
    slow, stepper = run(with_link(usv_events(seconds=20.0), lag_ns=4500 * MS), await_link=True)
    assert commands(slow) == commands(reference)
    assert stepper.late_statuses == 0 and stepper.held_commands >= 100
    # not waiting for the link (it is not there), the same late statuses are late, and it shows
    unwaited, stepper = run(with_link(usv_events(seconds=20.0), lag_ns=4500 * MS))
    assert stepper.late_statuses > 0 and commands(unwaited) != commands(reference)


def test_a_link_horizon_that_never_comes_is_given_up_once_and_control_goes_on():
    reference, _ = run(with_link(usv_events(seconds=20.0), lag_ns=50 * MS), await_link=True)
    out, stepper = run(with_link(usv_events(seconds=20.0), lag_ns=50 * MS, horizons=False), await_link=True)
    assert stepper.link_waits_given_up == 1 and stepper.link_stalled
    assert [c.sample_ns for c in out] == [c.sample_ns for c in reference]
