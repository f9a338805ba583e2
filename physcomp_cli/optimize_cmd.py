"""`physcomp optimize TET -o OUTDIR`: the rest shape whose static equilibrium matches and stands."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from physcomp_cli.common import (PhysicalOptions, SetsOption, add_command, console, err_console,
                                 parse_sets, physical_options, profile_help, setting_help,
                                 working)


def _help(name: str) -> str:
    return setting_help("optimize", name)


@physical_options()
def optimize(
    tet: Annotated[Path, typer.Argument(
        metavar="TET", help="Tet mesh: the initial rest shape (and the target unless "
        "--target is given).")],
    outdir: Annotated[Path, typer.Option("-o", "--output", help="Output folder OUTDIR.")],
    task: Annotated[Optional[str], typer.Option("--task", help=_help("task"))] = None,
    target: Annotated[Optional[Path], typer.Option(
        "--target", help="Target tet mesh with the same vertices (default: TET itself).")] = None,
    optimizer: Annotated[Optional[str], typer.Option(
        "--optimizer", help=_help("optimizer"))] = None,
    max_iter: Annotated[Optional[int], typer.Option("--max-iter", help=_help("max_iter"))] = None,
    max_seconds: Annotated[Optional[float], typer.Option(
        "--max-seconds", help=_help("max_seconds"))] = None,
    refine: Annotated[Optional[bool], typer.Option(
        "--refine/--no-refine", help=_help("refine"))] = None,
    profile: Annotated[Optional[str], typer.Option("--profile", help=profile_help())] = None,
    sets: SetsOption = None,
    physical: PhysicalOptions = PhysicalOptions(),
) -> dict:
    """Optimize the rest shape of TET under gravity; writes rest.vtu, static.vtu, rest.stl,
    history.csv and summary.json to OUTDIR.

    The scene, solver and optimizer settings are the profile's with the options given, built
    as `physcomp run` builds them for a manifest entry (pipelines.config.shape_settings)."""
    from pipelines.config import load_settings, shape_settings
    from pipelines.optimize import optimize_file

    chosen = {k: v for k, v in (("task", task), ("optimizer", optimizer), ("max_iter", max_iter),
                                ("max_seconds", max_seconds), ("refine", refine))
              if v is not None}
    s = shape_settings(load_settings(profile, parse_sets(sets)),
                       scene=physical.scene(), optimize=chosen,
                       where="command line")
    with working(f"optimizing the rest shape of {tet}"):
        summary = optimize_file(tet, outdir, material=physical.the_material(),
                                scene=s.scene, settings=s.optimize, solver=s.solver,
                                target_path=target, progress=_show_iteration)
    console.print(_outcome(outdir, summary), markup=False, soft_wrap=True)
    return summary


def _show_iteration(row: dict) -> None:
    margin = row.get("stand_margin_m")
    extra = f" margin {margin * 1e3:+.3f} mm" if margin is not None else ""
    err_console.print(f"  iter {row['iteration']:4d}  loss {row['loss']:.4e}  rms "
                      f"{row['rms_m']:.3e} m{extra}  solves {row['equilibrium_solves']}  "
                      f"{row['wall_s']:.1f} s", markup=False)


def _outcome(outdir: Path, s: dict) -> str:
    """One line: the status, what was done, and how close the stress-free static shape is."""
    margin, before = s.get("stand_margin_m"), s.get("initial_rms_m")
    lever = f"; lever {s['lever']}" if s.get("lever") not in (None, "", "none") else ""
    return (f"{outdir}: {s['optimize_status']} ({s['optimize_reason']}){lever}; "
            f"{s['inverse_iterations']} inverse-statics steps, {s['fp_iterations']} Fp "
            f"iterations; the stress-free static shape of the rest shape is "
            f"{s['final_rms_m']:.3e} m RMS / {s['final_max_m']:.3e} m max from the target"
            + (f" (baseline: {before:.3e} m RMS)" if before is not None else "")
            + (f"; stand margin {margin * 1e3:+.3f} mm" if margin is not None else "")
            + f"; {s['wall_s']:.1f} s")


def register(app: typer.Typer) -> None:
    add_command(app, "optimize", optimize)
