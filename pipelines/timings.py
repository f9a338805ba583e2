"""timings.csv: what each stage of each entry cost, kept out of the metric tables.

The metric tables (metrics.csv, metrics.h5 datasets, summary.*, the fracture curves)
hold nothing that depends on the machine, its load or the time, so that two identical
runs give identical tables.  Wall and CPU times go here instead, one row per (entry,
stage) from the stage records of the run folders (:class:`pipelines.store.StageRecord`),
in manifest order and then stage order:

=================  ==================================================================
entry_id, method   the manifest entry
stage              tetrahedralize, optimize, evaluate
status             ok or failed (as recorded; a cached stage keeps the figures of the
                   run that computed it)
wall_s, cpu_s      wall and CPU time of the stage [s] (CPU: the process running it and
                   the children it waited for, the mesher)
iterations         optimizer iterations (optimize: Fp plus refinement)
newton_iterations  Newton iterations of the static solves (optimize, evaluate)
n_tets             tets of the mesh the stage worked on
mesher             the mesher that made the tet mesh (tetrahedralize), when recorded
finished_at        UTC time the record was written (ISO 8601)
=================  ==================================================================
"""

from __future__ import annotations

import datetime
import io
from pathlib import Path
from typing import Sequence

import pandas as pd

from physcomp.mesh.io import write_text
from pipelines import stages
from pipelines.store import StageRecord, Store

COLUMNS = ("entry_id", "method", "stage", "status", "wall_s", "cpu_s", "iterations",
           "newton_iterations", "n_tets", "mesher", "finished_at")


def stage_order() -> tuple[str, ...]:
    """The pipeline's stages in order (:data:`pipelines.stages.STAGES`, read when called:
    the tests swap in stand-in stages)."""
    return tuple(s.name for s in stages.STAGES)


def timing_row(record: StageRecord, method: str) -> dict:
    """One row of timings.csv from a stage record (the stage summary's ``cost``)."""
    cost = record.result.get("cost") or {}
    when = datetime.datetime.fromtimestamp(record.finished_at, datetime.timezone.utc)
    return {"entry_id": record.entry_id, "method": method, "stage": record.stage,
            "status": record.status, "wall_s": record.wall_s, "cpu_s": record.cpu_s,
            "iterations": cost.get("iterations"),
            "newton_iterations": cost.get("newton_iterations"), "n_tets": cost.get("n_tets"),
            "mesher": cost.get("mesher"),
            "finished_at": when.isoformat(timespec="seconds").replace("+00:00", "Z")}


def timings_frame(folders: Sequence[str | Path],
                  entries: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """The timings of ``entries`` ((id, method) pairs, in table order) from the stage records
    in ``folders`` (the first folder holding an entry's record of a stage wins)."""
    rows, seen = [], set()
    for entry_id, method in entries:
        for folder in folders:
            for record in _entry_records(Store(folder), entry_id):
                if (entry_id, record.stage) not in seen:
                    seen.add((entry_id, record.stage))
                    rows.append(timing_row(record, method))
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    for col in ("iterations", "newton_iterations", "n_tets"):
        frame[col] = frame[col].astype("Int64")
    return frame


def _entry_records(store: Store, entry_id: str) -> list[StageRecord]:
    records = [r for r in (store.load(entry_id, p.stem)
                           for p in store.entry_dir(entry_id).glob("*.json")
                           if p.name != "entry.json") if r is not None]
    rank = {name: i for i, name in enumerate(stage_order())}
    return sorted(records, key=lambda r: (rank.get(r.stage, len(rank)), r.stage))


def write_timings(path: str | Path, folders: Sequence[str | Path],
                  entries: Sequence[tuple[str, str]]) -> Path:
    """Write timings.csv of ``entries`` ((id, method) pairs) from ``folders`` to ``path``."""
    buf = io.StringIO()
    timings_frame(folders, entries).to_csv(buf, index=False, na_rep="")
    write_text(path, buf.getvalue())
    return Path(path)
