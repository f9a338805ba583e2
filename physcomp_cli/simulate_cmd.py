"""`physcomp simulate TET -o STATIC.vtu`: static equilibrium under gravity."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from physcomp.mesh.settings import TET_SUFFIXES
from physcomp_cli.common import (PhysicalOptions, SetsOption, add_command, console, err_console,
                                 parse_sets, physical_options, profile_help, setting_help,
                                 working)


@physical_options()
def simulate(
    tet: Annotated[Path, typer.Argument(
        metavar="TET", help=f"Tet mesh ({' '.join(TET_SUFFIXES)}), used at its own "
        "coordinates (never rescaled).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output STATIC.vtu.")],
    tol: Annotated[Optional[float], typer.Option(
        "--tol", help=setting_help("solver", "tol"))] = None,
    max_iter: Annotated[Optional[int], typer.Option(
        "--max-iter", help=setting_help("solver", "max_iter"))] = None,
    linear_solver: Annotated[Optional[str], typer.Option(
        "--linear-solver", help=setting_help("solver", "linear_solver"))] = None,
    profile: Annotated[Optional[str], typer.Option("--profile", help=profile_help())] = None,
    sets: SetsOption = None,
    physical: PhysicalOptions = PhysicalOptions(),
) -> dict:
    """Solve the static equilibrium of TET under gravity and write it with von Mises stress.

    The scene and solver are the profile's (as `physcomp optimize` and `physcomp run` use
    them), with the options given: by default the shape rests on the floor (active-set
    contact, sticking friction); --fixed / --fix-below glue it as the reference code does.  Exits with code 3 when Newton does not converge (too
    soft a material, say)."""
    from pipelines.config import load_settings, shape_settings
    from pipelines.simulate import simulate_file

    solver = {k: v for k, v in (("tol", tol), ("max_iter", max_iter),
                                ("linear_solver", linear_solver)) if v is not None}
    s = shape_settings(load_settings(profile, parse_sets(sets)),
                       scene=physical.scene(), solver=solver,
                       where="command line")
    mat = physical.the_material()
    with working(f"solving the static equilibrium of {tet}"):
        summary = simulate_file(tet, output, material=mat, scene=s.scene, solver=s.solver)
    console.print(
        f"{output}: converged in {summary['iterations']} Newton iterations, relative residual "
        f"{summary['rel_residual']:.2e}, max displacement {summary['max_displacement_m']:.4g} m, "
        f"von Mises mean {summary['mean_von_mises_kpa']:.4g} kPa / max "
        f"{summary['max_von_mises_kpa']:.4g} kPa, {summary['wall_s']:.2f} s "
        f"({summary['linear_solver']})", markup=False, soft_wrap=True)
    if summary["scene"] == "resting":
        console.print(
            f"resting on the floor: {'stands' if summary['standable'] else 'does not stand'}, "
            f"margin {summary['stand_margin_m']:.3g} m, tilt {summary['tilt_deg']:.3g} deg, "
            f"{summary['n_contacts']} contacts, {summary['slips']} slips; {summary['message']}",
            markup=False, soft_wrap=True)
    return summary


def register(app: typer.Typer) -> None:
    add_command(app, "simulate", simulate)
