"""The simulate stage: static equilibrium of one tet mesh under gravity in its scene (default:
resting on the floor, physcomp.fem.simulation), written as .vtu."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.fem.simulation import Simulated, simulate
from physcomp.fem.static import SolverSettings
from physcomp.fem.stress import von_mises
from physcomp.mesh.io import read_tetmesh, write_text, write_vtu
from physcomp.mesh.tetmesh import TetMesh
from pipelines.checks import check_tetmesh, output_file
from pipelines.config import check_solver
from pipelines.provenance import provenance
from pipelines.store import to_json


def static_summary(mesh: TetMesh, sim: Simulated, vm: np.ndarray, wall_s: float) -> dict:
    """JSON-safe figures of a static solve: iterations, residual, displacement (from the rest
    shape in the settled pose), stress, the resting verdict where the scene rests, and
    ``wall_s``, the solve's wall time [s] (the problem's set-up and every Newton solve of it:
    the resting scene's rounds, the first kernel loads of the process)."""
    disp = np.linalg.norm(sim.x - sim.reference, axis=1)
    res, r = sim.newton, sim.resting
    out = {
        "converged": sim.converged,
        "iterations": sim.iterations,
        "rel_residual": sim.rel_residual,
        "projected_iterations": res.projected_iterations if res is not None else 0,
        "linear_solver": res.linear_solver if res is not None else "",
        "message": sim.message,
        "max_displacement_m": float(disp.max()),
        "mean_displacement_m": float(disp.mean()),
        "mean_von_mises_kpa": float(vm.mean() / 1e3),
        "max_von_mises_kpa": float(vm.max() / 1e3),
        "n_vertices": mesh.n_vertices,
        "n_tets": mesh.n_tets,
        "n_fixed": int(sim.held.sum()),
        "wall_s": wall_s,
        "scene": "resting" if r is not None else "glued",
    }
    if r is not None:
        out.update(standable=r.standable, toppled=r.toppled, stand_margin_m=float(r.margin_m),
                   tilt_deg=r.tilt_deg, slips=r.slips, n_contacts=int(r.contacts.sum()))
    return out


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
    start = time.perf_counter()
    res = simulate(mesh, material, scene, solver, str(tet_path))
    wall_s = time.perf_counter() - start
    if not res.converged:
        raise NotConvergedError(f"{tet_path}: no stable static equilibrium: {res.message} "
                                f"(relative residual {res.rel_residual:.2e}, tol {solver.tol:g})")
    vm = von_mises(mesh, res.x, material)
    summary = static_summary(mesh, res, vm, wall_s)
    summary.update(input=str(tet_path), provenance=provenance(
        {"material": material, "scene": scene, "solver": solver}, {"input": tet_path}))
    write_vtu(out_vtu, mesh.with_vertices(res.x), cell_data={"von_mises": vm},
              point_data={"displacement": res.x - res.reference})
    write_text(Path(out_vtu).with_suffix(".json"), to_json(summary))
    return summary
