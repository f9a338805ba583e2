"""`physcomp run`: all three stages over a manifest, resumable, in parallel or as a job-array shard."""

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from physcomp_cli.common import (BreakLockOption, JobsOption, SetsOption, add_command, console,
                                 compile_note, err_console, parse_sets, profile_help)
from physcomp_cli.report_cmd import describe_written
from pipelines.backends import BACKENDS
from pipelines.config import DEFAULT_PROFILE
from pipelines.stages import STAGES


class StageProgress:
    """Rich progress bars: entries done with an ETA (its label followed by ``note``, e.g.
    :func:`~physcomp_cli.common.compile_note`), and per stage the counts of each outcome."""

    def __init__(self, stage_names, total: int, note: str = ""):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=err_console.console, transient=False)
        self.entries = self.progress.add_task(f"entries: {note}" if note else "entries",
                                              total=total)
        self.counts = {name: {} for name in stage_names}
        self.tasks = {name: self.progress.add_task(name, total=total) for name in stage_names}

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, kind, value, trace):
        if kind is None:
            return self.progress.__exit__(kind, value, trace)
        # An error ends the run: leave its one line to read, not the bars (nor the blank
        # line Progress.stop adds on a non-terminal).
        self.progress.live.transient = True
        self.progress.live.stop()
        return False

    def __call__(self, outcome) -> None:
        for name, status in outcome.stages.items():
            counts = self.counts[name]
            counts[status] = counts.get(status, 0) + 1
            text = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
            self.progress.update(self.tasks[name], advance=1, description=f"{name:<15} {text}")
        self.progress.update(self.entries, advance=1, description="entries")
        console = self.progress.console
        if not console.is_terminal:     # cluster logs: one line per entry instead of live bars
            done = int(self.progress.tasks[self.entries].completed)
            stages = ", ".join(f"{n} {s}" for n, s in outcome.stages.items())
            console.print(f"[{done}/{self.progress.tasks[self.entries].total}] "
                          f"{outcome.entry_id}: {stages}", markup=False, soft_wrap=True)
        for error in dict.fromkeys(outcome.errors.values()):    # a blocked stage repeats its cause
            console.print(f"{outcome.entry_id}: {error}", markup=False, soft_wrap=True)
        for warning in outcome.warnings:
            console.print(f"warning: {warning}", markup=False, soft_wrap=True)


def run(
    manifest: Annotated[Path, typer.Argument(help="Manifest YAML (see docs/pipeline.md).")],
    out: Annotated[Path, typer.Option(
        "-o", "--out", help="Run folder (created; reused to resume: finished stages are "
        "skipped).")],
    stages: Annotated[Optional[str], typer.Option(
        "--stages", help="Comma-separated subset of the stages "
        f"{','.join(s.name for s in STAGES)} (default: all).")] = None,
    profile: Annotated[Optional[str], typer.Option(
        "--profile", help=profile_help("the manifest's, else " + DEFAULT_PROFILE))] = None,
    jobs: JobsOption = 1,
    shard: Annotated[Optional[str], typer.Option(
        "--shard", help="I/N: run shard I of N (default: SLURM_ARRAY_TASK_ID/COUNT when "
        "set).")] = None,
    backend: Annotated[str, typer.Option(
        "--backend", help=f"{' | '.join(BACKENDS)}: local processes or a dask.distributed "
        "cluster.")] = BACKENDS[0],
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", help="Address of a dask.distributed scheduler (--backend dask).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute even current results.")] = False,
    sets: SetsOption = None,
    break_lock: BreakLockOption = False,
):
    """Tetrahedralize, optimize and evaluate every entry of MANIFEST into OUT, then write
    the tables and plots.  Exit code 1 when any entry failed or has a failed row (see
    OUT/run.log); OUT is locked while the run lasts (a second writer is refused)."""
    selected = [s.strip() for s in stages.split(",") if s.strip()] if stages else None
    return run_with_progress(manifest, out, profile=profile, sets=sets, shard=shard,
                             selected=selected, jobs=jobs, backend=backend,
                             scheduler=scheduler, force=force, break_lock=break_lock)


def run_with_progress(manifest: Path, out: Path, *, profile: str | None,
                      sets: List[str] | None, shard: str | None, **options):
    """``physcomp run`` and ``physcomp evaluate``: the manifest's settings (the profile, the
    manifest's defaults, ``--set``), its shard run with progress bars, the outcome printed;
    exit code 1 when an entry failed.  Returns the :class:`pipelines.runner.RunSummary`."""
    from pipelines.backends import check_backend
    from pipelines.checks import input_file, weight_warnings, writable_folder
    from pipelines.manifest import load_manifest
    from pipelines.runner import RunOptions, run_manifest, run_settings
    from pipelines.stages import STAGES as stages   # read when called: the tests swap them
    from pipelines.sharding import resolve_shard

    loaded = load_manifest(input_file(manifest))
    settings = run_settings(loaded, profile, parse_sets(sets))
    the_shard = resolve_shard(shard)
    check_backend(options.get("backend", "loky"), options.get("jobs", 1),
                  options.get("scheduler"))
    writable_folder(out)
    notes = weight_warnings(the_shard.select(loaded.entries), settings.size_m,
                            settings.material_rule.max_sag)
    for note in notes:
        err_console.print(f"warning: {note}", markup=False, soft_wrap=True)
    with StageProgress([s.name for s in stages], len(the_shard.select(loaded.entries)),
                       compile_note()) as bars:
        summary = run_manifest(loaded, out, settings,
                               RunOptions(shard=the_shard, notes=tuple(notes), **options),
                               progress=bars)
    print_outcome(summary, out, the_shard)
    return summary


def print_outcome(summary, out, the_shard) -> None:
    """The table (or the shard's next step) and the failures of a run; exit 1 if any failed."""
    for warning in summary.warnings:
        err_console.print(f"warning: {warning}", markup=False, soft_wrap=True)
    if summary.report:
        console.print((out / "summary.md").read_text(), markup=False, soft_wrap=True)
        console.print(f"wrote {describe_written(summary.report.written)} into {out}",
                      markup=False, soft_wrap=True)
    elif the_shard.count > 1:
        console.print(f"shard {the_shard.index}/{the_shard.count} done; after all shards: "
                      f"physcomp report {out} ...", markup=False)
    if summary.failed:
        err_console.print(f"{len(summary.failed)} of {len(summary.outcomes)} entries failed: "
                          f"{', '.join(summary.failed)} (details in {summary.log_path})",
                          markup=False, soft_wrap=True)
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    add_command(app, "run", run)
