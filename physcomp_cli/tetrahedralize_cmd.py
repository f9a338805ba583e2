"""`physcomp tetrahedralize INPUT -o OUT.vtu`: one mesh file to a normalized tet mesh."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from physcomp_cli.common import console, err_console, user_errors


def register(app: typer.Typer) -> None:
    @app.command("tetrahedralize")
    @user_errors
    def tetrahedralize(
        input_path: Path = typer.Argument(..., metavar="INPUT",
                                          help="Surface (.obj .ply .stl .off .glb .gltf) or tet "
                                               "mesh (.vtu .msh .mesh .veg)."),
        output: Path = typer.Option(..., "-o", "--output", help="Output OUT.vtu (a sidecar "
                                    "OUT.json records what was done)."),
        resolution: str = typer.Option("paper", "--resolution", "-r",
                                       help="Resolution profile: fast, paper or fine "
                                            "(configs/tetrahedralize.yaml)."),
        up: str = typer.Option("z", "--up", help="Up axis of the input: z, -z, y, -y, x, -x."),
        normalize: bool = typer.Option(True, "--normalize/--no-normalize",
                                       help="Scale to longest side SIZE_M, centre x/y, min z 0."),
        size_m: float = typer.Option(1.0, "--size-m", help="Longest bounding-box side after "
                                     "normalization, in metres."),
        keep_all_components: bool = typer.Option(False, "--keep-all-components",
                                                 help="Mesh every piece, not only the largest."),
        flatten_base: Optional[float] = typer.Option(None, "--flatten-base", metavar="DEPTH",
                                                     help="Clip the bottom DEPTH metres to a "
                                                          "flat base."),
        time_limit: Optional[float] = typer.Option(None, "--time-limit", help="Mesher time "
                                                   "limit in seconds (default: the profile's)."),
    ):
        """Tetrahedralize a reconstruction (or pass a tet mesh through), normalized per SPEC 2."""
        from physcomp.errors import InputError
        from physcomp.mesh.surface import UP_ROTATIONS
        from physcomp.mesh.tetrahedralize import load_profile
        from pipelines.tetrahedralize import tetrahedralize_file

        if up not in UP_ROTATIONS:
            raise InputError("--up", f"unknown axis {up!r} (choose from {', '.join(UP_ROTATIONS)})")
        if output.suffix.lower() != ".vtu":
            raise InputError(output, "the output must be a .vtu file")
        overrides = {"time_limit_s": time_limit} if time_limit is not None else None
        settings = load_profile(resolution, overrides)
        with err_console.status(f"tetrahedralizing {input_path} ({resolution})"):
            rec = tetrahedralize_file(input_path, output, settings, up=up, normalize=normalize,
                                      size_m=size_m, keep_all_components=keep_all_components,
                                      flatten_base=flatten_base)
        how = "meshed" if rec["mesher"]["remeshed"] else "passed through"
        console.print(
            f"{output}: {rec['n_vertices']} vertices, {rec['n_tets']} tets ({how}), "
            f"min dihedral {rec['min_dihedral_deg']:.1f} deg, volume {rec['volume_m3']:.4g} m^3, "
            f"input components {rec['n_components']}, {rec['timings_s']['total']:.1f} s",
            markup=False, soft_wrap=True)
