"""Where a USV can keep station for a survey (coopnav/usv_station.py, `coopnav mission plan --station`)."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from coopnav.usv_station import _circle_three, _circle_two, enclosing_circle, survey_station


def brute_force_circle(points):
    """The smallest of the circles on every pair and triple that hold every point."""
    candidates = [_circle_two(a, b) for a, b in itertools.combinations(points, 2)]
    candidates += [c for t in itertools.combinations(points, 3) if (c := _circle_three(*t))]
    holding = [c for c in candidates if all(math.dist(c[:2], p) <= c[2] + 1e-7 for p in points)]
    return min(holding, key=lambda c: c[2])


def test_the_circle_around_a_survey_box_is_its_half_diagonal():
    corners = [(50.0, 50.0), (470.0, 50.0), (470.0, 260.0), (50.0, 260.0), (260.0, 50.0)]
    n, e, r = enclosing_circle(corners)
    assert (n, e) == pytest.approx((260.0, 155.0)) and r == pytest.approx(math.hypot(210.0, 105.0))


@pytest.mark.parametrize("seed", range(6))
def test_the_enclosing_circle_is_the_smallest_that_holds_every_point(seed):
    points = [tuple(p) for p in np.random.default_rng(seed).uniform(-100, 100, (12, 2))]
    n, e, r = enclosing_circle(points)
    assert all(math.dist((n, e), p) <= r + 1e-7 for p in points)
    assert r == pytest.approx(brute_force_circle(points)[2], rel=1e-9)
    assert enclosing_circle([(3.0, 4.0)]) == (3.0, 4.0, 0.0)


def test_the_slant_range_takes_the_uuvs_depth_along_the_track():
    """A UUV 100 m down on one leg 0..400 m north: the station at 200 m, the slant sqrt(200^2 + 100^2) at the ends;
    the depth is sampled along the leg, not only at its ends."""
    st = survey_station([(0.0, 0.0), (400.0, 0.0)], lambda n, e: 100.0, max_range_m=300.0)
    assert (st.north_m, st.east_m, st.radius_m) == pytest.approx((200.0, 0.0, 200.0))
    assert st.max_slant_m == pytest.approx(math.hypot(200.0, 100.0)) and st.reaches
    assert st.station_range_m == 210.0  # 200 m + the 10 m margin
    trench = survey_station([(0.0, 0.0), (400.0, 0.0)], lambda n, e: 270.0 if 340 < n < 360 else 50.0, 300.0)
    assert trench.deepest_m == 270.0 and trench.max_slant_m == pytest.approx(math.hypot(155.0, 270.0))
    assert not trench.reaches  # 311 m at 355 m north (a sample every 5 m), the ends only 206 m


def test_mission_plan_prints_the_paper_surveys_station_and_energy(tmp_path):
    r = subprocess.run([sys.executable, "-m", "coopnav.cli", "mission", "plan", "--scenario", "paper-high", "--out",
                        str(tmp_path / "m.waypoints"), "--station", "--energy"], capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    line = next(x for x in r.stdout.splitlines() if x.startswith("USV station"))
    m = re.search(r"station_m=\[([\d.]+),([\d.]+)\]' --set usv_follower.station_range_m=(\d+)", line)
    north, east, station_range = float(m[1]), float(m[2]), float(m[3])
    # The six lines span north 50..470 and east ~50..258 (the last line a swath inside the area's edge).
    assert north == pytest.approx(260.0, abs=0.1) and 150.0 < east < 156.0
    assert 230.0 < station_range - 10.0 <= 240.0 and station_range < 300.0
    slant = float(re.search(r"slant range at most (\d+) m", line)[1])
    assert math.hypot(station_range - 10.0, 40.0) < slant < 300.0  # the UUV is at least 40 m down
    # The UUV's energy by the simulator's model: the paper-high run measured 98 Wh (turns and control add).
    energy = next(x for x in r.stdout.splitlines() if x.startswith("UUV energy"))
    wh, pct = re.search(r"~(\d+) Wh of its 1400 Wh battery \(([\d.]+) %\)", energy).groups()
    assert 80 <= int(wh) <= 98 and float(pct) == pytest.approx(100 * int(wh) / 1400, abs=0.1)
