"""`physcomp tradeoff MESH... -o OUT`: speed versus accuracy over a grid of settings."""

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from physcomp.settings import field_default, field_docs, format_value
from physcomp_cli.common import (PhysicalOptions, add_command, console, err_console, parse_sets,
                                 physical_options, working)
from pipelines.manifest import TASKS
from pipelines.tradeoff_settings import KNOBS, TradeoffSettings

#: Columns of the printed table: (tradeoff.csv column, header, number format).
SHOWN = (("n_tets", "tets", "d"), ("total_s", "time s", ".3g"), ("speedup", "speedup", ".3g"),
         ("baseline_shape_err_m", "base shape m", ".2e"), ("ours_shape_err_m", "shape m", ".2e"),
         ("ours_stress_rel_err", "stress rel", ".2e"),
         ("ours_image_l1_err", "image L1", ".2e"), ("ours_stand_agree", "stand", "d"),
         ("opt_rms_m", "opt RMS m", ".2e"))


def _items(text: str, convert, option: str) -> tuple:
    from physcomp.errors import ConfigError

    try:
        return tuple(convert(v.strip()) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"{option}: expected a comma-separated list, got {text!r}") from None


def format_table(frame) -> str:
    """The tradeoff table as plain text: one line per (mesh, setting), its errors against the
    reference (the baseline's static shape, then the ours variant's metrics)."""
    import pandas as pd

    def cell(value, fmt):
        if value is None or (not isinstance(value, str) and pd.isna(value)):
            return "-"
        return format(int(value) if fmt == "d" else float(value), fmt)

    rows = []
    for _, row in frame.iterrows():
        status = "" if row["status"] == "ok" else f" FAILED: {row['error']}"
        rows.append([row["mesh"], row["label"] + status, *(cell(row[c], f) for c, _, f in SHOWN),
                     "yes" if row["pareto"] else "no"])
    table = pd.DataFrame(rows, columns=["mesh", "setting", *(h for _, h, _ in SHOWN), "Pareto"])
    return ("errors against the reference: 'base shape' of the baseline, the others of the ours "
            "variant (tradeoff.csv has all columns)\n"
            + table.to_string(index=False))


def _doc(name: str) -> str:
    return field_docs(TradeoffSettings)[name]


def _default(name: str) -> str:
    return format_value(field_default(TradeoffSettings, name))


@physical_options()
def tradeoff(
    meshes: Annotated[List[Path], typer.Argument(
        metavar="MESH...", help="Surfaces (tetrahedralized and normalized per resolution) or "
        "tet meshes (used as given, at their own scale).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder OUT.")],
    knobs: Annotated[str, typer.Option(
        "--knobs", help=f"{', '.join(KNOBS)}: {_doc('knobs')}")] = _default("knobs"),
    profiles: Annotated[str, typer.Option(
        "--profiles", help=_doc("profiles"))] = _default("profiles"),
    resolutions: Annotated[str, typer.Option(
        "--resolutions", help=_doc("resolutions"))] = _default("resolutions"),
    tols: Annotated[str, typer.Option("--tols", help=_doc("tols"))] = _default("tols"),
    iterations: Annotated[str, typer.Option(
        "--iterations", help=_doc("iterations"))] = _default("iterations"),
    base_profile: Annotated[str, typer.Option(
        "--base-profile", help=_doc("base_profile"))] = _default("base_profile"),
    reference_profile: Annotated[str, typer.Option(
        "--reference-profile", help=_doc("reference_profile"))] = _default("reference_profile"),
    task: Annotated[str, typer.Option(
        "--task", help=f"{', '.join(TASKS)}: {_doc('task')}")] = _default("task"),
    sets: Annotated[Optional[List[str]], typer.Option(
        "--set", help="Override a setting at every grid point (applied before the knob): "
        "section.field=value, e.g. optimize.max_seconds=60; repeatable.")] = None,
    physical: PhysicalOptions = PhysicalOptions(),
):
    """Run the stages over a grid of settings; write OUT/tradeoff.csv and OUT/tradeoff.png.

    The finest setting is the reference; every other setting gets its wall time and the
    error of each metric against it (docs/tradeoff.md defines the columns).  Each grid
    point's scene is its profile's with the scene options given."""
    from pipelines.tradeoff import profile_placement, run_tradeoff

    settings = TradeoffSettings(
        base_profile=base_profile, reference_profile=reference_profile,
        profiles=_items(profiles, str, "--profiles"), knobs=_items(knobs, str, "--knobs"),
        resolutions=_items(resolutions, str, "--resolutions"),
        tols=_items(tols, float, "--tols"), iterations=_items(iterations, int, "--iterations"),
        task=task, overrides=parse_sets(sets))
    with working("running the grid"):
        frame = run_tradeoff(meshes, output, material=physical.the_material(),
                             scene=physical.scene(), settings=settings,
                             progress=lambda msg: err_console.print(f"running {msg}", markup=False))
    console.print(format_table(frame), markup=False, soft_wrap=True)
    for line in profile_placement(frame):
        console.print(line, markup=False, soft_wrap=True)
    console.print(f"wrote {output / 'tradeoff.csv'} and {output / 'tradeoff.png'}", markup=False)
    return frame


def register(app: typer.Typer) -> None:
    add_command(app, "tradeoff", tradeoff)
