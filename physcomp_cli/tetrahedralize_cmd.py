"""`physcomp tetrahedralize INPUT -o OUT.vtu`: one mesh file to a normalized tet mesh."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from physcomp.mesh.settings import (PROFILES, SURFACE_SUFFIXES, TET_SUFFIXES, UP_ROTATION_ROWS,
                                    TetrahedralizeSettings)
from physcomp.settings import field_default, field_docs, merge
from physcomp_cli.common import (SetsOption, add_command, console, err_console, parse_sets,
                                 profile_help)
from pipelines.config import DEFAULT_PROFILE, PipelineSettings


def tetrahedralize(
    input_path: Annotated[Path, typer.Argument(
        metavar="INPUT", help=f"Surface ({' '.join(SURFACE_SUFFIXES)}) or tet mesh "
        f"({' '.join(TET_SUFFIXES)}).")],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="Output OUT.vtu (a sidecar OUT.json records what was done).")],
    resolution: Annotated[Optional[str], typer.Option(
        "--resolution", "-r", help=f"Resolution profile: {', '.join(PROFILES)} "
        "(configs/tetrahedralize.yaml). Default: the profile's (configs/profiles.yaml).")] = None,
    up: Annotated[str, typer.Option(
        "--up", help=f"Up axis of the input: {', '.join(UP_ROTATION_ROWS)}.")] = "z",
    normalize: Annotated[bool, typer.Option(
        "--normalize/--no-normalize", help="Scale to longest side SIZE_M, centre x/y, "
        "min z 0.")] = True,
    size_m: Annotated[Optional[float], typer.Option(
        "--size-m", help=f"{field_docs(PipelineSettings)['size_m']} Default: the profile's "
        f"({field_default(PipelineSettings, 'size_m')} m in {DEFAULT_PROFILE}).")] = None,
    keep_all_components: Annotated[bool, typer.Option(
        "--keep-all-components", help="Mesh every piece, not only the largest.")] = False,
    flatten_base: Annotated[Optional[float], typer.Option(
        "--flatten-base", metavar="DEPTH",
        help="Clip the bottom DEPTH metres to a flat base.")] = None,
    time_limit: Annotated[Optional[float], typer.Option(
        "--time-limit", help=f"{field_docs(TetrahedralizeSettings)['time_limit_s']} Default: "
        "the resolution profile's.")] = None,
    profile: Annotated[Optional[str], typer.Option("--profile", help=profile_help())] = None,
    sets: SetsOption = None,
) -> dict:
    """Tetrahedralize a reconstruction (or pass a tet mesh through), normalized per SPEC 2.

    The mesher settings and size are the profile's (as `physcomp run` uses them), with the
    options given (--resolution picks another resolution profile as the starting point)."""
    from physcomp.errors import InputError
    from pipelines.config import load_settings
    from pipelines.tetrahedralize import tetrahedralize_file

    if output.suffix.lower() != ".vtu":
        raise InputError(output, "the output must be a .vtu file")
    chosen = {k: v for k, v in (("resolution", resolution), ("size_m", size_m)) if v is not None}
    if time_limit is not None:
        chosen["tetrahedralize"] = {"time_limit_s": time_limit}
    s = load_settings(profile, merge(parse_sets(sets), chosen))
    with err_console.status(f"tetrahedralizing {input_path} "
                            f"({resolution or 'profile ' + s.profile})"):
        rec = tetrahedralize_file(input_path, output, s.tetrahedralize, up=up,
                                  size_m=s.size_m if normalize else None,
                                  keep_all_components=keep_all_components,
                                  flatten_base=flatten_base,
                                  progress=lambda line: err_console.print(
                                      line, markup=False, soft_wrap=True))
    how = "meshed" if rec["mesher"]["remeshed"] else "passed through"
    console.print(
        f"{output}: {rec['n_vertices']} vertices, {rec['n_tets']} tets ({how}), "
        f"min dihedral {rec['min_dihedral_deg']:.1f} deg, volume {rec['volume_m3']:.4g} m^3, "
        f"input components {rec['n_components']}, {rec['timings_s']['total']:.1f} s",
        markup=False, soft_wrap=True)
    return rec


def register(app: typer.Typer) -> None:
    add_command(app, "tetrahedralize", tetrahedralize)
