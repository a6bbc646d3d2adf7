"""SenderHorizon: the link model runs to the slowest live sender's processed time."""

from services.acoustic_link.horizon import SenderHorizon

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
