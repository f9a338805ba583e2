"""`physcomp evaluate`: the five metrics of every manifest entry, baseline and ours."""

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from physcomp_cli.common import BreakLockOption, JobsOption, SetsOption, add_command, profile_help
from physcomp_cli.run_cmd import run_with_progress
from pipelines.config import DEFAULT_PROFILE


def run_manifest_path(folder: Path) -> Path:
    """The manifest an earlier run in ``folder`` used (from its run.json or run-shard-*.json)."""
    from physcomp.errors import InputError

    for path in sorted(folder.glob("run*.json")):
        try:
            return Path(json.loads(path.read_text())["manifest"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    raise InputError(folder, "not a run folder (no readable run.json naming its manifest)")


def evaluate(
    source: Annotated[Path, typer.Argument(
        metavar="MANIFEST|RUN", help="Manifest YAML (SPEC section 5), or the run folder of an "
        "earlier `physcomp run` (its manifest is reused).")],
    out: Annotated[Optional[Path], typer.Option(
        "-o", "--out", help="Run folder; the tables and plots are written here (metrics.csv, "
        "metrics.h5, summary.*, ...). Default: RUN.")] = None,
    optimize: Annotated[bool, typer.Option(
        "--optimize", help="Also run the optimize stage where it has no current result (else "
        "'ours' is evaluated only where OUT already holds one).")] = False,
    profile: Annotated[Optional[str], typer.Option(
        "--profile", help=profile_help("the manifest's, else " + DEFAULT_PROFILE))] = None,
    jobs: JobsOption = 1,
    shard: Annotated[Optional[str], typer.Option(
        "--shard", help="I/N: evaluate shard I of N (default: SLURM_ARRAY_TASK_ID/COUNT when "
        "set); merge the shards with `physcomp report`.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute even current results.")] = False,
    sets: SetsOption = None,
    break_lock: BreakLockOption = False,
):
    """Evaluate the entries of MANIFEST into OUT: tetrahedralize where no tet mesh is cached,
    choose each shape's E (the material stage), simulate baseline and ours under gravity,
    write metrics.csv, metrics.h5, the Table-1 summaries, the fracture curves and one picture
    per shape.  Exit code 1 when any entry
    failed (its rows say why)."""
    from physcomp.errors import InputError

    if source.is_dir():
        manifest, out = run_manifest_path(source), out or source
    elif not source.exists():
        raise InputError(source, "no such file or folder")
    elif out is None:
        raise InputError(source, "give the output folder with -o OUT")
    else:
        manifest = source
    stages = ["tetrahedralize", "material"] + (["optimize"] if optimize else []) + ["evaluate"]
    return run_with_progress(manifest, out, profile=profile, sets=sets, shard=shard,
                             selected=stages, jobs=jobs, force=force, break_lock=break_lock)


def register(app: typer.Typer) -> None:
    add_command(app, "evaluate", evaluate)
