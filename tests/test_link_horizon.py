"""SenderHorizon: the link model runs to the slowest live sender's processed time; TruthHorizon:
and, while ground truth flows, no further than both vehicles' newest truth."""

from services.acoustic_link.horizon import SenderHorizon, TruthHorizon

S = 1_000_000_000


def test_limit_is_the_slowest_reported_sender_and_never_ahead_of_now():
    h = SenderHorizon(("usv_usbl", "uuv_autopilot"), stale_s=3.0)
    assert h.limit(5 * S) == 5 * S  # nobody reported yet: nobody waited for
    h.report("usv_usbl", 4 * S)
    assert h.limit(5 * S) == 4 * S
    h.report("uuv_autopilot", 3 * S)
    assert h.limit(5 * S) == 3 * S
    h.report("uuv_autopilot", 2 * S)  # progress never goes back
    assert h.limit(5 * S) == 3 * S
    h.report("uuv_autopilot", 9 * S)
    assert h.limit(5 * S) == 4 * S  # ahead of now: now bounds it
    h.report("someone_else", 0)  # not a sender
    assert h.limit(5 * S) == 4 * S


def test_a_stale_sender_is_not_waited_for_and_counted():
    h = SenderHorizon(("usv_usbl", "uuv_autopilot"), stale_s=3.0)
    h.report("usv_usbl", 10 * S)
    h.report("uuv_autopilot", 6 * S)
    assert h.limit(9 * S) == 6 * S and h.stale_skips == 0
    assert h.limit(10 * S) == 10 * S and h.stale_skips == 1  # 4 s behind: gone


def test_while_truth_flows_the_limit_is_the_older_vehicles_newest_truth():
    h = TruthHorizon(("uuv", "usv"))
    T = S // 10  # the simulator's truth series: one per vehicle every 0.1 s, ending at the tick
    h.observe("uuv", 10 * T)
    h.observe("usv", 10 * T)
    assert h.limit(11 * T) is None  # one series each: its period is not known yet, nothing waited for
    h.observe("uuv", 11 * T)
    h.observe("usv", 11 * T)
    # clock(1.2 s) is handled before the series ending at 1.2 s: hold at 1.1 s until it comes
    assert h.limit(12 * T) == 11 * T
    h.observe("uuv", 12 * T)
    assert h.limit(12 * T) == 11 * T  # the USV's series for 1.2 s is still out
    h.observe("usv", 12 * T)
    assert h.limit(12 * T) == 12 * T
    h.observe("usv", 5 * T)  # an older series (out of order) changes nothing
    assert h.limit(12 * T) == 12 * T


def test_truth_that_stops_is_not_waited_for():
    h = TruthHorizon(("uuv", "usv"))
    for k in (1, 2):
        h.observe("uuv", k * S)
        h.observe("usv", k * S)
    assert h.limit(3 * S) == 2 * S  # one period (1 s) past the newest: still flowing
    assert h.limit(3 * S + 1) is None  # more than a period: stopped (a test driver, a simulator gone)
    h.observe("uuv", 4 * S)
    h.observe("usv", 4 * S)  # flowing again, at a 2 s period now
    assert h.limit(5 * S) == 4 * S
