"""The run machinery with stand-in stages: records, caching, resume after a kill, failure
isolation, and the loky and Dask backends giving the same tables as a sequential run."""

from __future__ import annotations

import dataclasses
import signal

import numpy as np
import pytest

from pipeline_standins import STAGES, StandinSettings, standin_process, wait_for, write_dataset
from pipelines.manifest import load_manifest
from pipelines.runner import (BLOCKED, CACHED, FAILED_NOW, NOT_SELECTED, RAN, RunOptions,
                              run_manifest)
from pipelines.store import Store

NAMES = [s.name for s in STAGES]


def run(manifest_path, out, settings=StandinSettings(), **kwargs):
    return run_manifest(load_manifest(manifest_path), out, settings, RunOptions(**kwargs),
                        stages=STAGES)


def statuses(summary):
    return {o.entry_id: tuple(o.stages[n] for n in NAMES) for o in summary.outcomes}


def finish_times(out):
    return {(r.entry_id, r.stage): r.finished_at for r in Store(out).records()}


def test_run_records_every_stage_and_writes_the_report(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=4)
    summary = run(manifest, tmp_path / "out")
    assert summary.failed == []
    assert set(statuses(summary).values()) == {(RAN, RAN, RAN)}
    store = Store(tmp_path / "out")
    records = list(store.records())
    assert len(records) == 4 * 3 and all(r.ok and len(r.key) == 64 for r in records)
    rec = store.load("s1", "tetrahedralize")
    assert rec.inputs["settings"] == {"scale": 2.0, "limits": {}}
    assert rec.inputs["entry"]["path"]["sha256"]            # the input file enters by content
    assert (store.stage_dir("s1", "tetrahedralize") / "mesh.txt").is_file()
    # Nothing temporary is left behind.
    assert not list((tmp_path / "out").rglob("*.tmp"))
    for name in ("metrics.csv", "metrics.h5", "summary.csv", "summary.md", "summary.tex",
                 "fracture_curves.png", "run.log", "run.json", "report.json"):
        assert (tmp_path / "out" / name).is_file(), name
    log = (tmp_path / "out" / "run.log").read_text()
    assert "entry s3: tetrahedralize ok" in log and "done: 4 entries, 0 failed" in log


def test_rerun_skips_finished_work_and_recomputes_what_changed(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=3)
    out = tmp_path / "out"
    run(manifest, out)
    before = finish_times(out)
    again = run(manifest, out)
    assert set(statuses(again).values()) == {(CACHED, CACHED, CACHED)}
    assert finish_times(out) == before

    # A setting of one stage recomputes that stage and, through its output digest, the
    # stages downstream of it; a setting of the first stage recomputes everything.
    assert set(statuses(run(manifest, out, StandinSettings(offset=5.0))).values()) == \
        {(CACHED, RAN, RAN)}
    assert set(statuses(run(manifest, out, StandinSettings(scale=3.0))).values()) == \
        {(RAN, RAN, RAN)}
    # A changed input file recomputes its entry only.
    np.savetxt(tmp_path / "data" / "shape1.txt", [7.0, 8.0])
    changed = statuses(run(manifest, out, StandinSettings(scale=3.0)))
    assert changed == {"s0": (CACHED,) * 3, "s1": (RAN,) * 3, "s2": (CACHED,) * 3}
    # Settings of how, not what, a stage computes (threads, time limits) keep the cache.
    assert set(statuses(run(manifest, out, StandinSettings(scale=3.0, limits={"threads": 8})))
               .values()) == {(CACHED, CACHED, CACHED)}
    # --force recomputes everything with the same keys.
    forced = run(manifest, out, StandinSettings(scale=3.0), force=True)
    assert set(statuses(forced).values()) == {(RAN, RAN, RAN)}


def test_stage_selection_reuses_current_results(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=2)
    out = tmp_path / "out"
    first = run(manifest, out, selected=["tetrahedralize"])
    assert set(statuses(first).values()) == {(RAN, NOT_SELECTED, NOT_SELECTED)}
    assert first.report is None and not (out / "metrics.csv").exists()
    # evaluate alone: optimize has no result, so the ours variant is absent, not an error.
    ev = run(manifest, out, selected=["evaluate"])
    assert set(statuses(ev).values()) == {(CACHED, NOT_SELECTED, RAN)}
    full = run(manifest, out)
    assert set(statuses(full).values()) == {(CACHED, RAN, RAN)}


