"""`coopnav up` with one-way travel time ranging: the USV beacons its transducer every 2 s, the link
stamps each delivery's emission and first arrival, and the cooperative navigation (acoustic_aiding =
owtt) puts the ranges into its graph instead of the USBL fixes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from coopnav.recording import iter_records
from coopnav.truth import truth_samples
from tests.conftest import ROOT, free_port

DURATION_S = 60
BEACON_PERIOD_S = 2.0


def run_up(tmp_path, *settings: str, analyze: bool = False, duration_s: float = DURATION_S) -> None:
    """`coopnav up` on paper-high without the terrain navigation (lighter), the typical link, beacons every 2 s
    and the cooperative navigation on ranges; `settings` are more --set KEY=VALUE."""
    text = (ROOT / "deploy" / "scenarios" / "paper-high.toml").read_text()
    text = text.replace("[nodes.uuv_nav-terrain]\n", "[nodes.uuv_nav-terrain]\nenabled = false\n")
    (tmp_path / "owtt.toml").write_text(text)
    sets = ['scenario.link_profile="typical"', f"usv_usbl.beacon_period_s={BEACON_PERIOD_S}",
            'uuv_nav-coop.acoustic_aiding="owtt"', *settings]  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "coopnav.cli", "up", "--scenario", str(tmp_path / "owtt.toml"), "--duration",
         str(duration_s), "--out", str(tmp_path / "run"), "--port", str(free_port()), "--quiet",
         *([] if analyze else ["--no-analyze"]), *(a for kv in sets for a in ("--set", kv))],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]


def test_beacons_become_ranges_in_the_cooperative_navigation(tmp_path):
    run_up(tmp_path)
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


def test_a_drifting_clock_is_estimated_from_the_ranges_and_reported(tmp_path):
    """The modems' clocks 1 ms apart and drifting 20 ppm (1.5 m + 3 cm/s of range): the cooperative navigation
    estimates the bias and its rate (owtt_clock_drift), and the analysis compares it with the link's clocks."""
    run_up(tmp_path, "acoustic_link.clock_offset_s=0.001", "acoustic_link.clock_drift_ppm=20",
           "uuv_nav-coop.graph.owtt_range_bias=true", "uuv_nav-coop.graph.owtt_clock_drift=true",
           "uuv_nav-coop.graph.owtt_bias_rate_prior_std_mps=0.05", "usv_follower.lateral_offset_m=60",
           analyze=True)  # fmt: skip
    events = [rec.decode() for rec in iter_records(str(tmp_path / "run" / "run.mcap"), {"uuv/nav/coop/range_factors"})]
    used = [e for e in events if e.status == "used"]
    assert len(used) >= 0.8 * DURATION_S / BEACON_PERIOD_S
    assert all(np.isfinite(e.bias_m) and e.bias_std_m > 0 for e in used)
    coop = json.loads((tmp_path / "run" / "report.json").read_text())["methods"]["coop"]
    last_s = max(e.arrival_ns for e in used) * 1e-9
    assert abs(coop["owtt_bias_true_final_m"] - 1500.0 * (1e-3 + 20e-6 * last_s)) < 1e-6
    assert abs(coop["owtt_bias_final_m"] - coop["owtt_bias_true_final_m"]) < 3 * coop["owtt_bias_final_std_m"]
    assert coop["owtt_bias_rmse_m"] < 0.5 and coop["owtt_bias_within_2sigma"] >= 0.8, coop
    assert (tmp_path / "run" / "owtt_bias_coop.png").stat().st_size > 10_000
    # against the true transducer distances every range is c x the clocks' offset (1.5 m + 3 cm/s) long
    assert 1.5 < coop["owtt_residual_used_mean_m"] < 1.5 + 0.03 * last_s and coop["owtt_residual_used_std_m"] < 1.0
    assert (tmp_path / "run" / "owtt_residuals_coop.png").stat().st_size > 10_000
    md = (tmp_path / "run" / "report.md").read_text()
    assert f"range bias at the end {coop['owtt_bias_final_m']:.3f} m" in md and "![owtt_bias_coop.png]" in md
