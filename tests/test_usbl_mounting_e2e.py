"""`coopnav up` with the simulator's USBL head turned 0.5 deg about each axis: the USV sends each fix with its
line of sight and the transceiver's attitude (42 B), the cooperative navigation estimates the mounting error,
and the analysis sets the estimate beside the simulated error."""

from __future__ import annotations

import json
import math

import numpy as np

from coopnav.acoustic import usbl_fix
from tests.conftest import coop_usbl_run

HALF_DEGREE = math.radians(0.5)


def test_the_usbl_mounting_error_is_estimated_and_reported(tmp_path):
    sets = ['scenario.link_profile="typical"', f"sim.sensors.usbl_misalignment_rpy_rad={[HALF_DEGREE] * 3}",
            "usv_usbl.send_transceiver_attitude=true", "uuv_nav-coop.graph.usbl_mounting_error=true"]  # fmt: skip
    run, fixes, events = coop_usbl_run(tmp_path, sets, 120)
    assert len(fixes) > 60 and all(len(f.payload) == usbl_fix.SIZE_ATTITUDE for f in fixes)
    used = [e for e in events if e.status == "used"]
    assert len(used) >= 0.9 * len(fixes) and all(e.mounting_error_std.x > 0 for e in used)
    report = json.loads((run / "report.json").read_text())
    truth = report["usbl"]["mounting_error_deg"]
    assert np.allclose(truth, 0.5, atol=1e-9)
    coop = report["methods"]["coop"]
    est, std = np.array(coop["usbl_mounting_final_deg"]), np.array(coop["usbl_mounting_final_std_deg"])
    # From the 1.15 deg prior to a tenth of a degree or two in two minutes, each axis within 3 sigma of the truth.
    assert np.all(std < 0.25) and np.all(np.abs(est - truth) < 3 * std + 0.02), (est, std)
    assert coop["usbl_mounting_error_deg"] == max(abs(a - b) for a, b in zip(est, truth, strict=True))  # a sweep column
    # As they are, the fixes are decimetres off where their covariances claim 0.065 m (NEES ~30 over this start).
    assert report["usbl"]["fix_nees_mean"] > 10 and coop["ate_rmse_m"] < 0.15
    assert (run / "usbl_mounting_coop.png").stat().st_size > 10_000
    md = (run / "report.md").read_text()
    assert "## USBL transceiver mounting" in md and f"(from {coop['usbl_mounting_fixes']} fixes)" in md
