"""`physcomp simulate TET -o STATIC.vtu`: static equilibrium under gravity."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from physcomp_cli.common import (ContactOption, EOption,
                                 FixBelowOption, FixedOption, MaterialOption, NuOption, RhoOption,
                                 console, err_console, material_from_options, scene_from_options,
                                 user_errors)


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    @user_errors
    def simulate(
        tet: Path = typer.Argument(..., metavar="TET", help="Tet mesh (.vtu .msh .mesh .veg), "
                                   "used at its own coordinates (never rescaled)."),
        output: Path = typer.Option(..., "-o", "--output", help="Output STATIC.vtu."),
        material: MaterialOption = None,
        E: EOption = None,
        nu: NuOption = None,
        rho: RhoOption = None,
        fixed: FixedOption = None,
        fix_below: FixBelowOption = None,
        contact: ContactOption = False,
        tol: Optional[float] = typer.Option(None, "--tol", help="Residual tolerance relative "
                                            "to the gravity force (default 1e-6)."),
        max_iter: Optional[int] = typer.Option(None, "--max-iter", help="Newton iteration cap "
                                               "(default 200)."),
        linear_solver: str = typer.Option("auto", "--linear-solver",
                                          help="auto, cholmod or scipy."),
    ):
        """Solve the static equilibrium of TET under gravity and write it with von Mises stress.

        Exits with code 3 when Newton does not converge (too soft a material, say)."""
        from physcomp.settings import replace
        from physcomp.fem.static import SolverSettings
        from pipelines.simulate import simulate_file

        mat = material_from_options(material, E, nu, rho)
        solver = replace(SolverSettings(), {k: v for k, v in (("tol", tol), ("max_iter", max_iter),
                                                              ("linear_solver", linear_solver))
                                            if v is not None}, "simulate")
        with err_console.status(f"solving the static equilibrium of {tet}"):
            s = simulate_file(tet, output, material=mat,
                              scene=scene_from_options(fixed, fix_below, contact), solver=solver)
        console.print(
            f"{output}: converged in {s['iterations']} Newton iterations, relative residual "
            f"{s['rel_residual']:.2e}, max displacement {s['max_displacement_m']:.4g} m, "
            f"von Mises mean {s['mean_von_mises_kpa']:.4g} kPa / max {s['max_von_mises_kpa']:.4g} kPa, "
            f"{s['wall_s']:.2f} s ({s['linear_solver']})", markup=False, soft_wrap=True)
