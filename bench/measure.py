"""What the benchmarks share: child-process measurement, box meshes, the e547 example, timed solves.

    python bench/measure.py        # the e547 forward solve's CPU time per part (docs/physics.md)

Every measurement runs in a fresh (spawned) Python process, so its peak memory is its own
(its jobs call :func:`warm_up` first, so one-time start-up costs stay out of the timings):
``peak_rss_mb`` is that process's resource.getrusage ru_maxrss (the whole process, the
interpreter and imported libraries included: about 150-250 MB of it is the baseline), or the
largest of its own children's (the fTetWild process of tetrahedralize) where that is higher.
"""

from __future__ import annotations

import functools
import multiprocessing
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.mesh import tetmesh
from physcomp.mesh.tetmesh import TetMesh

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
E547 = SHARED / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"
MESHES = SHARED / "meshes"
#: The e547 example's material (SPEC section 6) and the default material of 1 m shapes.
E547_MATERIAL = Material(E=5e5, nu=0.45, rho=1000)



def measure(func, *args, **kwargs) -> dict:
    """Run ``func(*args, **kwargs)`` (returning a dict) in a fresh spawned process.

    Returns that dict plus ``wall_s`` (of the call) and ``peak_rss_mb`` (the child's peak).
    """
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_child, func, args, kwargs).result()


def _child(func, args, kwargs) -> dict:
    t0 = time.perf_counter()
    out = dict(func(*args, **kwargs))
    out["wall_s"] = time.perf_counter() - t0
    out["peak_rss_mb"] = max(resource.getrusage(who).ru_maxrss for who in
                             (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)) / 1024.0
    return out


def box_mesh(n: int, size: float = 1.0) -> TetMesh:
    """A cube [0, size]^3 [m] of n^3 sub-cubes, 6 tets each (6 n^3 tets, (n+1)^3 vertices)."""
    return tetmesh.box_mesh(n, n, n, (size, size, size))


def box_n_for_tets(n_tets: int) -> int:
    """The smallest box subdivision n with at least ``n_tets`` tets (6 n^3)."""
    n = max(1, int(np.floor((n_tets / 6.0) ** (1.0 / 3.0))))
    return n if 6 * n ** 3 >= n_tets else n + 1


def e547_fixed(n_vertices: int) -> np.ndarray:
    """The e547 example's attachment: fixed.txt (0-based indices) as an (N,) bool mask."""
    mask = np.zeros(n_vertices, dtype=bool)
    mask[np.loadtxt(E547 / "fixed.txt", dtype=np.int64, ndmin=1)] = True
    return mask


def timed_forward_solve(mesh: TetMesh, material: Material, fixed: np.ndarray, solver=None) -> dict:
    """One cold static solve under gravity, its wall time split into parts [s].

    setup (sparse pattern, masses), assembly (element Hessians and the sparse fill),
    factorization (numeric, and the symbolic analysis on the first), the rest (forces,
    energies, line search, triangular solves); the solve's CPU time (this process, robust to
    other processes loading the cores where the wall time is not); plus Newton iterations,
    chord steps and convergence.
    """
    from physcomp.fem.newton import NewtonSolver
    from physcomp.fem.problem import StaticProblem
    from physcomp.fem.static import SolverSettings

    t0 = time.perf_counter()
    problem = StaticProblem.create(mesh, material, fixed)
    newton = NewtonSolver.for_problem(problem, solver or SolverSettings())
    setup = time.perf_counter() - t0
    cpu = time.process_time()
    res = newton.solve(problem)
    cpu = time.process_time() - cpu
    spent = res.timings          # element Hessians + sparse fill; every numeric factorization
    return {"setup_s": setup, "assembly_s": spent["assembly"],
            "factorization_s": spent["factorization"],
            "rest_s": res.wall_s - spent["assembly"] - spent["factorization"],
            "solve_s": res.wall_s, "solve_cpu_s": cpu, "newton_iterations": res.iterations,
            "chord_steps": res.chord_steps,
            "converged": res.converged, "rel_residual": res.rel_residual,
            "linear_solver": res.linear_solver, "n_tets": mesh.n_tets,
            "n_vertices": mesh.n_vertices, "x": res.x}


def warm_up() -> None:
    """Solve a 48-tet box once, so that one-time costs (numba's compiled kernels are loaded
    from its cache on first use) stay out of the timings that follow in this process."""
    from physcomp.fem.scene import Scene, fixed_mask

    mesh = box_mesh(2)
    timed_forward_solve(mesh, E547_MATERIAL, fixed_mask(mesh, Scene()))


def fit_exponent(n: np.ndarray, t: np.ndarray) -> float:
    """Slope of the least-squares line of log t against log n (cost ~ n^slope)."""
    return float(np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(t, float)), 1)[0])


def forward_solve_parts(runs: int = 3) -> tuple[float, dict, object]:
    """CPU time [s] of ``solve_static`` of the e547 example end to end and of its parts
    (each part's function wrapped with a process-time counter), the best of ``runs``: (total,
    {part: (seconds, calls)}, the StaticResult)."""
    from physcomp.fem import factorization, linsolve, newton, problem
    from physcomp.fem.scene import Scene, fixed_mask
    from physcomp.mesh.io import read_tetmesh

    mesh = read_tetmesh(E547 / "reconstruct_res.veg")
    fixed = fixed_mask(mesh, Scene())
    spent: dict = {}

    def wrap(owner, name, label):
        real = getattr(owner, name)

        @functools.wraps(real)
        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return real(*args, **kwargs)
            finally:
                key = label(kwargs) if callable(label) else label
                t, n = spent.get(key, (0.0, 0))
                spent[key] = (t + time.process_time() - t0, n + 1)
        setattr(owner, name, timed)

    wrap(linsolve.SymmetricSolver, "factorize", "CHOLMOD numeric factorization")
    wrap(linsolve.SymmetricSolver, "solve", "triangular solves")
    wrap(factorization, "newton_matrix", lambda kw: "matrix fill, projected" if kw.get("project")
         else "matrix fill, exact")
    wrap(newton, "displacement_residual", "residual")
    wrap(newton, "displacement_potential", "energies")
    wrap(newton.kernels, "vertex_rotations", "rotations of the step")
    wrap(problem.StaticProblem, "create", "problem and pattern build")
    newton.solve_static(mesh, E547_MATERIAL, fixed)                  # compiled kernels loaded
    best = None
    for _ in range(runs):
        spent.clear()
        t0 = time.process_time()
        res = newton.solve_static(mesh, E547_MATERIAL, fixed)
        total = time.process_time() - t0
        if best is None or total < best[0]:
            best = (total, dict(spent), res)
    return best


if __name__ == "__main__":
    total, parts, res = forward_solve_parts()
    print(f"e547 solve_static: CPU {total:.3f} s, {res.iterations} Newton iterations "
          f"({res.projected_iterations} projected), {res.chord_steps} chord steps")
    for part, (t, n) in sorted(parts.items(), key=lambda kv: -kv[1][0]):
        print(f"  {part:32s} {t:7.3f} s  {n:3d} calls  {1e3 * t / n:6.1f} ms each")
    print(f"  {'other':32s} {total - sum(t for t, _ in parts.values()):7.3f} s")
