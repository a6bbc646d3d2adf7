"""Post-analysis of coopnav recordings (the paper's section 4) and experiment sweeps.

`analyze_recording(RUN.mcap, DIR)` writes DIR/report.json, report.md, PNG plots and
TUM trajectories from the recording alone; `summary_table(report)` renders the
Table-5-style summary for the terminal.
"""

from coopnav.analysis.analyze import analyze_recording
from coopnav.analysis.reader import RecordingError
from coopnav.analysis.tables import markdown, summary_table

__all__ = ["RecordingError", "analyze_recording", "markdown", "summary_table"]
