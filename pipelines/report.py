"""``physcomp report``: merge any number of run or shard folders into one set of tables and plots.

The evaluate stage of every entry leaves a one-shape ``metrics.h5`` in
``entries/<id>/evaluate/`` of its run folder.  The report reads them all
(:func:`pipelines.tables.read_metrics_h5`), adds ``failed`` rows for the entries
whose evaluate stage failed or was blocked (the error names the stage that
failed), orders the shapes by their manifest position, and writes the outputs of
:func:`pipelines.tables.write_outputs`: ``metrics.h5``, ``metrics.csv``,
``summary.csv/.md/.tex``, ``fracture_curves.csv/.png`` and ``images/``, plus
``report.json`` (which folders and entries went in).  Because the per-entry
files and the ordering do not depend on how the manifest was sharded, the
report of the shards equals the report of the unsharded run.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from physcomp.errors import ConfigError, InputError
from physcomp.fem.material import Material
from physcomp.mesh.io import write_text
from pipelines.store import Store, StageRecord, to_json
from pipelines.tables import MetricsData, merge, metrics_frame, read_metrics_h5, write_outputs

#: The stage whose results the report collects.
EVALUATE = "evaluate"
VARIANTS = ("baseline", "ours")


def _failed_rows(entry: dict, error: str) -> MetricsData:
    from pipelines.evaluate import failed_variant

    material = Material(**entry["material"])
    rows = [failed_variant(entry["id"], entry["method"], v, material, error).row
            for v in VARIANTS]
    return MetricsData(frame=metrics_frame(rows))


def _entry_info(store: Store, entry_id: str) -> dict:
    path = store.entry_dir(entry_id) / "entry.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        raise InputError(path, "missing or unreadable entry description") from None


def collect(folders: Sequence[str | Path], manifest=None) -> tuple[MetricsData, dict]:
    """The merged MetricsData of the run folders, and a description of what went in.

    ``manifest`` (a :class:`pipelines.manifest.Manifest`, optional): its entries
    without a result in any folder get ``failed`` rows ("not run"), and shapes are
    ordered by it.  An entry found in two folders with different results is an error.
    """
    found: dict[str, tuple[Path, StageRecord, dict]] = {}
    for folder in dict.fromkeys(Path(f).resolve() for f in folders):
        if not (folder / "entries").is_dir():
            raise InputError(folder, "not a physcomp run folder (no entries/ inside)")
        store = Store(folder)
        for record in store.records():
            if record.stage != EVALUATE:
                continue
            if record.entry_id in found:
                other, previous, _ = found[record.entry_id]
                if (previous.status, previous.digest, previous.error) != \
                        (record.status, record.digest, record.error):
                    raise ConfigError(f"entry {record.entry_id!r} has different results in "
                                      f"{other} and {folder}; report each run separately")
                continue
            found[record.entry_id] = (folder, record, _entry_info(store, record.entry_id))
    order = {e["id"]: (e["index"], e["id"]) for _, _, e in found.values()}
    missing = []
    if manifest is not None:
        order = {e.id: (e.index, e.id) for e in manifest.entries}
        missing = [e for e in manifest.entries if e.id not in found]
    parts = []
    for entry_id, (folder, record, entry) in found.items():
        if record.ok:
            data = read_metrics_h5(Store(folder).stage_dir(entry_id, EVALUATE) / "metrics.h5")
        else:
            data = _failed_rows(entry, record.error)
        parts.append((order.get(entry_id, (len(order), entry_id)), data))
    for entry in missing:
        info = {"id": entry.id, "method": entry.method,
                "material": {k: getattr(entry.material, k) for k in ("E", "nu", "rho", "name")}}
        parts.append((order[entry.id], _failed_rows(info, "not run (no result in the folders)")))
    parts.sort(key=lambda p: p[0])
    data = merge([p[1] for p in parts])
    failed = sorted(data.frame.loc[data.frame["status"] != "ok", "shape_id"].unique())
    info = {"folders": [str(Path(f).resolve()) for f in folders],
            "entries": [sid for sid in dict.fromkeys(data.frame["shape_id"])],
            "entries_with_failures": failed, "not_run": [e.id for e in missing]}
    return data, info


def write_report(folders: Sequence[str | Path], out: str | Path, manifest=None) -> dict:
    """Merge ``folders`` (see :func:`collect`) and write the tables and plots into ``out``.

    Returns {file name: path} of what was written.
    """
    data, info = collect(folders, manifest)
    if data.frame.empty:
        raise InputError(folders[0], "no evaluated entry in the given folder(s)")
    out = Path(out)
    written = write_outputs(out, data)
    write_text(out / "report.json", to_json(info))
    written["report.json"] = out / "report.json"
    return written
