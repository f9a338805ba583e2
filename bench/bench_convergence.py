"""Newton's convergence range on the reference example (issue 3 acceptance).

Solves the e547 forward problem (its own 2.5 cm size, default attachment) for E from 5e3 to
1e9 Pa and nu from 0 to 0.49 and prints, per case, whether Newton converged, its iterations,
final relative residual, max displacement and wall time; and (with --meshes) the same at the
default material for tet meshes given on the command line (e.g. tetrahedralized shared meshes).

    python bench/bench_convergence.py [--meshes OUT1.vtu OUT2.vtu ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.mesh.io import read_tetmesh
from physcomp.fem.scene import Scene, fixed_mask
from physcomp.fem.newton import solve_static

E547 = (Path(__file__).resolve().parents[1].parent / "shared" / "data" / "physcomp_examples"
        / "e547b70f8bb549e3ad5cea9a4eed800d" / "reconstruct_res.veg")


def row(name, mesh, material):
    fixed = fixed_mask(mesh, Scene())
    res = solve_static(mesh, material, fixed)
    disp = np.linalg.norm(res.x - mesh.vertices, axis=1).max()
    print(f"{name:28s} {material.E:9.1e} {material.nu:5.2f} {str(res.converged):>9s} "
          f"{res.iterations:5d} {res.rel_residual:10.2e} {disp:12.4e} {res.wall_s:8.2f}  {res.message}",
          flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="*", default=[], type=Path)
    ap.add_argument("--E", nargs="*", type=float, default=[5e3, 5e4, 5e5, 1e7, 1e9])
    ap.add_argument("--nu", nargs="*", type=float, default=[0.0, 0.3, 0.45, 0.49])
    args = ap.parse_args()
    print(f"{'mesh':28s} {'E [Pa]':>9s} {'nu':>5s} {'converged':>9s} {'iters':>5s} "
          f"{'residual':>10s} {'max disp [m]':>12s} {'wall [s]':>8s}")
    if E547.is_file():
        mesh = read_tetmesh(E547)
        for E in args.E:
            for nu in args.nu:
                row("e547", mesh, Material(E=E, nu=nu))
    else:
        print(f"skipped e547: {E547} not found")
    for path in args.meshes:
        row(path.name, read_tetmesh(path), Material())
    return 0


if __name__ == "__main__":
    sys.exit(main())
