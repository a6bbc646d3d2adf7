"""USV follower stepper: status snapshots and the fix-margin counter are functions of data times."""

from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.stepper import FollowerStepper
from tests.test_determinism_commanders import MS, usv_events


def run(events):
    stepper = FollowerStepper(FollowerCore(FollowerConfig()))
    out = []
    for kind, t, p in events:
        if kind == "ahrs":
            out += stepper.on_ahrs(t, *p)
        elif kind == "gnss":
            out += stepper.on_gnss(t, *p)
        else:
            stepper.on_fix(t, p)
    return out, stepper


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
