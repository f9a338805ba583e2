"""``physcomp report``: merge any number of run or shard folders into one set of tables and plots.

The evaluate stage of every entry leaves a one-shape ``metrics.h5`` in
``entries/<id>/evaluate/`` of its run folder.  The report reads them all
(:func:`pipelines.tables.read_metrics_h5`, after checking each file against the
digest in its stage record), adds ``failed`` rows for the entries whose evaluate
stage failed, was blocked or never ran (the error names the stage that failed),
orders the shapes by their manifest position, and writes the outputs of
:func:`pipelines.tables.write_outputs`: ``metrics.h5``, ``metrics.csv``,
``summary.csv/.md/.tex``, ``fracture_curves.csv/.png`` and ``images/``, plus
``timings.csv`` (:mod:`pipelines.timings`), ``report.json`` (which folders and
entries went in, which failed, which are incomplete) and ``report.html``, the page that shows
it all (:mod:`pipelines.report_page`).  Because the per-entry files
and the ordering do not depend on how the manifest was sharded, the report of the
shards equals the report of the unsharded run.

With a manifest the tables hold exactly its entries: an entry of the folders that
is no longer in it is left out (its folder stays), one without a result gets
``failed`` rows "not run".  Without one they hold every entry of the folders
(``entries/<id>/entry.json``); an entry is **incomplete** when a stage has no
record (an interrupted run) or its evaluation lacks a variant's row, and
:attr:`Report.incomplete` names what is missing.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from physcomp.errors import ConfigError, InputError
from physcomp.fem.material import Material
from physcomp.mesh.io import atomic_output, write_text
from pipelines.checks import input_folder, writable_folder
from pipelines.lock import RunLock
from pipelines.report_page import write_report_page
from pipelines.store import StageRecord, Store, to_json, within
from pipelines.tables import MetricsData, merge_metrics, metrics_frame, read_metrics_h5, write_outputs
from pipelines.timings import stage_order, write_timings

#: The stage whose results the report collects.
EVALUATE = "evaluate"
OPTIMIZE = "optimize"
VARIANTS = ("baseline", "ours")
NOT_RUN = "not run (no result in the folders)"


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote and found."""

    written: dict
    """{file name: path} of the files written."""
    info: dict
    """The content of report.json: folders, entries, entries_with_failures, not_run,
    incomplete ({entry id: what is missing})."""
    warnings: tuple[str, ...] = ()
    """A stale lock taken over."""

    @property
    def incomplete(self) -> dict[str, list[str]]:
        return self.info["incomplete"]

    @property
    def failed(self) -> list[str]:
        """Entries with a failed row (a failed, blocked or missing evaluation included)."""
        return self.info["entries_with_failures"]


@dataclass(frozen=True)
class _Found:
    """One entry of the run folders: where, its evaluate record (None: none) and entry.json."""

    folder: Path
    record: StageRecord | None
    entry: dict


def _failed_rows(entry: dict, error: str) -> MetricsData:
    # heavy (pipelines.evaluate: the mesher or solver stack): imported when used
    from pipelines.evaluate import RowId, failed_variant

    material = Material(**entry["material"])
    rows = [failed_variant(RowId(entry["id"], entry["method"], v), material, error).row
            for v in VARIANTS]
    if entry.get("E_candidates"):       # the E it would take is the material stage's: unknown
        for row in rows:
            row["E"] = None
    return MetricsData(frame=metrics_frame(rows))


def _entry_info(store: Store, entry_id: str) -> dict:
    path = store.entry_dir(entry_id) / "entry.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        raise InputError(path, "missing or unreadable entry description") from None


def _scan(folders: Sequence[str | Path]) -> dict[str, _Found]:
    """Every entry of the folders (an entry with an evaluate record in one folder wins over
    one without); the same entry with different results in two folders is an error."""
    found: dict[str, _Found] = {}
    for folder in dict.fromkeys(Path(f).resolve() for f in folders):
        if not (input_folder(folder) / "entries").is_dir():
            raise InputError(folder, "not a physcomp run folder (no entries/ inside)")
        store = Store(folder)
        ids = {p.parent.name for p in folder.glob("entries/*/entry.json")}
        ids |= {r.entry_id for r in store.records() if r.stage == EVALUATE}
        for entry_id in sorted(ids):
            record = store.load(entry_id, EVALUATE)
            previous = found.get(entry_id)
            if previous is not None and previous.record is not None and record is not None:
                if (previous.record.status, previous.record.digest, previous.record.error) != \
                        (record.status, record.digest, record.error):
                    raise ConfigError(f"entry {entry_id!r} has different results in "
                                      f"{previous.folder} and {folder}; report each run "
                                      "separately")
            if previous is None or (previous.record is None and record is not None):
                found[entry_id] = _Found(folder, record, _entry_info(store, entry_id))
    return found


