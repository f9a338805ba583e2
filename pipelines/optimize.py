"""The optimize stage: rest shape of one tet mesh, written as rest/static meshes and tables.

OUTDIR/rest.vtu     the rest shape to fabricate or simulate (Fp = I, stress-free); a carved
                    body's with point data ``input_vertex`` and ``carved_target``
                    (physcomp.inverse.carve)
OUTDIR/static.vtu   its static equilibrium under gravity, with ``von_mises`` [Pa] cell data
                    (both with the input's vertex colours ``rgb``, point data, where it has them)
OUTDIR/rest.stl     the rest shape's boundary surface (with a carving: the void's surface too,
                    its normals pointing into the void)
OUTDIR/section.png  with a carving: a cut through the carved rest shape at its centre of mass
OUTDIR/history.csv  one row per iteration (phase fp or refine, and the refinement's method):
                    losses, gradient norm, RMS from the target (gap_m: the inverse-statics
                    estimate of it), equilibrium solves, Newton iterations, wall time
OUTDIR/summary.json optimize_status and its reason, the lever and change, both standing
                    verdicts of target, baseline and result, losses, times
                    (physcomp.inverse.summary) and the ``provenance`` (settings, input
                    digests, versions, host: pipelines.provenance)
summary.json is written last: its presence marks a complete result.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from physcomp.errors import InputError
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene, fixed_mask
from physcomp.fem.static import SolverSettings
from physcomp.fem.stress import von_mises
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse.carve import carved_point_data
from physcomp.inverse.material_rule import MaterialChoice
from physcomp.mesh.io import (VERTEX_COLOURS, read_tetmesh, read_vertex_colours, write_surface,
                              write_text, write_vtu)
from pipelines.checks import check_tetmesh, writable_folder
from pipelines.config import check_solver
from pipelines.provenance import provenance
from pipelines.section import write_section
from pipelines.store import to_json

HISTORY_COLUMNS = ["phase", "method", "iteration", "loss", "match", "stand", "reg", "grad_norm",
                   "rms_m", "gap_m", "max_move_m", "stand_margin_m", "equilibrium_solves",
                   "newton_iterations", "wall_s"]


def history_frame(fp_rows: list[dict], refine_rows: list[dict]) -> pd.DataFrame:
    """The iteration history of both phases as one table (missing values left empty)."""
    rows = [{"phase": "fp", **r} for r in fp_rows] + [{"phase": "refine", **r} for r in refine_rows]
    frame = pd.DataFrame(rows).reindex(columns=HISTORY_COLUMNS)
    for col in ("iteration", "equilibrium_solves", "newton_iterations"):
        frame[col] = frame[col].astype("Int64")
    return frame


def optimize_file(tet_path: str | Path, outdir: str | Path, *,
                  material: Material | MaterialChoice = Material(), scene: Scene = Scene(),
                  settings: OptimizeSettings = OptimizeSettings(),
                  solver: SolverSettings = SolverSettings(), target_path: str | Path | None = None,
                  progress: Callable[[dict], None] | None = None) -> dict:
    """Optimize the rest shape of ``tet_path`` (X_init, and the target unless ``target_path``
    names a tet mesh with the same vertices) and write OUTDIR's files. Returns the summary.

    ``material``: a Material, or the material rule's choice for this mesh and scene
    (:func:`physcomp.inverse.material_rule.material_choice`), whose material is taken, whose
    baseline solve is reused, and whose reason the summary records (``E_reason``,
    ``E_held``).  Everything that can be checked is checked before optimizing: OUTDIR
    writable, the meshes readable and not degenerate, the solver usable."""
    outdir = writable_folder(outdir)
    check_solver(solver)
    mesh = read_tetmesh(tet_path)
    check_tetmesh(tet_path, mesh)
    target = None
    if target_path is not None:
        tmesh = read_tetmesh(target_path)
        check_tetmesh(target_path, tmesh)
        if tmesh.n_vertices != mesh.n_vertices:
            raise InputError(target_path, f"target has {tmesh.n_vertices} vertices, the mesh "
                             f"{tet_path} has {mesh.n_vertices}: targets must share the vertices")
        target = tmesh.vertices
    material_choice = material if isinstance(material, MaterialChoice) else None
    baseline = None
    if material_choice is not None:
        material, baseline = material_choice.material, material_choice.baseline
    result = optimize_rest_shape(mesh, material, scene, settings, solver, target=target,
                                 baseline=baseline, progress=progress)
    rest = result.mesh.with_vertices(result.X_rest)
    vm = von_mises(rest, result.x_static, material)
    carved = result.carving is not None
    point_data = carved_point_data(result.carving) if carved else {}
    colours = read_vertex_colours(tet_path)     # a coloured input's, moving with the vertices
    if colours is not None:
        # The refill's own vertices (inside, on the void) take vertex 0's: none is drawn.
        point_data[VERTEX_COLOURS] = colours[np.maximum(result.carving.source, 0)] if carved \
            else colours
    write_vtu(outdir / "rest.vtu", rest, point_data=point_data or None)
    moved = {"displacement": result.x_static - result.X_rest, **point_data}
    write_vtu(outdir / "static.vtu", rest.with_vertices(result.x_static),
              cell_data={"von_mises": vm}, point_data=moved)
    write_surface(outdir / "rest.stl", result.X_rest, rest.boundary_faces())
    if carved:
        write_section(outdir / "section.png", rest, material.rho, scene.contact_tol,
                      result.summary["carved_volume_fraction"])
    buf = io.StringIO()
    history_frame(result.history, result.refine_history).to_csv(buf, index=False)
    write_text(outdir / "history.csv", buf.getvalue())
    summary = {
        **result.summary,
        "mean_von_mises_kpa": float(vm.mean() / 1e3),
        "input": str(tet_path),
        "target": str(target_path) if target_path else None,
        "n_vertices": rest.n_vertices,
        "n_tets": rest.n_tets,
        "n_fixed": int(fixed_mask(rest, scene, str(tet_path)).sum()),
        **({"E_reason": material_choice.reason, "E_held": material_choice.held}
           if material_choice is not None else {}),
        "provenance": provenance({"material": material, "scene": scene, "optimize": settings,
                                  "solver": solver}, {"input": tet_path, "target": target_path}),
    }
    write_text(outdir / "summary.json", to_json(summary))
    return summary
