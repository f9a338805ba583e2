"""Results a run folder can be trusted for (stand-in stages): failed rows fail the entry and
the exit code, a damaged cached file is recomputed with a warning, the tables follow the
manifest being run, an interrupted folder is reported incomplete, timings live in
timings.csv, files follow the umask."""

from __future__ import annotations

import os
import stat

import pandas as pd
import pytest
from typer.testing import CliRunner

from pipeline_standins import STAGES, StandinSettings, write_dataset
from pipelines.manifest import load_manifest
from pipelines.report import write_report
from pipelines.runner import CACHED, FAILED_NOW, RAN, RunOptions, run_manifest
from pipelines.store import Store
from pipelines.tables import METRIC_COLUMNS

NAMES = [s.name for s in STAGES]
TABLES = ("metrics.csv", "summary.csv", "summary.md", "summary.tex", "fracture_curves.csv")


def run(manifest_path, out, settings=StandinSettings(), **kwargs):
    return run_manifest(load_manifest(manifest_path), out, settings, RunOptions(**kwargs),
                        stages=STAGES)


def statuses(summary):
    return {o.entry_id: tuple(o.stages[n] for n in NAMES) for o in summary.outcomes}


@pytest.fixture
def cli(monkeypatch):
    """`physcomp` with the stand-in stages patched in."""
    import pipelines.config
    import pipelines.stages
    from physcomp_cli.app import app

    monkeypatch.setattr(pipelines.stages, "STAGES", STAGES)
    monkeypatch.setattr(pipelines.config, "load_settings",
                        lambda profile=None, overrides=None: StandinSettings(**(overrides or {})))
    runner = CliRunner()
    return lambda *args: runner.invoke(app, [str(a) for a in args])


def test_a_run_whose_rows_all_failed_is_a_failed_run(tmp_path, cli):
    manifest = write_dataset(tmp_path / "data", n=1, bad={0: "failrows"})
    result = cli("run", manifest, "-o", tmp_path / "out")
    assert result.exit_code == 1, result.output
    assert "1 of 1 entries failed: s0" in result.stderr
    assert "evaluate: 2 of 2 rows failed: baseline: static solve did not converge" in \
        result.stderr
    table = pd.read_csv(tmp_path / "out" / "metrics.csv", keep_default_na=False)
    assert set(table["status"]) == {"failed"}
    # The report of the folder says so too; a rerun retries the stage with failed rows.
    rep = cli("report", tmp_path / "out")
    assert rep.exit_code == 1 and rep.stderr.strip() == \
        "1 of 1 entries failed or incomplete; failed: s0"
    again = run(manifest, tmp_path / "out")
    assert statuses(again) == {"s0": (CACHED, CACHED, FAILED_NOW)} and again.failed == ["s0"]


