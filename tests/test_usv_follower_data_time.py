"""USV follower stepper: status snapshots, fix waiting and the fix-margin counter follow data times."""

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
