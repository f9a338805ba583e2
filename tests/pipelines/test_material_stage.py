"""The material stage in the pipeline: one E per shape, used by optimize and evaluate alike.

A thin 6 mm x 6 mm x 5 cm column standing on its base buckles under its own weight at
E 1e3 Pa (RMS sag 80 % of its size, far past the rule's 15 %) and holds at 5e5 (0.035 %).
"""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from physcomp.mesh.io import write_vtu
from physcomp.mesh.tetmesh import box_mesh
from physcomp_cli.app import app
from pipelines.config import load_settings
from pipelines.manifest import load_manifest
from pipelines.runner import RunOptions, run_manifest
from pipelines.store import Store
from pipelines.tables import read_metrics_h5


def _manifest(folder, entries: str):
    write_vtu(folder / "column.vtu", box_mesh(2, 2, 10, size=(0.006, 0.006, 0.05)))
    write_vtu(folder / "block.vtu", box_mesh(2, 2, 2, size=(0.03, 0.03, 0.02)))
    path = folder / "m.yaml"
    path.write_text("defaults: {profile: fast, task: match}\nentries:\n" + entries)
    return path


def _table(out) -> pd.DataFrame:
    return pd.read_csv(out / "metrics.csv", keep_default_na=False, dtype=str)


def test_a_soft_candidate_that_collapses_is_skipped_and_both_stages_use_the_choice(tmp_path):
    """`physcomp evaluate` (no optimize) takes the stiffer E and reuses the rule's solve;
    `physcomp run` on the same folder then optimizes at the same E, the material cached."""
    manifest = _manifest(tmp_path, "  - {id: col, method: M, path: column.vtu, "
                                   "material: {E: [1.0e+3, 5.0e+5]}}\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["evaluate", str(manifest), "-o", str(out)])
    assert result.exit_code == 0, result.output
    (row,) = _table(out).to_dict("records")
    assert row["variant"] == "baseline" and row["status"] == "ok"
    assert float(row["E"]) == 5e5 and "1e+03 rejected: collapses" in row["E_reason"]
    choice = json.loads((out / "entries/col/material/material.json").read_text())
    assert choice["held"] and choice["rule"] == "candidates"
    assert [s["E"] for s in choice["sags"]] == [1e3, 5e5]
    assert choice["sags"][0]["sag_fraction"] > 0.15 > choice["sags"][1]["sag_fraction"]
    extra = read_metrics_h5(out / "metrics.h5").extra
    # resting: the baseline is simulated on its own (the rule judged the holding model)
    assert not extra[("col", "baseline")]["solve_reused"]
    summary = run_manifest(load_manifest(manifest), out, load_settings("fast"))
    assert summary.failed == []
    assert summary.outcomes[0].stages["material"] == "cached"
    table = _table(out).set_index("variant")
    assert list(table["E"]) == ["500000.0", "500000.0"] and table.loc["ours", "status"] == "ok"
    assert json.loads((out / "entries/col/optimize/summary.json").read_text())["E"] == 5e5
    assert table.loc["ours", "optimize_status"] == "converged"
    assert table.loc["baseline", "optimize_status"] == ""


def test_a_shape_too_soft_at_every_candidate_keeps_both_rows_at_the_stiffest(tmp_path):
    """No shape leaves the table for a physical reason (SPEC 4; issue 19): the column
    collapses at its only candidate (1e3 Pa), so it is evaluated there all the same, its
    E_reason says no candidate holds, the optimize stage attempts it, and both rows stay
    with their status: 'collapsed' (no stable equilibrium under its weight, the solver's
    message), or ok where one was found; the batch goes on."""
    manifest = _manifest(tmp_path, "  - {id: col, method: M, path: column.vtu, "
                                   "material: {E: [1.0e+3]}}\n"
                                   "  - {id: block, method: M, path: block.vtu, "
                                   "material: {E: 5.0e+5}}\n")
    run_manifest(load_manifest(manifest), tmp_path / "out", load_settings("fast"))
    store = Store(tmp_path / "out")
    assert store.load("col", "material").ok and not store.load("col", "material").result["held"]
    table = _table(tmp_path / "out")
    col = table[table["shape_id"] == "col"].set_index("variant")
    assert list(col.index) == ["baseline", "ours"]
    # collapsed: no stable equilibrium; ok: a stable one, squashed (the rule's collapse is
    # its sag bound, which the holding model of its floor vertices passes)
    assert col.loc["baseline", "status"] in ("collapsed", "ok")
    if col.loc["baseline", "status"] == "collapsed":
        assert col.loc["baseline", "standable"] == "False" and col.loc["baseline", "error"]
    assert col.loc["ours", "status"] in ("ok", "collapsed", "failed")
    if col.loc["ours", "status"] == "failed":        # the optimize stage's own failure
        assert col.loc["ours", "error"]
    assert set(col["E"]) == {"1000.0"} and all("no candidate" in r for r in col["E_reason"])
    block = table[table["shape_id"] == "block"]
    assert list(block["status"]) == ["ok", "ok"]
    assert block["E_reason"].iloc[0].startswith("E 5e+05 Pa fixed")


def test_bad_candidates_fail_the_manifest_before_any_work(tmp_path):
    manifest = _manifest(tmp_path, "  - {id: col, method: M, path: column.vtu, "
                                   "material: {E: [1.0e+3, 0]}}\n")
    result = CliRunner().invoke(app, ["run", str(manifest), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1 and "material: E: expected a positive number" in result.output
    assert not (tmp_path / "out" / "entries").exists()


@pytest.mark.parametrize("key", ["solver", "material_rule"])
def test_the_material_stage_is_recomputed_when_its_settings_change(tmp_path, key):
    manifest = _manifest(tmp_path, "  - {id: block, method: M, path: block.vtu}\n")
    out = tmp_path / "out"
    stages = ["tetrahedralize", "material"]
    run_manifest(load_manifest(manifest), out, load_settings("fast"), RunOptions(selected=stages))
    change = {"solver": {"tol": 1e-7}, "material_rule": {"max_sag": 0.1}}[key]
    again = run_manifest(load_manifest(manifest), out, load_settings("fast", {key: change}),
                         RunOptions(selected=stages))
    assert again.outcomes[0].stages == {"tetrahedralize": "cached", "material": "ok",
                                        "optimize": "not run", "evaluate": "not run"}
