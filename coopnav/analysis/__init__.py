"""Post-analysis of coopnav recordings (the paper's section 4) and experiment sweeps.

`analyze_recording(RUN.mcap, DIR)` writes DIR/report.json, report.md, PNG plots and
TUM trajectories from the recording alone; `summary_table(report)` renders the
Table-5-style summary for the terminal.

The names below are loaded on first use: the report pulls in matplotlib (~3 s), which a
caller of one submodule (the mission planner's coverage prediction) does not need.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "analyze_recording": "coopnav.analysis.analyze",
    "RecordingError": "coopnav.analysis.reader",
    "markdown": "coopnav.analysis.tables",
    "summary_table": "coopnav.analysis.tables",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name]), name)
