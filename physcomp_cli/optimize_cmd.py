"""`physcomp optimize TET -o OUTDIR`: the rest shape whose static equilibrium matches and stands."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from physcomp_cli.common import (ContactOption, EOption, FixBelowOption, FixedOption, MaterialOption, NuOption,
                                 RhoOption, console, err_console, material_from_options,
                                 scene_from_options, user_errors)


def register(app: typer.Typer) -> None:
    @app.command("optimize")
    @user_errors
    def optimize(
        tet: Path = typer.Argument(..., metavar="TET", help="Tet mesh: the initial rest shape "
                                   "(and the target unless --target is given)."),
        outdir: Path = typer.Option(..., "-o", "--output", help="Output folder OUTDIR."),
        task: Optional[str] = typer.Option(None, "--task", help="match, stand or both "
                                           "(default: the profile's, both)."),
        material: MaterialOption = None,
        E: EOption = None,
        nu: NuOption = None,
        rho: RhoOption = None,
        target: Optional[Path] = typer.Option(None, "--target", help="Target tet mesh with the "
                                              "same vertices (default: TET itself)."),
        fixed: FixedOption = None,
        fix_below: FixBelowOption = None,
        contact: ContactOption = False,
        optimizer: Optional[str] = typer.Option(None, "--optimizer", help="lbfgs, adam or gd."),
        max_iter: Optional[int] = typer.Option(None, "--max-iter", help="Fp iteration budget."),
        max_seconds: Optional[float] = typer.Option(None, "--max-seconds",
                                                    help="Fp stage time budget [s]."),
        refine: Optional[bool] = typer.Option(None, "--refine/--no-refine",
                                              help="Refine the rest positions after the Fp stage."),
        profile: str = typer.Option("paper", "--profile", help="fast, paper or accurate "
                                    "(configs/profiles.yaml)."),
    ):
        """Optimize the rest shape of TET under gravity; writes rest.vtu, static.vtu, rest.stl,
        history.csv and summary.json to OUTDIR."""
        from physcomp.settings import replace
        from pipelines.config import load_settings
        from pipelines.optimize import optimize_file

        settings = load_settings(profile)
        overrides = {k: v for k, v in (("task", task), ("optimizer", optimizer), ("max_iter", max_iter),
                                       ("max_seconds", max_seconds), ("refine", refine))
                     if v is not None}
        opt = replace(settings.optimize, overrides, "optimize")

        def show(row: dict) -> None:
            margin = row.get("stand_margin_m")
            extra = f" margin {margin * 1e3:+.3f} mm" if margin is not None else ""
            err_console.print(f"  iter {row['iteration']:4d}  loss {row['loss']:.4e}  rms "
                              f"{row['rms_m']:.3e} m{extra}  solves {row['equilibrium_solves']}  "
                              f"{row['wall_s']:.1f} s", markup=False)

        s = optimize_file(tet, outdir, material=material_from_options(material, E, nu, rho),
                          scene=scene_from_options(fixed, fix_below, contact), settings=opt,
                          solver=settings.solver, target_path=target, progress=show)
        margin = s.get("stand_margin_m")
        console.print(
            f"{outdir}: {s['fp_iterations']} Fp iterations ({s['stop_reason']}), "
            f"{s['refine_iterations']} refinement iterations ({s['refine']}); static shape of the "
            f"rest shape is {s['final_rms_m']:.3e} m RMS / {s['final_max_m']:.3e} m max from the "
            f"target (before: {s['initial_rms_m']:.3e} m RMS)"
            + (f"; stand margin {margin * 1e3:+.3f} mm" if margin is not None else "")
            + f"; {s['equilibrium_solves']} equilibrium solves, {s['wall_s']:.1f} s",
            markup=False, soft_wrap=True)
