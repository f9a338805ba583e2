"""Two independent runs of the embedded default data give identical metric tables.

The embedded manifest (data_manifest.yaml, fast profile), reduced to two entries of
different methods to keep it fast, is run twice into fresh folders by two separate
``physcomp run`` processes at once (nothing shared but the inputs).  Compared byte for byte:
metrics.csv, summary.csv/.md/.tex, fracture_curves.csv and .png; and every dataset of
metrics.h5 with the variant attributes that are not timings (``*_s``) or provenance
(which records the host and the time on purpose).  Wall times live in timings.csv.

The default mesher (gmsh, physcomp.mesh.tasks) is deterministic, so both runs must give
the same tet meshes and the same tables byte for byte.  An entry that fell back to fTetWild
(pytetwild 0.2.3 meshes the same input differently in every fresh process:
wildmeshing/fTetWild#72) is a regression of the default mesher on the embedded data and
fails the test, naming the entry and the reason the default failed; no case is expected to
fail.  (With the meshes equal, the stages after the mesher are compared too; a third run
from the first one's meshes, 94 s of the suite, checked nothing more and was dropped.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipelines.store import Store, file_digest

ROOT = Path(__file__).resolve().parents[2]
TABLES = ("metrics.csv", "summary.csv", "summary.md", "summary.tex", "fracture_curves.csv",
          "fracture_curves.png")
#: Entries of data_manifest.yaml run by the test (two methods, one shape that topples).
ENTRIES = ("mushroom_wonder3d", "leaning_figure_triposr")


def _reduced_manifest(folder: Path) -> Path:
    data = yaml.safe_load((ROOT / "data_manifest.yaml").read_text())
    assert data["defaults"]["profile"] == "fast"
    entries = [e for e in data["entries"] if e["id"] in ENTRIES]
    for entry in entries:
        for key in ("path", "image"):
            if key in entry:
                entry[key] = str(ROOT / entry[key])
    path = folder / "manifest.yaml"
    path.write_text(yaml.safe_dump({"defaults": data["defaults"], "entries": entries}))
    return path


def h5_content(path: Path) -> dict:
    """{object path: array or attribute value} of a metrics.h5 without timings/provenance."""
    import h5py

    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            out[name] = obj[()]
        for key, value in obj.attrs.items():
            if key != "provenance" and not key.endswith("_s"):
                out[f"{name}@{key}"] = value

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def _run(manifest: Path, outs: list[Path]) -> None:
    """``physcomp run MANIFEST -o OUT`` in a fresh process per folder, all at once."""
    env = {**os.environ, "PYTHONHASHSEED": "random"}
    procs = [subprocess.Popen([sys.executable, "-m", "physcomp_cli.app", "run", str(manifest),
                               "-o", str(out)], cwd=out.parent, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
             for out in outs]
    for proc in procs:
        output = proc.communicate(timeout=900)[0].decode()
        assert proc.returncode in (0, 1), output          # 1: an entry failed (compared too)


def differences(first: Path, second: Path) -> list[str]:
    """The compared files and metrics.h5 items that differ between two run folders."""
    differing = [n for n in TABLES if (first / n).read_bytes() != (second / n).read_bytes()]
    h5 = [h5_content(out / "metrics.h5") for out in (first, second)]
    differing += [f"metrics.h5:{k}" for k in sorted(h5[0].keys() & h5[1].keys())
                  if not _same(h5[0][k], h5[1][k])]
    differing += [f"metrics.h5:{k} (only in one)" for k in sorted(h5[0].keys() ^ h5[1].keys())]
    return differing


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The reduced manifest and two independent run folders of it."""
    folder = tmp_path_factory.mktemp("determinism")
    manifest = _reduced_manifest(folder)
    runs = [folder / "run1", folder / "run2"]
    _run(manifest, runs)
    return manifest, runs


def test_two_independent_runs_give_identical_metric_tables(two_runs):
    _, (first, second) = two_runs
    fallbacks = {f"{out.name}/{e}": rec.result.get("mesher", {}).get("fallback_reason")
                 for out in (first, second) for e in ENTRIES
                 if (rec := Store(out).load(e, "tetrahedralize")).result.get("mesher_name")
                 != "gmsh"}
    assert not fallbacks, f"the default mesher (gmsh) failed, fTetWild made: {fallbacks}"
    meshes = {out: {e: file_digest(out / "entries" / e / "tetrahedralize" / "mesh.vtu")
                    for e in ENTRIES} for out in (first, second)}
    assert meshes[first] == meshes[second], "the default mesher gave different tet meshes"
    assert differences(first, second) == []
