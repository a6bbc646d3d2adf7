"""A disk cache of the plan's predicted coverage (coverage_predict.predicted_coverage, and the narrowest
overlaps `coopnav mission plan --min-overlap` searches with).

The prediction flies the whole survey over the seafloor: ~4 s, the same for every run of one
scenario (a sweep's runs, a short test run, `coopnav analyze` run again, `coopnav mission plan`).
It is a pure function of its arguments, so a result is kept under a key made of all of them
(the survey's track and swath, the seafloor grid's bytes and frame, the fan and DVL figures)
and of the source of the code that computes it: an edit to that code is a new key, never a stale
answer.

Where: $COOPNAV_CACHE_DIR, else $XDG_CACHE_HOME/coopnav, else ~/.cache/coopnav;
COOPNAV_CACHE_DIR="" turns the cache off. A file that cannot be read or written is recomputed
(and counted in `misses`), never an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CODE = ("coopnav/analysis/coverage_predict.py", "coopnav/analysis/coverage.py", "coopnav/analysis/metrics.py",
        "coopnav/analysis/path_following.py", "services/sim/terrain.py")  # fmt: skip
stats = {"hits": 0, "misses": 0, "unwritable": 0}


def cache_dir() -> Path | None:
    """The cache's folder; None when COOPNAV_CACHE_DIR is set empty."""
    explicit = os.environ.get("COOPNAV_CACHE_DIR")
    if explicit is not None:
        return Path(explicit) if explicit else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "coopnav"


def key(survey, terrain, *figures: float | int | None, function: str = "predicted_coverage") -> str:
    """sha256 of the code, the function's name, the survey, the seafloor and the other arguments, in that order."""
    h = hashlib.sha256()
    for name in CODE:
        h.update((ROOT / name).read_bytes())
    h.update(function.encode())
    h.update(np.ascontiguousarray(survey.track, dtype=float).tobytes())
    h.update(repr((survey.survey_from, survey.usable_swath_m, survey.usable_half_angle_rad, survey.plan_lines)).encode())
    h.update(np.ascontiguousarray(terrain.depth, dtype=float).tobytes())
    h.update(repr((terrain.depth.shape, terrain.cell_m, terrain.origin_north_m, terrain.origin_east_m)).encode())
    h.update(repr(figures).encode())
    return h.hexdigest()


def cached(compute: Callable, survey, terrain, *figures: float | int | None):
    """compute(survey, terrain, *figures), from the cache when it holds that result (a JSON value: a result
    with an infinity or NaN in it is computed every time)."""
    folder = cache_dir()
    if folder is None:
        return compute(survey, terrain, *figures)
    function = getattr(compute, "__qualname__", None) or type(compute).__qualname__
    path = folder / "planned_coverage" / f"{key(survey, terrain, *figures, function=function)}.json"
    try:
        result = json.loads(path.read_text())
        stats["hits"] += 1
        return result
    except (OSError, ValueError):
        stats["misses"] += 1
    result = compute(survey, terrain, *figures)
    try:
        text = json.dumps(result, allow_nan=False)
    except (TypeError, ValueError):  # not JSON (the report could not hold it either): not kept
        stats["unwritable"] += 1
        return result
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")  # whole or not at all, also beside a parallel run
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError:
        stats["unwritable"] += 1
    return json.loads(text)  # the same types (lists, not tuples) as a hit's
