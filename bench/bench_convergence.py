"""Newton's convergence range on the reference example (issue 3 acceptance).

Solves the e547 forward problem (its own 2.5 cm size, default attachment) for E from 5e3 to
1e9 Pa and nu from 0 to 0.49 and prints, per case, whether Newton converged, its Newton
iterations (one factorization each, plus one more for each projected iteration), chord steps
(which reuse a factorization), final relative residual, max displacement, wall and CPU time;
and (with --meshes) the same at the default material for tet meshes given on the command
line (e.g. tetrahedralized shared meshes).  ``--warm`` starts each solve of a sweep over E
(at one nu) from the previous solution instead of the rest shape.

    python bench/bench_convergence.py [--warm] [--meshes OUT1.vtu OUT2.vtu ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.mesh.io import read_tetmesh
from physcomp.fem.scene import Scene, fixed_mask
from physcomp.fem.newton import solve_static

E547 = (Path(__file__).resolve().parents[1].parent / "shared" / "data" / "physcomp_examples"
        / "e547b70f8bb549e3ad5cea9a4eed800d" / "reconstruct_res.veg")


def row(name, mesh, material, x0=None):
    """Solve one case, print its line, return the solution (N, 3) [m]."""
    fixed = fixed_mask(mesh, Scene())
    cpu = time.process_time()
    res = solve_static(mesh, material, fixed, x0=x0)
    cpu = time.process_time() - cpu
    disp = np.linalg.norm(res.x - mesh.vertices, axis=1).max()
    factorizations = res.iterations + res.projected_iterations
    print(f"{name:28s} {material.E:9.1e} {material.nu:5.2f} {str(res.converged):>9s} "
          f"{res.iterations:5d} {res.chord_steps:5d} {factorizations:7d} {res.rel_residual:10.2e} "
          f"{disp:12.4e} {res.wall_s:8.2f} {cpu:7.2f}  {res.message}", flush=True)
    return res.x, res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="*", default=[], type=Path)
    ap.add_argument("--E", nargs="*", type=float, default=[5e3, 5e4, 5e5, 1e7, 1e9])
    ap.add_argument("--nu", nargs="*", type=float, default=[0.0, 0.3, 0.45, 0.49])
    ap.add_argument("--warm", action="store_true", help="warm-start each E of a sweep")
    args = ap.parse_args()
    print(f"{'mesh':28s} {'E [Pa]':>9s} {'nu':>5s} {'converged':>9s} {'iters':>5s} {'chord':>5s} "
          f"{'factor.':>7s} {'residual':>10s} {'max disp [m]':>12s} {'wall [s]':>8s} {'CPU [s]':>7s}")
    totals = np.zeros(3)
    if E547.is_file():
        mesh = read_tetmesh(E547)
        for nu in args.nu:
            x0 = None
            for E in sorted(args.E, reverse=args.warm):     # a warm sweep goes stiff to soft
                x, res = row("e547" + (" (warm)" if x0 is not None else ""), mesh,
                             Material(E=E, nu=nu), x0)
                totals += (res.iterations, res.chord_steps, res.iterations + res.projected_iterations)
                x0 = x if args.warm and res.converged else None
        print(f"total over e547: {int(totals[0])} Newton iterations, {int(totals[1])} chord steps, "
              f"{int(totals[2])} factorizations")
    else:
        print(f"skipped e547: {E547} not found")
    for path in args.meshes:
        row(path.name, read_tetmesh(path), Material())
    return 0


if __name__ == "__main__":
    sys.exit(main())
