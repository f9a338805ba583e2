"""The simulate stage: static equilibrium of one tet mesh under gravity, written as .vtu."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene, build_constraints
from physcomp.fem.newton import solve_static
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.fem.stress import von_mises
from physcomp.mesh.io import read_tetmesh, write_text, write_vtu
from physcomp.mesh.tetmesh import TetMesh
from pipelines.checks import check_tetmesh, output_file
from pipelines.config import check_solver
from pipelines.provenance import provenance
from pipelines.store import to_json


def static_summary(mesh: TetMesh, res: StaticResult, vm: np.ndarray, fixed: np.ndarray) -> dict:
    """JSON-safe figures of a static solve: iterations, residual, displacement, stress."""
    disp = np.linalg.norm(res.x - mesh.vertices, axis=1)
    return {
        "converged": res.converged,
        "iterations": res.iterations,
        "rel_residual": res.rel_residual,
        "projected_iterations": res.projected_iterations,
        "linear_solver": res.linear_solver,
        "message": res.message,
        "max_displacement_m": float(disp.max()),
        "mean_displacement_m": float(disp.mean()),
        "mean_von_mises_kpa": float(vm.mean() / 1e3),
        "max_von_mises_kpa": float(vm.max() / 1e3),
        "n_vertices": mesh.n_vertices,
        "n_tets": mesh.n_tets,
        "n_fixed": int(fixed.sum()),
        "wall_s": res.wall_s,
    }


def simulate_file(tet_path: str | Path, out_vtu: str | Path, *, material: Material = Material(),
                  scene: Scene = Scene(), solver: SolverSettings = SolverSettings()) -> dict:
    """Solve the static equilibrium of ``tet_path`` (its coordinates as given: no rescaling)
    and write ``out_vtu`` with ``von_mises`` [Pa] cell data and ``displacement`` [m] point data,
    plus a sidecar JSON (the returned summary with its ``provenance``).  A solve that does not
    converge raises NotConvergedError (exit code 3) and writes nothing.  A degenerate mesh
    or an output that cannot be written is an InputError before the solve.
    """
    check_solver(solver)
    output_file(out_vtu, (".vtu",))
    output_file(Path(out_vtu).with_suffix(".json"))
    mesh = read_tetmesh(tet_path)
    check_tetmesh(tet_path, mesh)
    fixed, ground = build_constraints(mesh, scene, material.E, str(tet_path))
    res = solve_static(mesh, material, fixed, solver, gravity=scene.gravity, ground=ground)
    if not res.converged:
        raise NotConvergedError(f"{tet_path}: static solve did not converge: {res.message} "
                                f"(relative residual {res.rel_residual:.2e} > tol {solver.tol:g})")
    vm = von_mises(mesh, res.x, material)
    summary = static_summary(mesh, res, vm, fixed)
    summary.update(input=str(tet_path), provenance=provenance(
        {"material": material, "scene": scene, "solver": solver}, {"input": tet_path}))
    write_vtu(out_vtu, mesh.with_vertices(res.x), cell_data={"von_mises": vm},
              point_data={"displacement": res.x - mesh.vertices})
    write_text(Path(out_vtu).with_suffix(".json"), to_json(summary))
    return summary
