"""Cost versus mesh size: one forward solve and one optimization iteration on box meshes.

    python bench/bench_scaling.py [--sizes 1000,3000,10000,30000,100000] [--quick]

A 1 m cube of 6 n^3 tets (n chosen for each target size), E 5e5, nu 0.45, rho 1000, its base
fixed (z < 5 mm, SPEC ground attachment), in a fresh child process per size.  Columns:
forward solve (cold, from the rest shape, tol 1e-6; wall and CPU time) and its Newton
iterations and parts, time per Newton iteration, one optimization iteration (the objective
and gradient at a new
Fp: warm-started equilibrium re-solve plus one adjoint solve, for an Fp step of the
optimizer's first-step size along the gradient) and peak memory.  The fitted exponent is
the least-squares slope of log time against log tets.  Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure import (E547_MATERIAL, box_mesh, box_n_for_tets, fit_exponent, measure,  # noqa: E402
                     timed_forward_solve, warm_up)

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000)
QUICK_SIZES = (1_000, 3_000, 10_000, 30_000)


def job_size(target_tets: int) -> dict:
    """Forward solve and one optimization iteration of the smallest box of >= target_tets."""
    from physcomp.inverse import OptimizeSettings
    from physcomp.inverse import parameters as fp
    from physcomp.inverse.objective import FpEquilibria, FpObjective
    from physcomp.fem.scene import Scene, fixed_mask
    from physcomp.fem.newton import NewtonSolver
    from physcomp.fem.problem import StaticProblem

    warm_up()
    mesh = box_mesh(box_n_for_tets(target_tets))
    fixed = fixed_mask(mesh, Scene())
    r = timed_forward_solve(mesh, E547_MATERIAL, fixed)
    settings = OptimizeSettings(task="match")
    problem = StaticProblem.create(mesh, E547_MATERIAL, fixed)
    equilibria = FpEquilibria(NewtonSolver.for_problem(problem), problem, settings.trial_newton_cap)
    equilibria.x = r.pop("x")                      # start from the converged equilibrium
    objective = FpObjective(equilibria, mesh.vertices, settings, fp.element_laplacian(mesh.tets), None)
    p = fp.identity_params(mesh.n_tets)
    _, g = objective(p)
    step = settings.first_step * g / np.abs(g).max()
    p_new = fp.eigenvalue_floor(p - step, settings.eig_floor)[0]
    its = equilibria.newton_iterations
    t0 = time.perf_counter()
    objective(p_new)
    return {**r, "opt_iter_s": time.perf_counter() - t0,
            "opt_newton_iterations": equilibria.newton_iterations - its}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=None, help="comma-separated target tet counts")
    parser.add_argument("--quick", action="store_true", help="up to 30k tets")
    args = parser.parse_args(argv)
    sizes = ([int(s) for s in args.sizes.split(",")] if args.sizes
             else QUICK_SIZES if args.quick else SIZES)
    print("scaling with mesh size (box meshes, E 5e5, one child process per size)")
    head = (f"{'tets':>7s} {'verts':>6s} {'solve s':>8s} {'CPU s':>7s} {'Newton':>6s} {'s/Newton':>8s} "
            f"{'assembly':>8s} {'factor':>7s} {'rest':>6s} {'opt it s':>8s} {'optN':>4s} {'peak MB':>8s}")
    print(head)
    rows = []
    for n in sizes:
        r = measure(job_size, n)
        rows.append(r)
        print(f"{r['n_tets']:7d} {r['n_vertices']:6d} {r['solve_s']:8.2f} {r['solve_cpu_s']:7.2f} "
              f"{r['newton_iterations']:6d} "
              f"{r['solve_s'] / max(r['newton_iterations'], 1):8.3f} {r['assembly_s']:8.2f} "
              f"{r['factorization_s']:7.2f} {r['rest_s']:6.2f} {r['opt_iter_s']:8.2f} "
              f"{r['opt_newton_iterations']:4d} {r['peak_rss_mb']:8.0f}", flush=True)
    if len(rows) >= 2:
        tets = np.array([r["n_tets"] for r in rows])
        per_newton = np.array([r["solve_s"] / max(r["newton_iterations"], 1) for r in rows])
        print(f"fitted exponent (time ~ tets^k): forward solve k = "
              f"{fit_exponent(tets, [r['solve_s'] for r in rows]):.2f} (wall), "
              f"{fit_exponent(tets, [r['solve_cpu_s'] for r in rows]):.2f} (CPU), per Newton iteration "
              f"k = {fit_exponent(tets, per_newton):.2f}, one optimization iteration k = "
              f"{fit_exponent(tets, [r['opt_iter_s'] for r in rows]):.2f}")


if __name__ == "__main__":
    main()
