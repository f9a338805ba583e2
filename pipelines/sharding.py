"""Shards of a manifest for job arrays: which entries shard I of N runs.

A shard is given as ``I/N`` (0 <= I < N) on the command line, or taken from a
SLURM job array: ``SLURM_ARRAY_TASK_ID`` minus ``SLURM_ARRAY_TASK_MIN`` (so
``--array=1-8`` works as well as ``--array=0-7``) of ``SLURM_ARRAY_TASK_COUNT``.
Entries are dealt round-robin in manifest order, so the partition depends only
on the manifest, covers every entry exactly once, and the shard sizes differ by
at most one.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Mapping, Sequence, TypeVar

from physcomp.errors import ConfigError

T = TypeVar("T")


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count`` (0-based index)."""

    index: int = 0
    count: int = 1

    def __post_init__(self):
        if self.count < 1 or not 0 <= self.index < self.count:
            raise ConfigError(f"shard {self.index}/{self.count}: need 0 <= I < N and N >= 1")

    @property
    def label(self) -> str:
        """``""`` for the whole manifest, else ``"shard-I-of-N"`` (used in file names)."""
        return "" if self.count == 1 else f"shard-{self.index}-of-{self.count}"

    def select(self, items: Sequence[T]) -> list[T]:
        """The items of this shard: every N-th item starting at I, in order."""
        return list(items[self.index::self.count])


def parse_shard(text: str) -> Shard:
    """``"I/N"`` -> Shard; a ConfigError for anything else."""
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", text)
    if not match:
        raise ConfigError(f"--shard {text!r}: expected I/N, e.g. 0/4")
    return Shard(int(match.group(1)), int(match.group(2)))


def shard_from_env(environ: Mapping[str, str] = os.environ) -> Shard | None:
    """The shard of a SLURM array task, or None outside a job array."""
    task_id = environ.get("SLURM_ARRAY_TASK_ID")
    count = environ.get("SLURM_ARRAY_TASK_COUNT")
    if task_id is None or count is None:
        return None
    try:
        index = int(task_id) - int(environ.get("SLURM_ARRAY_TASK_MIN", "0"))
        return Shard(index, int(count))
    except ValueError:
        raise ConfigError(f"SLURM_ARRAY_TASK_ID={task_id!r}, SLURM_ARRAY_TASK_COUNT={count!r}: "
                          "expected integers") from None


def resolve_shard(option: str | None, environ: Mapping[str, str] = os.environ) -> Shard:
    """``--shard`` when given, else the SLURM array task, else the whole manifest."""
    if option:
        return parse_shard(option)
    return shard_from_env(environ) or Shard()
