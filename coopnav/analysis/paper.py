"""The paper's Table 5 (see shared docs/paper.md): mean PE (%) and ATE (m) per method.

The low-cost columns were swapped in the extraction; the values here are the
magnitude-consistent reading (ATE 8.08 / 4.34 / 0.74 m, mean PE 0.668 / 0.422 / 0.156 %).
The paper's ATE is its Eq. 5, whose extracted form has no 1/N; we compare it with our RMSE.
"""

from __future__ import annotations

METHOD_LABELS = {"ins": "INS", "terrain": "Submap matching", "coop": "Cooperative navigation"}

TABLE5 = {
    "high-cost": {
        "ins": {"mean_pe_pct": 0.239, "ate_m": 2.07},
        "terrain": {"mean_pe_pct": 0.229, "ate_m": 1.99},
        "coop": {"mean_pe_pct": 0.079, "ate_m": 0.42},
    },
    "low-cost": {
        "ins": {"mean_pe_pct": 0.668, "ate_m": 8.08},
        "terrain": {"mean_pe_pct": 0.422, "ate_m": 4.34},
        "coop": {"mean_pe_pct": 0.156, "ate_m": 0.74},
    },
}
PAPER_DISTANCE_M = 2800.0  # ~2.8 km survey
PAPER_KEYFRAMES = 57  # besides the origin (high-cost run)


def paper_row(grade: str, method: str) -> dict | None:
    return TABLE5.get(grade, {}).get(method)
