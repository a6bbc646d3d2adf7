"""The commanders' output is a function of the data streams, not of how they interleave on the bus."""

import math
import random

import pytest

from coopnav import uuv_status
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.stepper import FollowerStepper
from services.usv_follower.tracker import Fix
from services.uuv_autopilot.control import NavState
from services.uuv_autopilot.stepper import ControlStepper
from tests.test_autopilot_world import started_core

MS = 1_000_000


def ahrs_times(seconds: float, hz: float) -> list[int]:
    """Sample times as the simulator makes them: first 20 ms step at or after each due time."""
    step = 20 * MS
    return [-(-int(round(k * 1e9 / hz)) // step) * step for k in range(int(seconds * hz))]


def uuv_streams(seconds=20.0, altitude_offset=0.0):
    """(kind, t_ns, payload) events of a UUV heading north at 20 m depth over an undulating seafloor."""
    poses = [("pose", t, NavState(t / 1e9, t / 1e9, 0.5, 20.0, 0.01, 0.02, 0.05, 1.0, 0.0, 0.0, 0.0))
             for t in ahrs_times(seconds, 20)]  # fmt: skip
    dvl = [("dvl", t, (True, 20.5 + 1.5 * math.sin(t / 1.3e9) + altitude_offset)) for t in ahrs_times(seconds, 5)]
    return poses, dvl


def interleave(a: list, b: list, rng: random.Random | None, b_lag_ns: int = 0) -> list:
    """Merge two in-order streams: by time (b delayed by b_lag_ns), or randomly when rng is given."""
    if rng is None:
        return sorted(a + b, key=lambda e: e[1] + (b_lag_ns if e in b else 0))
    out, i, j = [], 0, 0
    while i < len(a) or j < len(b):
        if j >= len(b) or (i < len(a) and rng.random() < 0.5):
            out.append(a[i])
            i += 1
        else:
            out.append(b[j])
            j += 1
    return out


def autopilot_commands(events) -> list:
    core, _ = started_core()  # altitude mission: the vertical setpoint uses the DVL altitude
    stepper = ControlStepper(core)
    out = []
    for kind, t, payload in events:
        out += stepper.on_pose(t, payload) if kind == "pose" else stepper.on_dvl(t, *payload)
    return [(c.sample_ns, c.next_sample_ns, c.setpoints) for c in out]


def test_autopilot_commands_do_not_depend_on_dvl_interleaving():
    poses, dvl = uuv_streams()
    reference = autopilot_commands(interleave(poses, dvl, None))  # DVL before the pose at equal times
    assert len(reference) >= 195 and all(c[0] % (100 * MS) == 0 for c in reference)  # 10 Hz grid
    assert all(c[1] == c[0] + 100 * MS for c in reference)  # each promises the next grid point
    assert autopilot_commands(interleave(poses, dvl, None, b_lag_ns=700 * MS)) == reference  # DVL 0.7 s late
    for seed in range(3):
        assert autopilot_commands(interleave(poses, dvl, random.Random(seed))) == reference
    _, other_dvl = uuv_streams(altitude_offset=3.0)
    assert autopilot_commands(interleave(poses, other_dvl, None)) != reference  # the DVL does matter


def test_the_acoustic_status_comes_from_the_control_step_at_each_multiple_of_its_period():
    """The uuv_status packet describes the pose of the first control step at or after each 10 s, with
    the DVL altitude the stepper released for that step, however the DVL interleaves."""
    poses, dvl = uuv_streams(seconds=25.0)

    def statuses(events):
        core, _ = started_core()
        stepper = ControlStepper(core)
        out = []
        for kind, t, payload in events:
            out += stepper.on_pose(t, payload) if kind == "pose" else stepper.on_dvl(t, *payload)
        return [(c.sample_ns, c.next_sample_ns, uuv_status.unpack(c.status)) for c in out if c.status]

    reference = statuses(interleave(poses, dvl, None))
    assert [t for t, _, _ in reference] == [10_000 * MS, 20_000 * MS]
    for t, next_t, s in reference:
        assert next_t == t + 100 * MS and s.time_ms == t // MS
        assert s.north_m == pytest.approx(t / 1e9, abs=0.01) and s.depth_m == pytest.approx(20.0)
        assert s.altitude_m is not None and s.flags & uuv_status.FLAG_BOTTOM_LOCK
    assert statuses(interleave(poses, dvl, None, b_lag_ns=700 * MS)) == reference
    for seed in range(3):
        assert statuses(interleave(poses, dvl, random.Random(seed))) == reference
    _, other_dvl = uuv_streams(seconds=25.0, altitude_offset=3.0)
    other = statuses(interleave(poses, other_dvl, None))
    assert [s.altitude_m - 3.0 for _, _, s in other] == pytest.approx([s.altitude_m for _, _, s in reference], abs=0.02)


def test_applying_dvl_on_arrival_would_depend_on_interleaving():
    """What the stepper prevents: the old shell used whatever DVL had arrived before each control tick."""
    poses, dvl = uuv_streams()

    def on_arrival(events):
        core, _ = started_core()
        out = []
        for kind, t, payload in events:
            if kind == "dvl":
                core.on_dvl(*payload)
            else:
                core.on_nav(payload)
                if t % (100 * MS) == 0:
                    out.append(core.control(t / 1e9)[0])
        return out

    assert on_arrival(interleave(poses, dvl, None)) != on_arrival(interleave(poses, dvl, None, b_lag_ns=700 * MS))


def usv_events(seconds=60.0, fix_delays_ns=None):
    """USV AHRS (10 Hz), GNSS (5 Hz) and USBL fixes (1 Hz, each arriving after its own delay)."""
    rng = random.Random(4)
    ahrs = [("ahrs", t, (0.3 + 0.01 * math.sin(t / 3e9), 0.0, 0.0, 0.0)) for t in ahrs_times(seconds, 10)]
    gnss = [("gnss", t, (0.4 * t / 1e9 + rng.gauss(0, 0.05), 0.1 * t / 1e9, True)) for t in ahrs_times(seconds, 5)]
    jitter = random.Random(1)  # each sample delivered 0-90 ms after its time: AHRS and GNSS reorder
    events = sorted(ahrs + gnss, key=lambda e: e[1] + jitter.randint(0, 90) * MS)
    for k in range(1, int(seconds)):
        ping = k * 1000 * MS
        fix = Fix(ping / 1e9, 20 + 0.9 * k, 3.0 + 0.2 * k, 30.0, 40.0)
        arrival = ping + (fix_delays_ns[k] if fix_delays_ns else 300 * MS)
        pos = next((i for i, e in enumerate(events) if e[0] != "fix" and e[1] >= arrival), len(events))
        events.insert(pos, ("fix", ping, fix))
    return events


def feed_follower(events, await_link: bool = False) -> tuple[list, FollowerStepper]:
    """Every Command a fresh follower stepper emits for (kind, t, payload) events in this order
    (kinds: ahrs, gnss, ping, fix, status (a uuv_status delivery), horizon (the link's))."""
    stepper = FollowerStepper(FollowerCore(FollowerConfig()))
    stepper.await_link = await_link
    out = []
    for kind, t, p in events:
        if kind == "ahrs":
            out += stepper.on_ahrs(t, *p)
        elif kind == "gnss":
            out += stepper.on_gnss(t, *p)
        elif kind == "ping":
            out += stepper.on_ping(t, p)
        elif kind == "status":
            out += stepper.on_status(t, p)
        elif kind == "horizon":
            out += stepper.on_link_horizon(t)
        else:
            out += stepper.on_fix(t, p)
    return out, stepper


def follower_commands(events) -> tuple[list, FollowerStepper]:
    out, stepper = feed_follower(events)
    return [(c.sample_ns, c.next_sample_ns, c.setpoints) for c in out], stepper


def test_follower_commands_do_not_depend_on_fix_latency_or_sensor_interleaving():
    reference, stepper = follower_commands(usv_events())
    assert len(reference) >= 590 and stepper.core.state == "follow" and stepper.late_fixes == 0
    assert any(abs(c[2][0]) > 0.05 for c in reference)  # it actually drives
    rng = random.Random(9)
    delays = [rng.randint(50, 1500) * MS for _ in range(70)]  # anywhere within the 2 s fix age
    jittered, stepper = follower_commands(usv_events(fix_delays_ns=delays))
    assert jittered == reference and stepper.late_fixes == 0
    too_late, stepper = follower_commands(usv_events(fix_delays_ns=[2500 * MS] * 70))
    assert stepper.late_fixes > 0 and too_late != reference  # beyond fix_age_s: counted, and it shows


def test_follower_knows_a_fix_stamped_after_its_ping_by_the_ping_id():
    """usv_usbl compensating at the reply's reception stamps each fix at the reply's departure, 60 ms after
    its ping: the follower matches fixes to the pings it waits for by ping id, so nothing waits or is
    given up; matched by time (no ids) every ping would wait 3 s of data time and be given up."""

    def events(with_ids: bool):
        out = []
        for kind, t, p in usv_events():
            if kind == "fix":
                k = round(t / (1000 * MS))
                stamped = t + 60 * MS
                out.append(("ping", t, (True, k if with_ids else None)))
                out.append(("fix", stamped, (Fix(stamped / 1e9, p.north, p.east, p.depth, p.slant_range_m),
                                                    k if with_ids else None)))
            else:
                out.append((kind, t, p))
        return out

    def feed(evs):
        stepper = FollowerStepper(FollowerCore(FollowerConfig()))
        n = 0
        for kind, t, p in evs:
            if kind == "ahrs":
                n += len(stepper.on_ahrs(t, *p))
            elif kind == "gnss":
                n += len(stepper.on_gnss(t, *p))
            elif kind == "ping":
                n += len(stepper.on_ping(t, *p))
            else:
                n += len(stepper.on_fix(t, *p))
        return n, stepper

    commands, stepper = feed(events(with_ids=True))
    assert commands >= 590 and stepper.fixes_given_up == 0 and stepper.late_fixes == 0
    assert stepper.core.state == "follow"
    _, by_time = feed(events(with_ids=False))
    assert by_time.fixes_given_up > 50  # the old matching: no fix ever has its ping's time
