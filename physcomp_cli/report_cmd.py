"""`physcomp report`: merge run or shard folders into one set of tables and plots."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from physcomp_cli.common import add_command, console


def describe_written(written: dict) -> str:
    """The files a report wrote, with the per-shape images counted rather than listed."""
    names = sorted(n for n in written if not n.startswith("images/"))
    images = len(written) - len(names)
    return ", ".join(names + ([f"images/ ({images} pictures)"] if images else []))


def report(
    folders: Annotated[List[Path], typer.Argument(
        exists=True, file_okay=False, help="Run or shard folders of `physcomp run`.")],
    out: Annotated[Optional[Path], typer.Option(
        "-o", "--out", help="Where to write the tables and plots (default: the first "
        "folder).")] = None,
    manifest: Annotated[Optional[Path], typer.Option(
        "--manifest", exists=True, dir_okay=False, help="The manifest: its entries without a "
        "result get 'not run' rows, order follows it.")] = None,
) -> dict:
    """Merge FOLDERS into metrics.csv, metrics.h5, summary.csv/.md/.tex, the fracture
    curves and images (the merge of shards equals the unsharded run)."""
    from pipelines.manifest import load_manifest
    from pipelines.report import write_report

    dest = out or folders[0]
    written = write_report(folders, dest, load_manifest(manifest) if manifest else None)
    console.print((dest / "summary.md").read_text(), markup=False, soft_wrap=True)
    console.print(f"wrote {describe_written(written)} into {dest}", markup=False,
                  soft_wrap=True)
    return written


def register(app: typer.Typer) -> None:
    add_command(app, "report", report)
