"""The INS filter's error-state layout (services/uuv_nav/ekf.py): where each part of the state sits."""

from __future__ import annotations

import numpy as np

P, TH, V, W, B, D, PC, THC = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), 12, 13, slice(14, 17), slice(17, 20))
C = slice(20, 22)  # the current (north, east), with ekf.water_track
N = 20  # the error state without the current
NC = 14  # states with dynamics; the clone (14:20) is constant between keyframes (the current: a random walk)
I_NC = np.eye(NC)
