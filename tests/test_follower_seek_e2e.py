"""`coopnav up` with the USV launched beyond USBL range: it seeks the UUV from the UUV's acoustic
status packets (the UUV's own estimate, over the `typical` modem, which reaches 2 km, here with a
3 s modem latency) until it is in range and fixes come, then follows on the fixes, every status
used from its delivery time + status_age_s: a second run beside a CPU burner gives the same commands."""

from __future__ import annotations

import math
import subprocess
import sys

from coopnav.recording import iter_records
from tests.conftest import ROOT, free_port
from tests.test_determinism_e2e import BURN, commands

DURATION_S = 55
STATUS_AGE_S = 4.0  # usv_follower status_age_s
USBL_MAX_RANGE_M = 300.0  # usv_follower max_range_m and the simulated transceiver's
USV_START_NORTH_M = -305.0  # the UUV starts at the origin: beyond range, and it dives and heads away


def up(scenario, out) -> str:
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(scenario),
         "--duration", str(DURATION_S), "--out", str(out), "--port", str(free_port()), "--quiet", "--no-analyze",
         "--set", 'scenario.link_profile="typical"', "--set", f"sim.usv_start.north_m={USV_START_NORTH_M}",
         "--set", "acoustic_link.latency_s=3.0", "--set", 'acoustic_link.latency_distribution="constant"'],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    return str(out / "run.mcap")


def test_a_usv_launched_out_of_usbl_range_seeks_the_uuv_on_its_status_packets_then_follows(tmp_path):
    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    for node in ("uuv_nav-terrain", "uuv_nav-coop"):  # not needed here: a lighter run
        text = text.replace(f"[nodes.{node}]\n", f"[nodes.{node}]\nenabled = false\n")
    (tmp_path / "far.toml").write_text(text)
    mcap = up(tmp_path / "far.toml", tmp_path / "quiet")
    burner = subprocess.Popen([sys.executable, "-c", BURN])  # the second run shares the machine with it
    try:
        loaded = up(tmp_path / "far.toml", tmp_path / "loaded")
    finally:
        burner.kill()
        burner.wait()
    # the statuses a command sees are a function of the data: the same commands and status under load
    assert commands(mcap, "usv/cmd/thrusters") == commands(loaded, "usv/cmd/thrusters")
    assert [r.data for r in iter_records(mcap, {"usv/follower/status"})] == [
        r.data for r in iter_records(loaded, {"usv/follower/status"})
    ]

    status = [(m.header.stamp_ns / 1e9, m) for m in (r.decode() for r in iter_records(mcap, {"usv/follower/status"}))]
    states = [m.state for _, m in status]
    changes = [(t, m.state) for (t, m), prev in zip(status, [None, *states[:-1]], strict=True) if m.state != prev]
    assert [s for _, s in changes] == ["wait", "seek", "follow"], changes
    # the first uuv_status leaves at the first control step at or after 10 s, arrives 3.4-3.6 s later
    # and is used STATUS_AGE_S after its delivery: seeking shows in the next 1 s status snapshot (18 s;
    # by the packet's tx time it would be 15 s)
    rx = [(m.header.sample_ns / 1e9, m.header.stamp_ns / 1e9) for m in (r.decode() for r in iter_records(mcap, {"usv/link/rx"}))]
    tx_s, delivered_s = rx[0]
    assert 10.0 <= tx_s < 10.5 and 3.0 < delivered_s - tx_s < 4.0
    assert changes[1][0] == math.ceil(delivered_s + STATUS_AGE_S) == 18.0
    seek_start = status[states.index("seek")][1]
    # ages are taken at the fix horizon (18 s - fix_age_s = 16 s); the estimate is the 10 s step's
    # (it is handed to the modem with the next command, at tx_s)
    assert seek_start.fix_age_s == -1.0 and abs(seek_start.status_age_s - 6.0) < 0.01
    assert all(0.0 <= m.status_age_s < 10.0 + 8.0 for t, m in status if t >= 18.0)  # a packet per 10 s
    assert changes[2][0] < DURATION_S - 3  # in range with time to spare
    fixes = [r.decode() for r in iter_records(mcap, {"usv/usbl/fix"})]
    assert fixes and min(f.header.sample_ns for f in fixes) / 1e9 > changes[1][0]  # no fix before seeking
    assert fixes[0].slant_range_m <= USBL_MAX_RANGE_M
    last = status[-1][1]
    assert math.isfinite(last.slant_range_m) and last.slant_range_m <= USBL_MAX_RANGE_M and last.fix_age_s < 2.0

    counters = {}
    for rec in iter_records(mcap, {"sys/status/usv_follower"}):
        counters = dict(rec.decode().counters)
    assert counters.get("uuv_status_rx", 0) >= 3 and counters.get("uuv_status_malformed", 0) == 0, counters
    # by the rule: every status in before its use, no horizon given up
    assert counters.get("late_statuses", 0) == counters.get("link_waits_given_up", 0) == 0, counters
