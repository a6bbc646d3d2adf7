"""Lay a figure out and write it with a single draw."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt


def save(
    fig, path: Path, dpi: int, rect: tuple[float, float, float, float] | None = None, crop: bool = False
) -> None:
    """tight_layout, then savefig and close. tight_layout leaves a placeholder layout engine on the figure, and
    savefig draws a figure with any layout engine once without output before its real draw; with the engine
    removed the file is the same (byte for byte) from one draw. crop: trim the margin
    (bbox_inches="tight", which needs that first draw for the bounding box anyway)."""
    fig.tight_layout(rect=rect)
    fig.set_layout_engine("none")
    fig.savefig(path, dpi=dpi, bbox_inches="tight" if crop else None)
    plt.close(fig)
