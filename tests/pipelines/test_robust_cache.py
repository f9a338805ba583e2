"""A repaired, byte-identical stage result keeps the stages after it (issue 22, case 5).

The real stages on one embedded entry (fast profile): after a first run, the entry's
``mesh.vtu`` is emptied; the rerun regenerates it (the default mesher is deterministic, so
with the same bytes), and material, optimize and evaluate stay cached: their records are
not rewritten.  Stage records hold times and provenance only in the files their stage names
``unkeyed`` (mesh.json, summary.json, history.csv), which the downstream keys leave out.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from pipelines.manifest import load_manifest
from pipelines.runner import CACHED, RAN, run_manifest, run_settings
from pipelines.store import Store

ROOT = Path(__file__).resolve().parents[2]
ENTRY = "mushroom_wonder3d"


def _manifest(folder: Path) -> Path:
    data = yaml.safe_load((ROOT / "data_manifest.yaml").read_text())
    entry = next(e for e in data["entries"] if e["id"] == ENTRY)
    entry = {**entry, "path": str(ROOT / entry["path"]), "image": str(ROOT / entry["image"])}
    path = folder / "manifest.yaml"
    path.write_text(yaml.safe_dump({"defaults": data["defaults"], "entries": [entry]}))
    return path


def test_a_repaired_identical_mesh_keeps_material_optimize_and_evaluate(tmp_path):
    manifest = load_manifest(_manifest(tmp_path))
    settings = run_settings(manifest)
    out = tmp_path / "out"
    first = run_manifest(manifest, out, settings)
    assert first.failed == [], first.outcomes
    store = Store(out)
    records = {s: store.record_path(ENTRY, s).read_bytes()
               for s in ("material", "optimize", "evaluate")}
    mesh = store.stage_dir(ENTRY, "tetrahedralize") / "mesh.vtu"
    recorded = mesh.read_bytes()
    mesh.write_bytes(b"")
    again = run_manifest(manifest, out, settings)
    stages = again.outcomes[0].stages
    assert stages == {"tetrahedralize": RAN, "material": CACHED, "optimize": CACHED,
                      "evaluate": CACHED}, again.outcomes
    assert mesh.read_bytes() == recorded
    assert {s: store.record_path(ENTRY, s).read_bytes() for s in records} == records
    # The same after repairing the optimize stage's rest shape: evaluate stays cached.
    rest = store.stage_dir(ENTRY, "optimize") / "rest.vtu"
    rest.write_bytes(b"")
    third = run_manifest(manifest, out, settings).outcomes[0].stages
    assert third == {"tetrahedralize": CACHED, "material": CACHED, "optimize": RAN,
                     "evaluate": CACHED}
    assert store.record_path(ENTRY, "evaluate").read_bytes() == records["evaluate"]
