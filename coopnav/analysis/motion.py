"""How the USV moved on the sea: its roll, pitch and heave from the recorded ground truth.

In a calm sea (the paper's) the hull stays level at its draft; in waves (sim.waves) it heaves, rolls
and pitches, and every USBL fix rides on that motion through the attitude and position it is turned
into the map with. Figures over the run after SETTLE_S (the hull settling from its start) at the truth's
own rate; heave is the vertical position about its mean.
"""

from __future__ import annotations

import numpy as np

from coopnav.analysis.metrics import Trajectory

SETTLE_S = 10.0


def usv_motion(usv: Trajectory) -> dict:
    """report.json's usv_motion: usv_roll_std_deg, usv_pitch_std_deg, usv_heave_std_m and the largest roll
    and pitch (deg); {} with fewer than two samples after settling."""
    if len(usv) < 2:
        return {}
    keep = usv.t >= usv.t[0] + SETTLE_S
    if np.count_nonzero(keep) < 2:
        return {}
    w, x, y, z = usv.q[keep].T  # (w, x, y, z), body -> map
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    down = usv.p[keep, 2]
    return {
        "usv_roll_std_deg": float(np.std(roll)),
        "usv_pitch_std_deg": float(np.std(pitch)),
        "usv_heave_std_m": float(np.std(down)),
        "usv_roll_max_deg": float(np.max(np.abs(roll))),
        "usv_pitch_max_deg": float(np.max(np.abs(pitch))),
        "samples": int(np.count_nonzero(keep)),
        "settle_s": SETTLE_S,
    }