def test_bad_entries_fail_alone_with_stage_and_error(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=5,
                             bad={1: "missing", 2: "corrupt", 3: "negative"})
    out = tmp_path / "out"
    summary = run(manifest, out)
    assert summary.failed == ["s1", "s2", "s3"]
    got = statuses(summary)
    assert got["s0"] == got["s4"] == (RAN, RAN, RAN)
    assert got["s1"] == got["s2"] == (FAILED_NOW, BLOCKED, BLOCKED)
    # evaluate still measures the baseline; its failed ours row fails the stage and the entry
    assert got["s3"] == (RAN, FAILED_NOW, FAILED_NOW)
    outcome = {o.entry_id: o for o in summary.outcomes}["s3"]
    assert outcome.errors["evaluate"] == ("evaluate: 1 of 2 rows failed: ours: optimize: "
                                          "ValueError: negative values do not optimize")
    store = Store(out)
    assert store.load("s3", "evaluate").ok              # its good baseline row is kept
    missing = store.load("s1", "tetrahedralize")
    assert missing.status == "failed" and "shape1.txt: no such file" in missing.error
    corrupt = store.load("s2", "tetrahedralize")
    assert corrupt.error == f"tetrahedralize: {tmp_path / 'data' / 'shape2.txt'}: " \
                            "not a list of numbers (corrupt mesh)"
    assert corrupt.traceback == ""            # a user-facing error: its message says it all
    assert store.load("s2", "evaluate").error == corrupt.error      # blocked with the cause
    neg = store.load("s3", "optimize")
    assert neg.error == "optimize: ValueError: negative values do not optimize"
    assert "Traceback" in neg.traceback       # an unexpected error keeps its traceback
    import pandas as pd

    table = pd.read_csv(out / "metrics.csv", keep_default_na=False)
    assert len(table) == 10
    by = table.set_index(["shape_id", "variant"])
    assert by.loc[("s2", "baseline"), "status"] == "failed"
    assert by.loc[("s2", "ours"), "error"] == corrupt.error
    assert by.loc[("s3", "baseline"), "status"] == "ok"
    assert by.loc[("s3", "ours"), "error"] == neg.error
    assert by.loc[("s0", "ours"), "status"] == "ok"
    log = (out / "run.log").read_text()
    assert "done: 5 entries, 3 failed" in log and "ValueError: negative values" in log

    # Fixing the file and re-running retries only the failed work.
    np.savetxt(tmp_path / "data" / "shape1.txt", [1.0, 2.0])
    retry = statuses(run(manifest, out))
    assert retry["s0"] == (CACHED,) * 3 and retry["s1"] == (RAN,) * 3


def test_killed_run_resumes_without_recomputing_finished_entries(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=5)
    out = tmp_path / "out"
    proc = standin_process(manifest, out, 0.3)
    try:
        wait_for(Store(out).record_path("s0", "evaluate"), proc)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finished = {k: v for k, v in finish_times(out).items()}
    done_entries = {e for (e, stage) in finished if stage == "evaluate"}
    assert "s0" in done_entries and len(done_entries) < 5      # killed mid-way
    assert not (out / "metrics.csv").exists()

    resumed = run(manifest, out)
    got = statuses(resumed)
    for entry in done_entries:
        assert got[entry] == (CACHED,) * 3
    assert any(RAN in s for s in got.values())
    after = finish_times(out)
    assert all(after[k] == v for k, v in finished.items() if k[0] in done_entries)
    # The resumed run ends with the same tables as one that was never interrupted.
    reference = run(manifest, tmp_path / "reference")
    for name in ("metrics.csv", "summary.csv", "fracture_curves.csv"):
        assert (out / name).read_text() == (tmp_path / "reference" / name).read_text()
    assert reference.failed == resumed.failed == []


def test_loky_processes_give_the_same_tables(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=4)
    run(manifest, tmp_path / "seq")
    par = run(manifest, tmp_path / "par", jobs=2)
    assert par.failed == []
    for name in ("metrics.csv", "summary.csv"):
        assert (tmp_path / "par" / name).read_text() == (tmp_path / "seq" / name).read_text()


def test_a_dying_worker_is_a_clear_error_and_the_run_resumes(tmp_path):
    from physcomp.errors import PhyscompError

    manifest = write_dataset(tmp_path / "data", n=4, bad={3: "crash"})
    with pytest.raises(PhyscompError, match="worker process died.*rerun to resume"):
        run(manifest, tmp_path / "out", jobs=2)
    (tmp_path / "data" / "shape3.txt").write_text("1\n2\n")
    resumed = statuses(run(manifest, tmp_path / "out"))
    assert resumed["s3"] == (RAN,) * 3
    assert any(s == (CACHED,) * 3 for s in resumed.values())     # finished work was kept


