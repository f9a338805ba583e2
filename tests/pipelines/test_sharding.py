"""Shards of a manifest: a deterministic, balanced partition; SLURM array variables."""

from __future__ import annotations

import pytest

from physcomp.errors import ConfigError
from pipelines.sharding import Shard, parse_shard, resolve_shard, shard_from_env


@pytest.mark.parametrize("n_items", [0, 1, 5, 17, 100])
@pytest.mark.parametrize("count", [1, 2, 3, 7])
def test_shards_partition_every_item_exactly_once_and_balanced(n_items, count):
    items = [f"e{i}" for i in range(n_items)]
    parts = [Shard(i, count).select(items) for i in range(count)]
    merged = sorted(x for part in parts for x in part)
    assert merged == sorted(items)                       # every item, exactly once
    assert len(set(merged)) == len(merged)
    sizes = [len(p) for p in parts]
    assert max(sizes) - min(sizes) <= 1                  # balanced
    again = [Shard(i, count).select(list(items)) for i in range(count)]
    assert again == parts                                # deterministic


def test_parse_shard():
    assert parse_shard("1/4") == Shard(1, 4)
    assert parse_shard(" 0 / 1 ") == Shard()
    for bad in ("4/4", "1", "a/b", "-1/2", "0/0"):
        with pytest.raises(ConfigError, match="shard"):
            parse_shard(bad)


def test_slurm_array_variables_give_the_shard():
    env = {"SLURM_ARRAY_TASK_ID": "3", "SLURM_ARRAY_TASK_COUNT": "4"}
    assert shard_from_env(env) == Shard(3, 4)
    # --array=1-4 numbers tasks from 1: the index is relative to SLURM_ARRAY_TASK_MIN.
    assert shard_from_env({**env, "SLURM_ARRAY_TASK_MIN": "1", "SLURM_ARRAY_TASK_ID": "4"}) \
        == Shard(3, 4)
    assert shard_from_env({}) is None
    assert resolve_shard(None, {}) == Shard()
    assert resolve_shard("0/2", env) == Shard(0, 2)    # the option wins
    assert resolve_shard(None, env) == Shard(3, 4)
    with pytest.raises(ConfigError, match="SLURM_ARRAY_TASK_ID"):
        shard_from_env({"SLURM_ARRAY_TASK_ID": "x", "SLURM_ARRAY_TASK_COUNT": "4"})
    with pytest.raises(ConfigError):
        shard_from_env({"SLURM_ARRAY_TASK_ID": "5", "SLURM_ARRAY_TASK_COUNT": "4"})


def test_labels():
    assert Shard().label == ""
    assert Shard(1, 3).label == "shard-1-of-3"
