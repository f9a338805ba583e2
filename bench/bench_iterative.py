"""Where an iterative solver would pay: CHOLMOD against pyamg-preconditioned CG on box meshes.

    python bench/bench_iterative.py [--sizes 100000,200000,400000] [--rtol 1e-8]

One Newton linear solve per box mesh (a 1 m cube of 6 n^3 tets, base fixed, E 5e5, nu 0.45,
rho 1000): the free-DOF Newton matrix at a fixed smooth displacement, PSD-projected (the
convex-projected Hessian, positive semi-definite by construction), against the gravity load.
CHOLMOD: the symbolic analysis, the numeric factorization (and the nonzeros of its factor L:
the fill) and the triangular solves; pyamg: the smoothed-aggregation hierarchy (the six rigid
modes as near-null space, a sparse LU on the coarsest level) and CG to ``--rtol`` of the
right-hand side, with one BLAS thread like CHOLMOD.  Both report CPU
seconds of this process (robust to other processes on the machine) and wall seconds, and
the relative residual and the difference from the CHOLMOD solution.  Each size runs in a
fresh child process (bench/measure.py; its peak memory is the larger of both solvers').
Needs pyamg (pip install pyamg: not a dependency of physcomp).  Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibrate import _displacement  # noqa: E402
from measure import E547_MATERIAL, box_mesh, box_n_for_tets, measure  # noqa: E402

SIZES = (100_000, 200_000, 400_000)


def _timed(func):
    t0, c0 = time.perf_counter(), time.process_time()
    out = func()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _rigid_modes(problem) -> np.ndarray:
    """The six rigid-body modes (n_free, 6) restricted to the free DOFs."""
    x = problem.reference - problem.reference.mean(axis=0)
    modes = np.zeros((len(x), 3, 6))
    for k in range(3):
        modes[:, k, k] = 1.0
    modes[:, :, 3] = np.stack([np.zeros(len(x)), -x[:, 2], x[:, 1]], axis=1)
    modes[:, :, 4] = np.stack([x[:, 2], np.zeros(len(x)), -x[:, 0]], axis=1)
    modes[:, :, 5] = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    return modes.reshape(-1, 6)[problem.pattern.free_dofs]


def job_size(target_tets: int, rtol: float) -> dict:
    import pyamg
    import scipy.sparse as sp
    from sksparse import cholmod

    from physcomp.fem.energy import displacement_residual, newton_matrix
    from physcomp.fem.linsolve import blas_threads
    from physcomp.fem.problem import StaticProblem
    from physcomp.fem.scene import Scene, fixed_mask

    mesh = box_mesh(box_n_for_tets(target_tets))
    problem = StaticProblem.create(mesh, E547_MATERIAL, fixed_mask(mesh, Scene()))
    u = _displacement(mesh.vertices)
    A = sp.csc_matrix(newton_matrix(problem, u, project=True))
    b = -displacement_residual(problem, u)
    out = {"n_tets": mesh.n_tets, "n_dofs": A.shape[0], "nnz_A": A.nnz}
    with blas_threads(1):
        sym, out["analyze_wall"], out["analyze_cpu"] = _timed(
            lambda: cholmod.analyze(A, mode="supernodal"))
        factor, out["factor_wall"], out["factor_cpu"] = _timed(lambda: sym.cholesky(A))
        x_direct, out["chol_solve_wall"], out["chol_solve_cpu"] = _timed(lambda: factor(b))
        L = factor.L()
        out["nnz_L"] = L.nnz
        del L, factor, sym
        B = _rigid_modes(problem)
        # one BLAS thread here too: more make the coarse solves ~10x slower on 2 cores
        ml, out["amg_setup_wall"], out["amg_setup_cpu"] = _timed(
            lambda: pyamg.smoothed_aggregation_solver(A.tocsr(), B=B, max_coarse=500,
                                                      coarse_solver="splu"))
        residuals: list = []
        x_amg, out["amg_solve_wall"], out["amg_solve_cpu"] = _timed(
            lambda: ml.solve(b, tol=rtol, accel="cg", maxiter=500, residuals=residuals))
    out["cg_iterations"] = len(residuals) - 1
    out["amg_rel_residual"] = float(np.linalg.norm(A @ x_amg - b) / np.linalg.norm(b))
    out["amg_vs_direct"] = float(np.linalg.norm(x_amg - x_direct) / np.linalg.norm(x_direct))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)), help="target tet counts")
    parser.add_argument("--rtol", type=float, default=1e-8, help="CG tolerance (relative)")
    args = parser.parse_args(argv)
    print(f"{'tets':>8s} {'DOFs':>8s} {'nnz L/A':>7s} {'chol cpu s':>10s} {'(analyze':>8s} "
          f"{'factor':>7s} {'solve)':>7s} {'amg cpu s':>9s} {'(setup':>7s} {'cg)':>6s} "
          f"{'CG its':>6s} {'rel res':>8s} {'vs chol':>8s} {'peak MB':>8s}")
    for n in (int(s) for s in args.sizes.split(",")):
        r = measure(job_size, n, args.rtol)
        chol = r["analyze_cpu"] + r["factor_cpu"] + r["chol_solve_cpu"]
        amg = r["amg_setup_cpu"] + r["amg_solve_cpu"]
        print(f"{r['n_tets']:8d} {r['n_dofs']:8d} {r['nnz_L'] / r['nnz_A']:7.1f} {chol:10.2f} "
              f"{r['analyze_cpu']:8.2f} {r['factor_cpu']:7.2f} {r['chol_solve_cpu']:7.2f} "
              f"{amg:9.2f} {r['amg_setup_cpu']:7.2f} {r['amg_solve_cpu']:6.2f} "
              f"{r['cg_iterations']:6d} {r['amg_rel_residual']:8.1e} {r['amg_vs_direct']:8.1e} "
              f"{r['peak_rss_mb']:8.0f}", flush=True)


if __name__ == "__main__":
    main()
