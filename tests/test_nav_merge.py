"""InputMerger: sensor streams and link deliveries released in sample-time order, whatever the arrival order."""

import itertools

import numpy as np

from services.uuv_nav.merge import InputMerger

MS = 1_000_000
AWAITED = ("ahrs", "dvl", "link")


def streams(seed: int) -> dict[str, list[int]]:
    """AHRS at 20 Hz, DVL at 5 Hz, a few link deliveries at odd times, over 3 s (ms -> ns)."""
    rng = np.random.default_rng(seed)
    link = sorted(int(t) for t in rng.integers(1, 3000, 4))
    return {"ahrs": [50 * MS * k for k in range(1, 60)], "dvl": [200 * MS * k for k in range(1, 15)],
            "link": [t * MS for t in link]}  # fmt: skip


def arrivals(s: dict[str, list[int]], seed: int, horizon_every_ns: int = 100 * MS, horizon_lag_ns: int = 700 * MS):
    """One possible interleaving: each stream in its own order, up to 0.3 s late against the others;
    the link's horizon (deliveries complete up to h) comes 0.7 s late, after the deliveries it covers."""
    rng = np.random.default_rng(seed)
    events = []  # (arrival time, kind, t)
    for kind in ("ahrs", "dvl", "link"):
        arrival = 0
        for t in s[kind]:
            arrival = max(arrival, t + int(rng.integers(0, 300 * MS)))  # in order within the stream
            events.append((arrival, kind, t))
    link_arrivals = [a for a, k, _ in events if k == "link"]
    for h in range(horizon_every_ns, 4000 * MS, horizon_every_ns):
        covered = [a for a, (t) in zip(link_arrivals, s["link"], strict=True) if t <= h]
        events.append((max([h + horizon_lag_ns] + covered) + 1, "mark", h))
    return [(k, t) for _, k, t in sorted(events)]


def released(events, merger: InputMerger) -> list[tuple[str, int]]:
    out = []
    for kind, t in events:
        got = merger.mark("link", t) if kind == "mark" else merger.push(kind, t, t)
        out += [(k, m) for k, m in got]
    return out + [(k, m) for k, m in merger.flush()]


def test_with_a_horizon_every_interleaving_gives_one_time_ordered_release():
    s = streams(1)
    orders = [released(arrivals(s, seed), InputMerger(AWAITED, idle_s=1.5)) for seed in range(6)]
    expected = sorted(((k, t) for k, ts in s.items() for t in ts), key=lambda e: (e[1], AWAITED.index(e[0])))
    assert all(o == expected for o in orders)


def test_without_a_horizon_a_delivery_is_released_whenever_it_arrives():
    s = streams(2)
    orders = []
    for seed in range(6):
        events = [e for e in arrivals(s, seed) if e[0] != "mark"]
        orders.append(released(events, InputMerger(("ahrs", "dvl"), idle_s=1.5)))
    link_positions = {tuple(i for i, (k, _) in enumerate(o) if k == "link") for o in orders}
    assert len(link_positions) > 1  # arrival-dependent: why coop uses the horizon for bit-exact runs
    for o in orders:  # the sensors themselves are still in time order
        sensor_times = [t for k, t in o if k != "link"]
        assert sensor_times == sorted(sensor_times)


def test_a_silent_horizon_is_waited_for_only_up_to_promise_idle():
    m = InputMerger(AWAITED, idle_s=0.5, promise_idle_s=2.0)
    assert m.mark("link", 100 * MS) == []
    out = []
    for t in itertools.count(50 * MS, 50 * MS):  # AHRS goes on, the link went quiet at 0.1 s
        out += m.push("ahrs", t, t)
        if t > 3000 * MS:
            break
    released_ahrs = [t for _, t in out]
    assert released_ahrs[0] == 50 * MS and released_ahrs[-1] >= 900 * MS  # held past idle_s, then released
    assert m.promises_broken == 1 and "link" not in m._promised


def lockstep_arrivals(s: dict[str, list[int]], seed: int, tick_ns: int = 100 * MS) -> list[tuple[str, int]]:
    """The bus under lock-step: the simulator's samples of each 0.1 s tick come in order; the link's
    deliveries and its horizon (statuses every 0.25 s: up to 0.35 s behind the tick) come at a random point
    of a tick at or after their time, the horizon after the deliveries it covers."""
    rng = np.random.default_rng(seed)
    events = []  # (arrival, order within the arrival, kind, t)
    for t in sorted(s["ahrs"] + s["dvl"]):
        events.append((t, 0, "ahrs" if t in s["ahrs"] else "dvl", t))
    for t in s["link"]:
        events.append((t + int(rng.integers(0, 2)) * tick_ns + int(rng.integers(0, tick_ns)), 1, "link", t))
    for h in range(0, 3000 * MS, tick_ns):
        covered = [a for a, _, k, t in events if k == "link" and t <= h]
        lag = int(rng.integers(50 * MS, 350 * MS))
        events.append((max([h + lag] + covered) + 1, 2, "mark", h))
    return [(k, t) for _, _, k, t in sorted(events)]


def test_delayed_link_applies_each_delivery_at_the_first_ahrs_sample_a_delay_later_and_never_waits_for_a_later_tick():
    """ordered_inputs = "delayed_link" (the estimate the autopilot steers by): bit-exact whatever the
    interleaving, and a sensor sample of a tick is released by what has arrived by then (the simulator steps
    to the next tick only once the autopilot has the pose this sample gives)."""
    from services.uuv_nav.merge import merger_for

    s = streams(3)
    delay = 1000 * MS
    orders = []
    for seed in range(8):
        merger = merger_for("delayed_link", "coop", delay * 1e-9)
        out = []
        for kind, t in lockstep_arrivals(s, seed):
            got = merger.mark("link", t) if kind == "mark" else merger.push(kind, t, t)
            out += got
            if kind == "ahrs" and t >= 1500 * MS:  # past the start: released as it comes in, no wait
                assert got and got[-1] == ("ahrs", t), (seed, t)
        orders.append(out + merger.flush())
    assert all(o == orders[0] for o in orders)
    order = orders[0]
    applied = [t for t in s["link"] if t + delay <= s["ahrs"][-1]]  # the others: at the end (flush)
    assert applied
    for t in applied:
        i = order.index(("link", t))
        following_ahrs = next(m for k, m in order[i + 1 :] if k == "ahrs")
        assert following_ahrs == min(a for a in s["ahrs"] if a >= t + delay)
        assert all(m < t + delay for k, m in order[:i] if k == "ahrs")


def test_delayed_link_for_a_method_without_fixes_is_arrival_order():
    from services.uuv_nav.merge import merger_for

    merger = merger_for("delayed_link", "ins", 1.0)
    assert merger.push("dvl", 200 * MS, "d") == [("dvl", "d")] and merger.push("ahrs", 100 * MS, "a") == [("ahrs", "a")]
