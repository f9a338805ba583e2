"""`physcomp report`: merge run or shard folders into one set of tables and plots."""

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from physcomp_cli.common import BreakLockOption, add_command, console, err_console


def describe_written(written: dict) -> str:
    """The files a report wrote, with the per-shape images counted rather than listed."""
    names = sorted(n for n in written if not n.startswith("images/"))
    images = len(written) - len(names)
    plural = "picture" if images == 1 else "pictures"
    return ", ".join(names + ([f"images/ ({images} {plural})"] if images else []))


def report(
    folders: Annotated[List[Path], typer.Argument(
        help="Run or shard folders of `physcomp run`.")],
    out: Annotated[Optional[Path], typer.Option(
        "-o", "--out", help="Where to write the tables and plots (default: the first "
        "folder).")] = None,
    manifest: Annotated[Optional[Path], typer.Option(
        "--manifest", help="The manifest: the tables hold exactly its entries, in its order "
        "(those without a result get 'not run' rows).")] = None,
    break_lock: BreakLockOption = False,
):
    """Merge FOLDERS into metrics.csv, metrics.h5, summary.csv/.md/.tex, the fracture
    curves, images and timings.csv (the merge of shards equals the unsharded run).  Exit
    code 1 when an entry failed or is incomplete (a stage or a row missing: an interrupted
    or partial run), with the entries named."""
    from pipelines.checks import input_file, input_folder, writable_folder
    from pipelines.manifest import load_manifest
    from pipelines.report import write_report

    for folder in folders:
        input_folder(folder)
    loaded = load_manifest(input_file(manifest)) if manifest else None
    dest = writable_folder(out or folders[0])
    result = write_report(folders, dest, loaded, break_lock=break_lock)
    for warning in result.warnings:
        err_console.print(f"warning: {warning}", markup=False, soft_wrap=True)
    console.print((dest / "summary.md").read_text(), markup=False, soft_wrap=True)
    console.print(f"wrote {describe_written(result.written)} into {dest}", markup=False,
                  soft_wrap=True)
    problems = describe_problems(result)
    if problems:
        err_console.print(problems, markup=False, soft_wrap=True)
        raise typer.Exit(1)
    return result


def describe_problems(result) -> str:
    """One line naming the failed and the incomplete entries of a report ("" when none)."""
    failed, incomplete = result.failed, result.incomplete
    bad = sorted(set(failed) | set(incomplete))
    if not bad:
        return ""
    parts = [f"failed: {', '.join(failed)}"] if failed else []
    if incomplete:
        parts.append("incomplete: " + ", ".join(f"{e} (no {', '.join(m)})"
                                                for e, m in incomplete.items()))
    return f"{len(bad)} of {len(result.info['entries'])} entries failed or incomplete; " + \
        "; ".join(parts)


def register(app: typer.Typer) -> None:
    add_command(app, "report", report)
