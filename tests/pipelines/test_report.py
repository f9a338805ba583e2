"""`physcomp report`: merging shard folders gives exactly the tables of the unsharded run."""

from __future__ import annotations

import pandas as pd
import pytest

from physcomp.errors import ConfigError, InputError
from pipeline_standins import STAGES, StandinSettings, write_dataset
from pipelines.manifest import load_manifest
from pipelines.report import write_report
from pipelines.runner import RunOptions, run_manifest
from pipelines.sharding import Shard
from pipelines.tables import read_metrics_h5

TABLES = ("metrics.csv", "summary.csv", "summary.md", "summary.tex", "fracture_curves.csv")


def run(manifest, out, settings=StandinSettings(), **kwargs):
    return run_manifest(load_manifest(manifest), out, settings, RunOptions(**kwargs),
                        stages=STAGES)


@pytest.mark.parametrize("layout", ["separate", "shared"])
def test_report_of_shards_equals_the_unsharded_run(tmp_path, layout):
    manifest = write_dataset(tmp_path / "data", n=7, bad={4: "corrupt", 5: "negative"})
    whole = run(manifest, tmp_path / "whole")
    assert whole.report is not None
    folders = []
    for i in range(3):
        folder = tmp_path / (f"shard{i}" if layout == "separate" else "shards")
        summary = run(manifest, folder, shard=Shard(i, 3))
        assert summary.report is None              # a shard leaves the report to `report`
        assert (folder / f"run-shard-{i}-of-3.log").is_file()
        folders.append(folder)
    write_report(folders, tmp_path / "merged")
    for name in TABLES:
        assert (tmp_path / "merged" / name).read_text() == \
            (tmp_path / "whole" / name).read_text(), name
    merged = read_metrics_h5(tmp_path / "merged" / "metrics.h5")
    alone = read_metrics_h5(tmp_path / "whole" / "metrics.h5")
    pd.testing.assert_frame_equal(merged.frame, alone.frame)
    assert merged.arrays.keys() == alone.arrays.keys()


def test_report_names_entries_that_did_not_run(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=4)
    run(manifest, tmp_path / "shard0", shard=Shard(0, 2))      # shard 1 never ran
    write_report([tmp_path / "shard0"], tmp_path / "rep", manifest=load_manifest(manifest))
    table = pd.read_csv(tmp_path / "rep" / "metrics.csv", keep_default_na=False)
    assert list(dict.fromkeys(table["shape_id"])) == ["s0", "s1", "s2", "s3"]
    missing = table[table["shape_id"].isin(["s1", "s3"])]
    assert set(missing["status"]) == {"failed"}
    assert set(missing["error"]) == {"not run (no result in the folders)"}
    assert table[table["shape_id"] == "s0"]["status"].tolist() == ["ok", "ok"]


def test_conflicting_results_and_foreign_folders_are_refused(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=2)
    run(manifest, tmp_path / "a")
    run(manifest, tmp_path / "b", StandinSettings(scale=5.0))
    with pytest.raises(ConfigError, match="entry 's0' has different results"):
        write_report([tmp_path / "a", tmp_path / "b"], tmp_path / "rep")
    # The same folder twice, or a copy with identical results, is fine.
    write_report([tmp_path / "a", tmp_path / "a"], tmp_path / "rep")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a physcomp run folder"):
        write_report([tmp_path / "empty"], tmp_path / "rep")
