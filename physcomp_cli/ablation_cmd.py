"""`physcomp ablation MESH -o OUT`: the Young's-modulus ablation (rest and static shapes per E)."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from physcomp.settings import field_default, field_docs, format_value
from physcomp_cli.common import (PhysicalOptions, SetsOption, add_command, console, err_console,
                                 parse_sets, physical_options, profile_help, working)
from pipelines.ablation_settings import ABLATION_TASKS, AblationSettings

#: Columns of the printed table: (ablation.csv column, header, number format).
SHOWN = (("E", "E Pa", ".0e"), ("variant", "variant", "s"),
         ("rest_change_rms_m", "rest change m", ".2e"), ("static_rms_m", "static RMS m", ".2e"),
         ("optimize_rms_m", "opt RMS m", ".2e"), ("mean_von_mises_kpa", "stress kPa", ".3f"),
         ("standable", "stands", "b"), ("standable_dynamic", "rigid", "b"),
         ("image_l1", "image L1", ".4f"), ("mask_iou", "IoU", ".3f"),
         ("fracture_auc", "AUC kPa", ".3f"), ("optimize_status", "status", "s"),
         ("wall_s", "wall s", ".1f"))


def format_table(frame) -> str:
    """ablation.csv as plain text: the columns of :data:`SHOWN`, failed rows with their error."""
    import pandas as pd

    def cell(value, fmt):
        if value is None or (not isinstance(value, str) and pd.isna(value)):
            return "-"
        if fmt == "b":
            return "yes" if bool(value) else "no"
        return str(value) if fmt == "s" else format(float(value), fmt)

    rows = [[cell(row[c], f) for c, _, f in SHOWN]
            + ["" if row["status"] == "ok" else f"FAILED: {row['error']}"]
            for _, row in frame.iterrows()]
    return pd.DataFrame(rows, columns=[h for _, h, _ in SHOWN] + [""]).to_string(index=False)


def _E_values(text: str) -> tuple[float, ...]:
    from physcomp.errors import ConfigError

    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"--E: expected a comma-separated list of Young's moduli [Pa], "
                          f"got {text!r}") from None


def _doc(name: str) -> str:
    return field_docs(AblationSettings)[name]


def _default(name: str) -> str:
    return format_value(field_default(AblationSettings, name))


@physical_options(without=("E",))     # --E is the list of moduli here
def ablation(
    mesh: Annotated[Path, typer.Argument(
        metavar="MESH", help="Surface or tet mesh; tetrahedralized once and normalized to "
        "--size-m.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder OUT.")],
    E_values: Annotated[str, typer.Option(
        "--E", help=f"Comma-separated: {_doc('E_values')}")] = _default("E_values"),
    task: Annotated[str, typer.Option(
        "--task", help=f"{', '.join(ABLATION_TASKS)}: {_doc('task')}")] = _default("task"),
    profile: Annotated[str, typer.Option("--profile", help=profile_help())] = _default("profile"),
    size_m: Annotated[Optional[float], typer.Option("--size-m", help=_doc("size_m"))] = None,
    image: Annotated[Optional[Path], typer.Option(
        "--image", help="Target picture PHOTO (default: a render of the target geometry); "
        "the view is searched once by silhouette.")] = None,
    up: Annotated[str, typer.Option("--up", help=_doc("up"))] = _default("up"),
    sets: SetsOption = None,
    physical: PhysicalOptions = PhysicalOptions(),
):
    """Optimize and evaluate MESH at each Young's modulus; write OUT/ablation.csv,
    OUT/ablation.png and OUT/ablation.json.

    The paper's ablation: the rest shapes differ with E (the softer, the more pre-deformed
    against gravity) while their static shapes all match the target (docs/ablation.md).
    nu and rho come from --material/--nu/--rho; the scene, solver and optimizer from the
    profile with the options given."""
    from pipelines.ablation import run_ablation

    settings = AblationSettings(E_values=_E_values(E_values), task=task, profile=profile,
                                size_m=size_m, up=up, overrides=parse_sets(sets))
    with working("running the ablation"):
        frame = run_ablation(mesh, output, material=physical.the_material(),
                             scene=physical.scene(), settings=settings,
                             image=image,
                             progress=lambda msg: err_console.print(f"running {msg}", markup=False))
    console.print(format_table(frame), markup=False, soft_wrap=True)
    console.print(f"wrote {output / 'ablation.csv'}, {output / 'ablation.png'} and "
                  f"{output / 'ablation.json'}", markup=False)
    return frame


def register(app: typer.Typer) -> None:
    add_command(app, "ablation", ablation)