def test_dask_backend_on_a_local_cluster_gives_the_same_metrics(tmp_path):
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("threadpoolctl")
    manifest = write_dataset(tmp_path / "data", n=4, bad={2: "corrupt"})
    local = run(manifest, tmp_path / "local")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run(manifest, tmp_path / "dask", backend="dask",
                     scheduler=cluster.scheduler_address)
    assert statuses(remote) == statuses(local)
    for name in ("metrics.csv", "summary.csv"):
        assert (tmp_path / "dask" / name).read_text() == (tmp_path / "local" / name).read_text()


def test_backend_errors_are_config_errors(tmp_path):
    from physcomp.errors import ConfigError

    manifest = write_dataset(tmp_path / "data", n=2)
    with pytest.raises(ConfigError, match="--scheduler"):
        run(manifest, tmp_path / "o", backend="dask")
    with pytest.raises(ConfigError, match="--backend"):
        run(manifest, tmp_path / "o", backend="mpi")
    with pytest.raises(ConfigError, match="--stages"):
        run(manifest, tmp_path / "o", selected=["mesh"])


def test_store_commit_replaces_old_results_atomically(tmp_path):
    from pipelines.store import OK, StageRecord

    store = Store(tmp_path)
    for text in ("first", "second"):
        with store.workdir("e", "s") as tmp:
            (tmp / "f.txt").write_text(text)
            rec = store.commit(StageRecord("e", "s", OK, "k"), tmp)
    assert (store.stage_dir("e", "s") / "f.txt").read_text() == "second"
    assert store.load("e", "s") == rec and rec.digest
    assert sorted(p.name for p in store.entry_dir("e").iterdir()) == ["s", "s.json"]
    # A corrupt record (e.g. a foreign file) counts as no record.
    store.record_path("e", "s").write_text("{not json")
    assert store.load("e", "s") is None
    assert dataclasses.asdict(rec)["status"] == "ok"


def test_cli_run_and_report_exit_codes_and_outputs(tmp_path, monkeypatch):
    """`physcomp run` / `physcomp report` with the stand-in stages patched in."""
    from typer.testing import CliRunner

    import pipelines.config
    import pipelines.stages
    from physcomp_cli.app import app

    monkeypatch.setattr(pipelines.stages, "STAGES", STAGES)
    monkeypatch.setattr(pipelines.config, "load_settings",
                        lambda profile=None, overrides=None: StandinSettings(**(overrides or {})))
    manifest = write_dataset(tmp_path / "data", n=4, bad={3: "corrupt"})
    runner = CliRunner()
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(manifest), "-o", str(out), "--set", "scale=3"])
    assert result.exit_code == 1, result.output          # one entry failed
    assert "1 of 4 entries failed: s3" in result.output
    assert "| A | baseline |" in result.output             # the summary table is printed
    assert Store(out).load("s0", "tetrahedralize").inputs["settings"]["scale"] == 3
    for i in range(2):
        shard = runner.invoke(app, ["run", str(manifest), "-o", str(tmp_path / "sh"),
                                    "--shard", f"{i}/2", "--set", "scale=3"])
        assert shard.exit_code == (1 if i == 1 else 0), shard.output
    rep = runner.invoke(app, ["report", str(tmp_path / "sh"), "-o", str(tmp_path / "rep")])
    assert rep.exit_code == 1, rep.output                 # the report holds s3's failed rows
    assert rep.stderr.strip() == "1 of 4 entries failed or incomplete; failed: s3"
    assert (tmp_path / "rep" / "summary.csv").read_text() == (out / "summary.csv").read_text()
    bad = runner.invoke(app, ["run", str(manifest), "-o", str(out), "--shard", "2/2"])
    assert bad.exit_code == 1 and "shard 2/2" in bad.output


def test_dispatch_order_starts_the_largest_inputs_first(tmp_path):
    from types import SimpleNamespace

    from pipelines.runner import dispatch_order

    entries = []
    for name, size in (("small", 10), ("large", 1000), ("medium", 100)):
        path = tmp_path / f"{name}.obj"
        path.write_bytes(b"v" * size)
        entries.append(SimpleNamespace(id=name, path=path))
    entries.append(SimpleNamespace(id="missing", path=tmp_path / "missing.obj"))
    assert [e.id for e in dispatch_order(entries)] == ["large", "medium", "small", "missing"]