def test_a_damaged_cached_file_is_recomputed_for_its_stage_with_a_warning(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=3)
    out = tmp_path / "out"
    run(manifest, out)
    tables = {name: (out / name).read_bytes() for name in TABLES}
    store = Store(out)
    h5 = store.stage_dir("s1", "evaluate") / "metrics.h5"
    h5.write_bytes(h5.read_bytes()[: h5.stat().st_size // 2])             # truncated
    mesh = store.stage_dir("s2", "tetrahedralize") / "mesh.txt"
    mesh.write_text(mesh.read_text().replace("e+00", "e+01", 1))        # corrupted
    summary = run(manifest, out)
    got = statuses(summary)
    assert got == {"s0": (CACHED,) * 3, "s1": (CACHED, CACHED, RAN),
                   # the recomputed mesh equals the recorded one: downstream stays cached
                   "s2": (RAN, CACHED, CACHED)}
    warnings = {o.entry_id: o.warnings for o in summary.outcomes}
    assert len(warnings["s1"]) == 1 and "metrics.h5 is not the recorded file" in warnings["s1"][0]
    assert "entry s2: tetrahedralize: the cached result is damaged" in warnings["s2"][0]
    assert "recomputing it" in (out / "run.log").read_text()
    assert summary.failed == []
    assert {name: (out / name).read_bytes() for name in TABLES} == tables
    # A missing or stray file is damage too; a report refuses a damaged evaluation.
    (store.stage_dir("s0", "optimize") / "rest.txt").unlink()
    (store.stage_dir("s0", "evaluate") / "stray.txt").write_text("x")
    from physcomp.errors import InputError

    with pytest.raises(InputError, match="stray.txt was not written by the stage"):
        write_report([out], tmp_path / "rep")
    got = statuses(run(manifest, out))
    assert got["s0"] == (CACHED, RAN, RAN)


def test_the_tables_follow_the_manifest_being_run(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=4)
    out = tmp_path / "out"
    run(manifest, out)
    assert (out / "images" / "s3.png").is_file()
    lines = manifest.read_text().splitlines()
    cut = lines.index("  - id: s3")
    manifest.write_text("\n".join(lines[:cut] + lines[cut + 3:]) + "\n")   # s3 removed
    summary = run(manifest, out)
    assert sorted(statuses(summary)) == ["s0", "s1", "s2"]
    table = pd.read_csv(out / "metrics.csv")
    assert sorted(set(table["shape_id"])) == ["s0", "s1", "s2"]
    summary_table = pd.read_csv(out / "summary.csv")        # s3 was method A's second shape
    assert summary_table.set_index(["method", "variant"]).loc[("A", "baseline"), "n_ok"] == 1
    assert summary_table["n_ok"].sum() == 6
    from pipelines.tables import read_metrics_h5

    assert set(read_metrics_h5(out / "metrics.h5").frame["shape_id"]) == {"s0", "s1", "s2"}
    assert sorted(p.name for p in (out / "images").iterdir()) == ["s0.png", "s1.png", "s2.png"]
    assert set(pd.read_csv(out / "timings.csv")["entry_id"]) == {"s0", "s1", "s2"}
    assert (out / "entries" / "s3").is_dir()                  # its results may stay
    # The same tables as a fresh run of the shortened manifest.
    run(manifest, tmp_path / "fresh")
    for name in TABLES:
        assert (out / name).read_bytes() == (tmp_path / "fresh" / name).read_bytes(), name


def test_report_without_manifest_names_incomplete_entries(tmp_path, cli):
    manifest = write_dataset(tmp_path / "data", n=3)
    out = tmp_path / "out"
    run(manifest, out)
    store = Store(out)
    # s1 as a killed run leaves it (no evaluate record), s2 evaluated without optimize.
    store.record_path("s1", "evaluate").unlink()
    store.record_path("s1", "optimize").unlink()
    run(manifest, tmp_path / "partial", selected=["tetrahedralize", "evaluate"])
    result = write_report([out], tmp_path / "rep")
    assert result.incomplete == {"s1": ["optimize", "evaluate"]}
    table = pd.read_csv(tmp_path / "rep" / "metrics.csv", keep_default_na=False)
    s1 = table[table["shape_id"] == "s1"]
    assert set(s1["status"]) == {"failed"} and set(s1["error"]) == \
        {"not run (no result in the folders)"}
    rep = cli("report", tmp_path / "partial")
    assert rep.exit_code == 1
    assert rep.stderr.strip() == ("3 of 3 entries failed or incomplete; incomplete: "
                                  "s0 (no optimize, row ours), s1 (no optimize, row ours), "
                                  "s2 (no optimize, row ours)")
    assert cli("report", out, "-o", tmp_path / "rep2").stderr.strip() == \
        "1 of 3 entries failed or incomplete; failed: s1; incomplete: s1 (no optimize, evaluate)"


def test_timings_leave_the_metric_tables_for_timings_csv(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=2)
    out = tmp_path / "out"
    run(manifest, out)
    assert "wall_s" not in METRIC_COLUMNS
    assert "wall_s" not in pd.read_csv(out / "metrics.csv").columns
    timings = pd.read_csv(out / "timings.csv")
    assert list(timings.columns) == ["entry_id", "method", "stage", "status", "wall_s", "cpu_s",
                                     "iterations", "newton_iterations", "n_tets", "mesher",
                                     "finished_at"]
    assert list(zip(timings["entry_id"], timings["stage"])) == \
        [(e, s) for e in ("s0", "s1") for s in NAMES]
    assert (timings["wall_s"] >= 0).all() and (timings["cpu_s"] >= 0).all()
    # A shard writes its own; the report of the shards merges them.
    from pipelines.sharding import Shard

    for i in range(2):
        run(manifest, tmp_path / "sh", shard=Shard(i, 2))
    assert set(pd.read_csv(tmp_path / "sh" / "timings-shard-1-of-2.csv")["entry_id"]) == {"s1"}
    write_report([tmp_path / "sh"], tmp_path / "sh")
    assert len(pd.read_csv(tmp_path / "sh" / "timings.csv")) == 6


@pytest.mark.parametrize("umask, file_mode, dir_mode", [(0o022, 0o644, 0o755),
                                                        (0o002, 0o664, 0o775)])
def test_files_and_folders_follow_the_umask(tmp_path, umask, file_mode, dir_mode):
    manifest = write_dataset(tmp_path / "data", n=2)
    out = tmp_path / "out"
    previous = os.umask(umask)
    try:
        run(manifest, out)
        write_report([out], tmp_path / "rep")
    finally:
        os.umask(previous)
    paths = [out, *out.rglob("*"), *(tmp_path / "rep").rglob("*")]
    modes = {p: stat.S_IMODE(p.stat().st_mode) for p in paths}
    files = {p for p in paths if p.is_file()}
    assert {p for p in files if modes[p] != file_mode} == set()
    assert {p for p in paths if p.is_dir() and modes[p] != dir_mode} == set()
    assert {"metrics.h5", "fracture_curves.png", "run.log", "metrics.csv", "mesh.txt",
            "tetrahedralize.json"} <= {p.name for p in files}


def test_a_bad_target_image_fails_the_entry_before_any_stage_works(tmp_path):
    """The real stages: the picture is read before meshing and optimizing, not after."""
    from physcomp.mesh.io import write_vtu
    from physcomp.mesh.tetmesh import box_mesh
    from pipelines.config import load_settings
    from pipelines.runner import BLOCKED

    write_vtu(tmp_path / "box.vtu", box_mesh())
    (tmp_path / "adir").mkdir()
    (tmp_path / "m.yaml").write_text(
        "entries:\n  - {id: gone, method: M, path: box.vtu, image: gone.png}\n"
        "  - {id: folder, method: M, path: box.vtu, image: adir}\n")
    summary = run_manifest(load_manifest(tmp_path / "m.yaml"), tmp_path / "out",
                           load_settings("fast"))
    assert {o.entry_id: tuple(o.stages.values()) for o in summary.outcomes} == \
        {e: (BLOCKED, BLOCKED, BLOCKED, FAILED_NOW) for e in ("gone", "folder")}
    store = Store(tmp_path / "out")
    assert store.load("gone", "optimize") is None and store.load("gone", "tetrahedralize") is None
    assert store.load("gone", "evaluate").error == \
        f"evaluate: {tmp_path / 'gone.png'}: target image: no such file"
    assert store.load("folder", "evaluate").error.endswith("adir: target image: is a "
                                                           "directory, not a file")
    table = pd.read_csv(tmp_path / "out" / "metrics.csv", keep_default_na=False)
    assert set(table["status"]) == {"failed"} and len(table) == 4
