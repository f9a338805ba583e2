"""`physcomp run`: all three stages over a manifest, resumable, in parallel or as a job-array shard."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from physcomp_cli.common import console, err_console, user_errors
from physcomp_cli.report_cmd import describe_written


def _value(text: str):
    """A number when ``text`` is one (also ``1e-8``, which YAML 1.1 reads as a string), else
    the YAML value (true, null, [1, 2], a string)."""
    import yaml

    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return yaml.safe_load(text)


def parse_sets(items: List[str]) -> dict:
    """``section.field=value`` strings -> nested overrides."""
    from physcomp.errors import ConfigError
    from physcomp.settings import merge

    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected section.field=value, e.g. solver.tol=1e-8")
        nested: dict = {}
        node = nested
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = _value(value.strip())
        out = merge(out, nested)
    return out


class StageProgress:
    """Rich progress bars: entries done with an ETA, and per stage the counts of each outcome."""

    def __init__(self, stage_names, total: int):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=err_console, transient=False)
        self.entries = self.progress.add_task("entries", total=total)
        self.counts = {name: {} for name in stage_names}
        self.tasks = {name: self.progress.add_task(name, total=total) for name in stage_names}

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        return self.progress.__exit__(*exc)

    def __call__(self, outcome) -> None:
        for name, status in outcome.stages.items():
            counts = self.counts[name]
            counts[status] = counts.get(status, 0) + 1
            text = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
            self.progress.update(self.tasks[name], advance=1, description=f"{name:<15} {text}")
        self.progress.advance(self.entries)
        console = self.progress.console
        if not console.is_terminal:     # cluster logs: one line per entry instead of live bars
            done = int(self.progress.tasks[self.entries].completed)
            stages = ", ".join(f"{n} {s}" for n, s in outcome.stages.items())
            console.print(f"[{done}/{self.progress.tasks[self.entries].total}] "
                          f"{outcome.entry_id}: {stages}", markup=False, soft_wrap=True)
        for error in dict.fromkeys(outcome.errors.values()):    # a blocked stage repeats its cause
            console.print(f"{outcome.entry_id}: {error}", markup=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    @app.command("run")
    @user_errors
    def run(
        manifest: Path = typer.Argument(..., exists=True, dir_okay=False, readable=True,
                                        help="Manifest YAML (see docs/pipeline.md)."),
        out: Path = typer.Option(..., "-o", "--out", help="Run folder (created; reused to "
                                 "resume: finished stages are skipped)."),
        stages: Optional[str] = typer.Option(None, "--stages", help="Comma-separated subset of "
                                             "tetrahedralize,optimize,evaluate (default: all)."),
        profile: Optional[str] = typer.Option(None, "--profile", help="fast | paper | accurate "
                                              "(default: the manifest's, else paper)."),
        jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Entries in parallel (local "
                                 "processes; BLAS threads are split among them)."),
        shard: Optional[str] = typer.Option(None, "--shard", help="I/N: run shard I of N "
                                            "(default: SLURM_ARRAY_TASK_ID/COUNT when set)."),
        backend: str = typer.Option("loky", "--backend", help="loky (local processes) | dask."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address of a "
                                                "dask.distributed scheduler (--backend dask)."),
        force: bool = typer.Option(False, "--force", help="Recompute even current results."),
        sets: List[str] = typer.Option([], "--set", help="Override a setting: "
                                       "section.field=value (repeatable), e.g. solver.tol=1e-8."),
    ):
        """Tetrahedralize, optimize and evaluate every entry of MANIFEST into OUT, then write
        the tables and plots.  Exit code 1 when any entry failed (see OUT/run.log)."""
        from physcomp.settings import merge
        from pipelines.config import load_settings
        from pipelines.manifest import load_manifest
        from pipelines.run import STAGES, run_manifest
        from pipelines.sharding import resolve_shard

        loaded = load_manifest(manifest)
        settings = load_settings(profile or loaded.profile,
                                 merge(loaded.settings_overrides, parse_sets(sets)))
        selected = [s.strip() for s in stages.split(",") if s.strip()] if stages else None
        the_shard = resolve_shard(shard)
        names = [s.name for s in STAGES]
        with StageProgress(names, len(the_shard.select(loaded.entries))) as progress:
            summary = run_manifest(loaded, out, settings, selected=selected, shard=the_shard,
                                   jobs=jobs, backend=backend, scheduler=scheduler, force=force,
                                   progress=progress)
        print_outcome(summary, out, the_shard)


def print_outcome(summary, out, the_shard) -> None:
    """The table (or the shard's next step) and the failures of a run; exit 1 if any failed."""
    if summary.report:
        console.print((out / "summary.md").read_text(), markup=False, soft_wrap=True)
        console.print(f"wrote {describe_written(summary.report)} into {out}", markup=False,
                      soft_wrap=True)
    elif the_shard.count > 1:
        console.print(f"shard {the_shard.index}/{the_shard.count} done; after all shards: "
                      f"physcomp report {out} ...", markup=False)
    if summary.failed:
        err_console.print(f"{len(summary.failed)} of {len(summary.outcomes)} entries failed: "
                          f"{', '.join(summary.failed)} (details in {summary.log_path})",
                          markup=False, soft_wrap=True)
        raise typer.Exit(1)
