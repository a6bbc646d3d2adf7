"""`coopnav sweep DEF --merge A.csv --merge B.csv`: one sweep's outputs from several sweep.csv files.

Seeds run in different sessions or on different machines each leave a sweep.csv. Merging reads
their rows back with their types, keeps each run once, and writes sweep.csv, sweep.md and the
plots with the definition's plot settings, as if one sweep had run them all. Nothing is run.
A run found in more than one file is kept from the file given last, unless that copy has no
report (failed, cancelled) and an earlier one has; the result lists every such choice.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

from coopnav.analysis import sweep_out
from coopnav.analysis.sweep_def import SweepError, SweepSpec

REQUIRED = ("run_id", "status", "seed")


@dataclass
class MergeResult:
    out: Path
    rows: list[dict]
    sources: dict[str, int]  # file -> rows kept from it
    duplicates: list[str] = field(default_factory=list)  # "run_id: kept from B (also in A)"
    files: list[str] = field(default_factory=list)

    def summary(self) -> str:
        kept = ", ".join(f"{n} from {f}" for f, n in self.sources.items())
        lines = [f"merged {len(self.rows)} runs ({kept}) into {self.out}"]
        lines += [f"  {d}" for d in self.duplicates]
        lines += [f"  wrote {f}" for f in self.files]
        return "\n".join(lines)


def read_rows(path: Path, spec: SweepSpec) -> list[dict]:
    """The rows of one sweep.csv of this definition (its axes are columns), or one readable error."""
    if not path.is_file():
        raise SweepError(f"{path}: no such file")
    try:
        rows = sweep_out.read_csv(path, (*REQUIRED, *(a.name for a in spec.axis)))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise SweepError(f"{path}: cannot read it ({e})") from e
    except ValueError as e:
        raise SweepError(f"{path}: not a sweep.csv of sweep {spec.name!r} ({e})") from e
    return rows


def merge_sweeps(spec: SweepSpec, csvs: list[Path], out: Path, seeds: list[int] | None = None) -> MergeResult:
    """Rows of every file, each run once, filtered to `seeds` when given; outputs written into `out`."""
    kept: dict[str, tuple[dict, Path]] = {}
    duplicates = []
    for path in csvs:
        for row in read_rows(Path(path), spec):
            if seeds is not None and row.get("seed") not in seeds:
                continue
            run_id = str(row["run_id"])
            earlier = kept.get(run_id)
            if earlier is None:
                kept[run_id] = (row, path)
                continue
            if _reported(earlier[0]) and not _reported(row):
                duplicates.append(f"{run_id}: kept from {earlier[1]} ({row['status']} in {path})")
                continue
            duplicates.append(f"{run_id}: kept from {path} (also in {earlier[1]})")
            kept[run_id] = (row, path)
    if not kept:
        raise SweepError("nothing to merge: the files hold no rows" + (f" of seeds {seeds}" if seeds else ""))
    rows = sorted((row for row, _ in kept.values()), key=lambda r: _grid_order(r, spec))
    sources = {str(p): sum(1 for _, src in kept.values() if src == p) for p in csvs}
    out.mkdir(parents=True, exist_ok=True)
    files = sweep_out.write_all(spec, out, rows)
    return MergeResult(out, rows, sources, duplicates, files)


def _grid_order(row: dict, spec: SweepSpec) -> list:
    """As a sweep writes its rows: by grid point (axes in order), then seed."""
    return [sweep_out.sort_key(row.get(name)) for name in (*(a.name for a in spec.axis), "seed")]


def _reported(row: dict) -> bool:
    return row.get("status") in sweep_out.REPORTED
