"""`coopnav up` with one-way travel time ranging: the USV beacons its transducer every 2 s, the link
stamps each delivery's emission and first arrival, and the cooperative navigation (acoustic_aiding =
owtt) puts the ranges into its graph instead of the USBL fixes."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.conftest import ROOT, free_port

DURATION_S = 60
BEACON_PERIOD_S = 2.0


def test_beacons_become_ranges_in_the_cooperative_navigation(tmp_path):
    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    text = text.replace("[nodes.uuv_nav-terrain]\n", "[nodes.uuv_nav-terrain]\nenabled = false\n")  # lighter
    (tmp_path / "owtt.toml").write_text(text)
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(tmp_path / "owtt.toml"), "--duration",
         str(DURATION_S), "--out", str(tmp_path / "run"), "--port", str(free_port()), "--quiet", "--no-analyze",
         "--set", 'scenario.link_profile="typical"', "--set", f"usv_usbl.beacon_period_s={BEACON_PERIOD_S}",
         "--set", 'uuv_nav-coop.acoustic_aiding="owtt"'],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    mcap = str(tmp_path / "run" / "run.mcap")

    truth = {}
    for rec in iter_records(mcap, {"sim/truth/uuv", "sim/truth/usv"}):
        s = truth_samples(rec.decode())
        truth.setdefault(s.vehicle, []).append(s)
    t_ns = {v: np.concatenate([s.t_ns for s in ss]) for v, ss in truth.items()}
    pos = {v: np.concatenate([s.position for s in ss]) for v, ss in truth.items()}

    def at(vehicle, t):
        return pos[vehicle][np.searchsorted(t_ns[vehicle], t)]

    beacons = [m for m in (rec.decode() for rec in iter_records(mcap, {"uuv/link/rx"})) if m.kind == "usv_beacon"]
    assert len(beacons) >= 0.8 * DURATION_S / BEACON_PERIOD_S
    for b in beacons:  # the one-way travel time is the physical range (transducers within 1.5 m of the origins)
        assert 0 < b.emitted_ns < b.arrival_ns and b.emitted_ns >= b.tx_ns
        measured = 1500.0 * (b.arrival_ns - b.emitted_ns) / 1e9
        assert abs(measured - np.linalg.norm(at("uuv", b.arrival_ns) - at("usv", b.emitted_ns))) < 2.5

    counters = {}
    for rec in iter_records(mcap, {"sys/status/uuv_nav-coop"}):
        counters = dict(rec.decode().counters)
    assert counters.get("owtt:used", 0) >= 0.8 * len(beacons), counters
    assert counters.get("usbl_fix_ignored", 0) > 0 and counters.get("owtt_untimed", 0) == 0
    last = None
    for rec in iter_records(mcap, {"uuv/nav/coop/keyframes"}):
        last = rec.decode()
    assert last is not None and last.owtt_ranges == counters["owtt:used"] and last.usbl_factors == 0
    events = [rec.decode() for rec in iter_records(mcap, {"uuv/nav/coop/range_factors"})]
    assert sum(e.status == "used" for e in events) == counters["owtt:used"]
