"""`physcomp evaluate`: the five metrics of every manifest entry, baseline and ours."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from physcomp_cli.common import user_errors
from physcomp_cli.run_cmd import StageProgress, parse_sets, print_outcome


def run_manifest_path(folder: Path) -> Path:
    """The manifest an earlier run in ``folder`` used (from its run.json or run-shard-*.json)."""
    from physcomp.errors import InputError

    for path in sorted(folder.glob("run*.json")):
        try:
            return Path(json.loads(path.read_text())["manifest"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    raise InputError(folder, "not a run folder (no readable run.json naming its manifest)")


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    @user_errors
    def evaluate(
        source: Path = typer.Argument(..., exists=True, readable=True, metavar="MANIFEST|RUN",
                                      help="Manifest YAML (SPEC section 5), or the run folder "
                                      "of an earlier `physcomp run` (its manifest is reused)."),
        out: Optional[Path] = typer.Option(None, "-o", "--out", help="Run folder; the tables "
                                           "and plots are written here (metrics.csv, "
                                           "metrics.h5, summary.*, ...). Default: RUN."),
        optimize: bool = typer.Option(False, "--optimize", help="Also run the optimize stage "
                                      "where it has no current result (else 'ours' is "
                                      "evaluated only where OUT already holds one)."),
        profile: Optional[str] = typer.Option(None, "--profile", help="fast | paper | accurate "
                                              "(default: the manifest's, else paper)."),
        jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Entries in parallel."),
        shard: Optional[str] = typer.Option(None, "--shard", help="I/N: evaluate shard I of N "
                                            "(default: SLURM_ARRAY_TASK_ID/COUNT when set); "
                                            "merge the shards with `physcomp report`."),
        force: bool = typer.Option(False, "--force", help="Recompute even current results."),
        sets: List[str] = typer.Option([], "--set", help="Override a setting: "
                                       "section.field=value (repeatable), e.g. "
                                       "evaluate.image_size=256."),
    ):
        """Evaluate the entries of MANIFEST into OUT: tetrahedralize where no tet mesh is cached,
        simulate baseline and ours under gravity, write metrics.csv, metrics.h5, the Table-1
        summaries, the fracture curves and one picture per shape.  Exit code 1 when any entry
        failed (its rows say why)."""
        from physcomp.errors import InputError
        from physcomp.settings import merge
        from pipelines.config import load_settings
        from pipelines.manifest import load_manifest
        from pipelines.run import STAGES, run_manifest
        from pipelines.sharding import resolve_shard

        if source.is_dir():
            manifest, out = run_manifest_path(source), out or source
        elif out is None:
            raise InputError(source, "give the output folder with -o OUT")
        else:
            manifest = source
        loaded = load_manifest(manifest)
        settings = load_settings(profile or loaded.profile,
                                 merge(loaded.settings_overrides, parse_sets(sets)))
        stages = ["tetrahedralize"] + (["optimize"] if optimize else []) + ["evaluate"]
        the_shard = resolve_shard(shard)
        with StageProgress([s.name for s in STAGES],
                           len(the_shard.select(loaded.entries))) as progress:
            summary = run_manifest(loaded, out, settings, selected=stages, shard=the_shard,
                                   jobs=jobs, force=force, progress=progress)
        print_outcome(summary, out, the_shard)
