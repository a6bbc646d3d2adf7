"""Whole-system determinism: two `coopnav up` runs of one scenario and seed fly the same UUV and USV.

The second run shares the machine with a CPU-burning process, so the processes' relative
timing differs; the actuation rule (services/sim/actuation.py) and the event-driven
commanders must make the truth and sensor streams bit-identical anyway. On the USV side
that includes the USBL fixes (usv_usbl resolves a ping by data times and stamps the fix
with its data-time ready time) and the follower's commands and status, which use a fix
only from fix_age_s after its ping. On the UUV side it includes the link deliveries and the
cooperative estimate: coop merges the fixes with its sensor streams by delivery time up to the
link's published horizon (ordered_inputs = "all"), and the autopilot's acoustic status packets
(made in its control steps, services/uuv_autopilot/stepper.py) and their deliveries to the USV. With the `typical` link profile (propagation
delay, latency, loss) the deliveries depend on the range at each transmission's start, so the
link runs only as far as the truth is in (services/acoustic_link/horizon.py TruthHorizon).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.conftest import ROOT, free_port

DURATION_S = 45  # the mission starts at ~3 s: a dive and ~40 m of the first transit leg
UUV_KEYS = ("sim/truth/uuv", "uuv/sensors/dvl", "uuv/nav/ins/pose", "uuv/link/rx", "uuv/nav/coop/pose", "uuv/link/tx")
NAV_POSES = ("uuv/nav/ins/pose", "uuv/nav/coop/pose")
USV_KEYS = ("sim/truth/usv", "usv/sensors/usbl", "usv/usbl/fix", "usv/link/tx", "usv/follower/status", "usv/link/rx")
LINK_KEYS = ("link/transmissions",)  # every packet's fate, range, delays (stamp: when the model got there)
KEYS = UUV_KEYS + USV_KEYS + LINK_KEYS
STAMP_FREE = NAV_POSES + LINK_KEYS
BURN = "import time\nend = time.time() + 120\nwhile time.time() < end:\n    pass\n"


def up(out, port, link_profile: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", "paper-high", "--duration", str(DURATION_S),
         "--quiet", "--no-analyze", "--port", str(port), "--out", str(out),
         "--set", f'scenario.link_profile="{link_profile}"'],
        capture_output=True, text=True, timeout=150, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]


def streams(mcap) -> dict[str, list[bytes]]:
    """Decoded messages per key; the stamp (publish time) of NavPose and of the link's records is
    the node clock: dropped."""
    out: dict[str, list[bytes]] = {k: [] for k in KEYS}
    for r in iter_records(str(mcap), set(KEYS)):
        m = r.decode()
        if r.key in STAMP_FREE:
            m.header.stamp_ns = 0
        out[r.key].append(m.SerializeToString(deterministic=True))
    return out


def commands(mcap, key) -> list[tuple]:
    return [(m.header.sample_ns, m.next_sample_ns, tuple(m.setpoints))
            for m in (r.decode() for r in iter_records(str(mcap), {key}))]  # fmt: skip


def counters(mcap, node) -> dict[str, int]:
    last = None
    for r in iter_records(str(mcap), {f"sys/status/{node}"}):
        last = r.decode()
    return dict(last.counters)


@pytest.mark.parametrize("link_profile", ["ideal", "typical"])
def test_two_runs_are_bit_identical_even_under_cpu_load(tmp_path, link_profile):
    up(tmp_path / "quiet", free_port(), link_profile)
    burner = subprocess.Popen([sys.executable, "-c", BURN])
    try:
        up(tmp_path / "loaded", free_port(), link_profile)
    finally:
        burner.kill()
        burner.wait()
    a, b = tmp_path / "quiet" / "run.mcap", tmp_path / "loaded" / "run.mcap"
    sa, sb = streams(a), streams(b)
    assert len(sa["sim/truth/uuv"]) == 10 * DURATION_S and len(sa["uuv/sensors/dvl"]) == 5 * DURATION_S
    assert len(sa["sim/truth/usv"]) == 10 * DURATION_S and len(sa["usv/usbl/fix"]) >= DURATION_S - 3
    delivered = 1.0 if link_profile == "ideal" else 0.7  # typical loses ~10 % of the fixes
    assert len(sa["uuv/link/rx"]) >= delivered * (DURATION_S - 8)
    assert len(sa["uuv/link/tx"]) >= DURATION_S // 10  # the autopilot's uuv_status, every 10 s of control steps
    assert len(sa["uuv/nav/coop/pose"]) >= 4 * DURATION_S and len(sa["uuv/nav/ins/pose"]) >= 9 * DURATION_S  # 5 / 10 Hz
    # Deterministic by the rule, not by luck: nothing late, no wall-clock fallback (checked first, so a
    # failure says which rule broke before which stream differs).
    for mcap in (a, b):
        c = counters(mcap, "sim")
        assert not any(k.startswith(("cmd_late", "command_wait_timeout", "commander_gone")) for k in c), (mcap, c)
        usbl, follower = counters(mcap, "usv_usbl"), counters(mcap, "usv_follower")
        assert usbl.get("pose_timeout", 0) == usbl.get("no_pose", 0) == 0, (mcap, usbl)
        assert follower.get("late_fixes", 0) == follower.get("fixes_given_up", 0) == 0, (mcap, follower)
    for key in ("uuv/cmd/thrusters", "usv/cmd/thrusters"):
        assert commands(a, key) == commands(b, key), key
    for key in KEYS:
        assert sa[key] == sb[key], key
    # ... and the autopilot was really flying the mission
    truth = np.vstack([truth_samples(r.decode()).position for r in iter_records(str(a), {"sim/truth/uuv"})])
    p0, p1 = truth[0], truth[-1]
    assert len(truth) == 50 * DURATION_S  # every physics step
    assert np.hypot(*(p1 - p0)[:2]) > 20.0 and p1[2] > 3.0
    # ... and the USV was following it on its USBL fixes
    usv = np.vstack([truth_samples(r.decode()).position for r in iter_records(str(a), {"sim/truth/usv"})])
    assert np.hypot(*(usv[-1] - usv[0])[:2]) > 15.0
    status = [r.decode() for r in iter_records(str(a), {"usv/follower/status"})]
    assert status[-1].state == "follow" and status[-1].horizontal_range_m < 30.0
