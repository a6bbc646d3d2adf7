"""The end of a run's recording: run.mcap left unfinished by its recorder is recovered, and said so."""

from __future__ import annotations

import logging
from pathlib import Path

from coopnav import mcaptools

log = logging.getLogger("supervisor")  # the supervisor's log lines, as before this module


def finish_recording(code: int | None, mcap: Path) -> str:
    """"" if the recorder (last exit code `code`, None if it never exited) finished `mcap`; otherwise
    recover its complete records into `mcap` (the unfinished file kept as run.mcap.<k>.partial) and say
    so in one line."""
    if code is None or not mcap.exists():
        return ""  # no recorder has exited (none in the scenario, or the run never started it)
    if mcaptools.finished(mcap):
        if code != 0:
            log.warning("recorder exited with code %s after finishing %s", code, mcap)
        return ""
    partial = mcaptools.set_aside_unfinished(mcap)
    if partial is None:  # empty: the recorder never wrote its header
        return f"recorder exited with code {code} leaving an empty {mcap} (see logs/recorder.log)"
    try:
        n = mcaptools.recover(partial, mcap)
    except Exception as e:  # nothing readable at all: leave the partial file for `coopnav mcap recover`
        return f"recorder exited with code {code} without finishing {mcap}; recovery failed ({e}): see {partial}"
    return (f"recorder exited with code {code} without finishing {mcap}: {n} messages recovered into it "
            f"(the unfinished file is {partial.name}; see logs/recorder.log)")
