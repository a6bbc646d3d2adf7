"""coverage.png: where the survey's usable swath reached the seafloor, against the plan."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from coopnav.analysis.figure_save import save  # noqa: E402

# cell classes: outside the plan and unsounded, a hole in the plan, sounded from one leg, from two or more
CLASSES = (("outside the plan", "white"), ("hole (planned, unsounded)", "tab:red"),
           ("one line", "lightsteelblue"), ("two or more lines", "tab:blue"))


def coverage_classes(arrays: dict) -> np.ndarray:
    planned, soundings, legs = arrays["planned"] > 0, arrays["soundings"] > 0, arrays["lines_seen"]
    out = np.zeros(planned.shape, dtype=np.int8)
    out[planned & ~soundings] = 1
    out[soundings & (legs == 1)] = 2
    out[soundings & (legs >= 2)] = 3
    return out


def coverage_map(run, figures: dict, arrays: dict, path: Path, dpi: int = 110) -> None:
    grid = arrays["grid"]
    extent = (grid.origin[1], grid.origin[1] + grid.shape[1] * grid.cell_m,
              grid.origin[0], grid.origin[0] + grid.shape[0] * grid.cell_m)
    fig, ax = plt.subplots(figsize=(6.4, 7.0))
    cmap = ListedColormap([c for _, c in CLASSES])
    ax.imshow(coverage_classes(arrays), origin="lower", extent=extent, cmap=cmap, vmin=-0.5, vmax=3.5,
              interpolation="nearest")
    ax.contour(arrays["planned"] > 0, levels=[0.5], origin="lower", extent=extent, colors="0.3", linewidths=0.6)
    for k, seg in enumerate(arrays["lines"]):
        ax.plot(seg[:, 1], seg[:, 0], color="0.2", lw=0.8, ls="--", label=None if k else "planned survey lines")
    if len(run.truth):
        ax.plot(run.truth.p[:, 1], run.truth.p[:, 0], color="k", lw=0.8, label="UUV ground truth")
    handles = [Patch(color=c, label=n) for n, c in CLASSES[1:]]
    ax.legend(handles=[*handles, *ax.get_legend_handles_labels()[0]], loc="upper right", fontsize=7)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(f"{run.scenario_name or 'run'}: multibeam coverage {figures['coverage_pct']:.2f} %,\n"
                 f"overlap {figures['overlap_pct']:.1f} % (plan {figures['planned_overlap_pct']:.1f} %), "
                 f"unsounded {figures['hole_area_m2']:.0f} m² ({figures['holes']} holes)", fontsize=9)
    save(fig, path, dpi)
