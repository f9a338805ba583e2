"""What every command shares: the error boundary and the console."""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from physcomp.errors import PhyscompError

console = Console(stderr=False, highlight=False)
err_console = Console(stderr=True, highlight=False)

#: Set by the ``--debug`` option of the app callback: show tracebacks.
state = {"debug": False}


def user_errors(func):
    """Turn a PhyscompError into one line on stderr and its exit code.

    With ``physcomp --debug`` the traceback is shown instead.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except PhyscompError as exc:
            if state["debug"]:
                raise
            err_console.print(f"error: {exc}", markup=False, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted", markup=False)
            raise typer.Exit(130) from None

    return wrapper


def not_yet(name: str) -> None:
    """For a command whose stage has not landed yet: say so, exit code 2."""
    err_console.print(f"physcomp {name}: not yet available", markup=False)
    raise typer.Exit(2)


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr)


def material_from_options(name, E, nu, rho):
    """A Material from ``--material NAME`` and the ``--E/--nu/--rho`` overrides."""
    from physcomp.fem.material import load_material

    overrides = {k: v for k, v in (("E", E), ("nu", nu), ("rho", rho)) if v is not None}
    base = load_material(name) if name else load_material(None)
    return load_material(overrides, base=base) if overrides else base


def scene_from_options(fixed, fix_below, contact=False):
    """A Scene from ``--fixed FILE`` or ``--fix-below H`` (default: SPEC ground attachment),
    with penalty ground contact when ``--contact``."""
    from physcomp.fem.scene import Scene
    from pipelines.scenes import read_vertex_list

    if fixed is not None:
        return Scene(fixed_vertices=read_vertex_list(fixed), contact=contact)
    if fix_below is not None:
        return Scene(fix_below=fix_below, contact=contact)
    return Scene(contact=contact)


# Options shared by the commands that simulate (simulate, optimize, tradeoff).
MATERIAL_HELP = "Material preset of configs/materials.yaml (default: E 5e5, nu 0.45, rho 1000)."
MaterialOption = Annotated[Optional[str], typer.Option("--material", help=MATERIAL_HELP)]
EOption = Annotated[Optional[float], typer.Option("--E", help="Young's modulus [Pa].")]
NuOption = Annotated[Optional[float], typer.Option("--nu", help="Poisson's ratio [-].")]
RhoOption = Annotated[Optional[float], typer.Option("--rho", help="Density [kg/m^3].")]
FixedOption = Annotated[Optional[Path], typer.Option(
    "--fixed", help="File of 0-based vertex indices to fix (default: z < min z + 5 mm).")]
FixBelowOption = Annotated[Optional[float], typer.Option(
    "--fix-below", help="Fix vertices within this height of the lowest point [m].")]
ContactOption = Annotated[bool, typer.Option(
    "--contact/--no-contact", help="Penalty ground contact under the shape: parts cannot sink "
    "through the floor (docs/physics.md).")]
