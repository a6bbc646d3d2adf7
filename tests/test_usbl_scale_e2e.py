"""`coopnav up` with the simulator's USBL pinging through a thermocline at a wrong sound speed: the USV sends
each fix with its line of sight (36 B over the typical link), the cooperative navigation estimates the range
scale, and the analysis sets the estimate beside the scale of the raw ranges against the truth."""

from __future__ import annotations

import json

import numpy as np

from coopnav.acoustic import usbl_fix
from tests.conftest import coop_usbl_run

CAST = "[[0, 1525], [20, 1522], [60, 1495], [150, 1488]]"


def test_the_usbl_range_scale_is_estimated_and_reported(tmp_path):
    sets = ['scenario.link_profile="typical"', f"sim.sensors.usbl_sound_speed_profile={CAST}",
            "sim.sensors.usbl_assumed_sound_speed_mps=1500", "usv_usbl.send_line_of_sight=true",
            "uuv_nav-coop.graph.usbl_range_scale=true"]  # fmt: skip
    run, fixes, events = coop_usbl_run(tmp_path, sets, 90)
    assert len(fixes) > 40 and all(len(f.payload) == usbl_fix.SIZE_LOS for f in fixes)
    used = [e for e in events if e.status == "used"]
    assert len(used) >= 0.9 * len(fixes) and all(np.isfinite(e.range_scale) and e.range_scale_std > 0 for e in used)
    report = json.loads((run / "report.json").read_text())
    coop, truth = report["methods"]["coop"], report["usbl"]["range_scale"]
    assert 0.98 < truth < 0.995  # 1500 m/s in water of 1510-1525 m/s over the dive's paths
    # The estimate at the last fix is within 3 sigma (and 0.2 %) of the pings' least-squares scale.
    err = abs(coop["usbl_range_scale_final"] - truth)
    assert err < 3 * coop["usbl_range_scale_final_std"] + 5e-4 and err < 2e-3, (coop, truth)
    assert (run / "usbl_range_scale_coop.png").stat().st_size > 10_000
    md = (run / "report.md").read_text()
    assert f"(from {coop['usbl_range_scale_fixes']} fixes): {coop['usbl_range_scale_final']:.5f}" in md
