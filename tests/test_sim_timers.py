"""A node's sim-time timers (coopnav/sim_timers.py): periods from a first due time, one-shots, no burst after a
jump of the clock, cancelled ones dropped, ties in the order made."""

from coopnav.sim_timers import SimTimers

S = 1_000_000_000


def run(timers: SimTimers, times_s: list[float]) -> list[tuple[str, float]]:
    fired = []
    for t in times_s:
        timers.fire(round(t * S), lambda tag, fn, now: (fired.append((tag, now / S)), fn(now)))
    return [(tag.removeprefix("timer:"), t) for tag, t in fired]


def tick(now_ns: int) -> None:
    pass


def once(now_ns: int) -> None:
    pass


def test_periods_one_shots_a_jump_and_a_cancel():
    timers = SimTimers()
    timers.every(0, 1.0, tick)  # due 1, 2, 3, ...
    timers.after(0, 1.5, once)
    late = timers.every(0, 0.5, tick, start_s=0.0)  # due at once, then every 0.5 s
    assert run(timers, [0.0, 1.0, 1.6]) == [("tick", 0.0), ("tick", 1.0), ("tick", 1.0), ("once", 1.6),
                                            ("tick", 1.6)]  # fmt: skip (both due at 1.5 s: in the order made)
    late.cancel()
    assert run(timers, [5.0, 5.5, 6.0]) == [("tick", 5.0), ("tick", 6.0)]  # 2..5 s missed: fired once, not four times