def _entry_data(entry_id: str, item: _Found) -> MetricsData:
    """The rows of one entry: its metrics.h5 (checked against its record), else failed rows."""
    if item.record is None:
        return _failed_rows(item.entry, NOT_RUN)
    if not item.record.ok:
        return _failed_rows(item.entry, item.record.error)
    store = Store(item.folder)
    damage = store.damage(item.record) if item.record.digest else ""
    if damage:
        raise InputError(store.stage_dir(entry_id, EVALUATE), f"damaged result: {damage}; "
                         "rerun `physcomp run` on the folder to recompute it")
    return read_metrics_h5(store.stage_dir(entry_id, EVALUATE) / "metrics.h5")


def _missing(item: _Found, entry_id: str, data: MetricsData) -> list[str]:
    """What an entry of the folders lacks: stages without a record, variants without a row."""
    store = Store(item.folder)
    out = [stage for stage in stage_order() if store.load(entry_id, stage) is None]
    if item.record is not None and item.record.ok:
        rows = set(data.frame.loc[data.frame["shape_id"] == entry_id, "variant"])
        out += [f"row {v}" for v in VARIANTS if v not in rows]
    return out


def collect(folders: Sequence[str | Path], manifest=None) -> tuple[MetricsData, dict]:
    """The merged MetricsData of the run folders, and a description of what went in.

    ``manifest`` (a :class:`pipelines.manifest.Manifest`, optional): exactly its entries, in
    its order; those without a result in any folder get ``failed`` rows ("not run"), and
    entries of the folders not in it are left out.  Without it: every entry of the folders,
    by the position recorded in its entry.json.  An entry found in two folders with
    different results is an error.
    """
    found = _scan(folders)
    if manifest is not None:
        order = [e.id for e in manifest.entries]
        missing = {e.id: {"id": e.id, "method": e.method, "E_candidates": e.E_candidates,
                          "material": {k: getattr(e.material, k) for k in ("E", "nu", "rho", "name")}}
            for e in manifest.entries if e.id not in found}
    else:
        order = sorted(found, key=lambda i: (found[i].entry.get("index", len(found)), i))
        missing = {}
    parts, incomplete = [], {}
    for entry_id in order:
        if entry_id in missing:
            parts.append(_failed_rows(missing[entry_id], NOT_RUN))
            continue
        data = _entry_data(entry_id, found[entry_id])
        parts.append(data)
        lacking = _missing(found[entry_id], entry_id, data)
        if lacking:
            incomplete[entry_id] = lacking
    data = merge_metrics(parts)
    failed = sorted(data.frame.loc[data.frame["status"] != "ok", "shape_id"].unique())
    info = {"folders": [str(Path(f).resolve()) for f in folders],
            "entries": [sid for sid in dict.fromkeys(data.frame["shape_id"])],
            "entries_with_failures": failed, "not_run": list(missing),
            "incomplete": incomplete}
    return data, info


def _section_pictures(folders, out: Path, entries: set) -> dict:
    """images/<id>_section.png: the optimize stage's cut through a carved rest shape
    (pipelines.section), for the ``entries`` whose optimize stage made one."""
    written = {}
    for entry_id, item in _scan(folders).items():
        src = Store(item.folder).stage_dir(entry_id, OPTIMIZE) / "section.png"
        if entry_id in entries and src.is_file():
            dst = out / "images" / f"{entry_id}_section.png"
            with atomic_output(dst) as tmp:
                shutil.copyfile(src, tmp)
            written[f"images/{entry_id}_section.png"] = dst
    return written


def write_report(folders: Sequence[str | Path], out: str | Path, manifest=None, *,
                 take_lock: bool = True, break_lock: bool = False) -> Report:
    """Merge ``folders`` (see :func:`collect`) and write the tables, plots and timings.csv
    into ``out``, holding its lock (unless ``take_lock`` is false: the caller holds it;
    ``break_lock``: see :class:`pipelines.lock.RunLock`).

    Pictures in ``out/images/`` of shapes no longer in the tables are removed.
    """
    out = writable_folder(out)
    if not take_lock:
        return _write(folders, out, manifest)
    with RunLock(out, break_lock=break_lock) as lock:
        return dataclasses.replace(_write(folders, out, manifest),
                                   warnings=tuple(lock.warnings))


def _write(folders, out: Path, manifest) -> Report:
    data, info = collect(folders, manifest)
    if data.frame.empty:
        raise InputError(folders[0], "no evaluated entry in the given folder(s)")
    within(out, out / "images")
    written = write_outputs(out, data)
    written.update(_section_pictures(folders, out, set(info["entries"])))
    for stale in sorted((out / "images").glob("*.png")) + sorted((out / "images").glob("*/*.png")):
        if stale.relative_to(out).as_posix() not in written:
            stale.unlink()
    for folder in sorted(p for p in (out / "images").glob("*") if p.is_dir()):
        if not any(folder.iterdir()):
            folder.rmdir()
    entries = list(dict.fromkeys(zip(data.frame["shape_id"], data.frame["method"])))
    written["timings.csv"] = write_timings(out / "timings.csv", folders, entries)
    write_text(out / "report.json", to_json(info))
    written["report.json"] = out / "report.json"
    written["report.html"] = write_report_page(out, data, info)
    return Report(written, info)
