"""The machine factor: how long this machine takes for the project's own mix of work, against
the reference machine (factor 1.0).

    python bench/calibrate.py [--repeats 7]

The workload is fixed: a 1 m box of 6 * 16^3 = 24,576 tets (4,913 vertices, base fixed, E 5e5
Pa, nu 0.45, rho 1000) at a fixed smooth displacement field, and on it the parts of a Newton
iteration: the element kernels (elastic energy, element forces, the exact and the PSD-projected
Hessians assembled into the sparse matrix) and one CHOLMOD numeric factorization of its
stiffness (the symbolic analysis made once beforehand), with one BLAS thread (as the solver
runs).  Each part runs ``--repeats`` times; its best time counts (the least disturbed by
other processes).  The machine factor is the sum of the parts' best times over
:data:`REFERENCE_SECONDS`: 2.0 means this machine takes twice the reference's time, so a
figure measured on the reference at t seconds is expected to take 2 t here.  Prints each
part, its factor, and the machine factor; `bench/run_all.py --check` uses it.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure import E547_MATERIAL, box_mesh  # noqa: E402

#: The box's subdivision (6 n^3 tets).
BOX_N = 16
#: Best seconds of each part on the reference machine, measured with this script: the shared
#: 2-core AMD EPYC VM of this project (24 GiB, Python 3.11, numpy 2.4, CHOLMOD of SuiteSparse
#: 5.12 with OpenBLAS) on 2026-12-19, at a load average of 10-25 (best of 7: the least
#: disturbed runs; two runs agreed within 4 %).  Fixed once: every factor, and so every
#: figure's, is relative to it (docs/tradeoff.md, "Machine factor").
REFERENCE_PARTS = {
    "energy": 0.00065,
    "forces": 0.0020,
    "hessian exact": 0.0181,
    "hessian projected": 0.1714,
    "factorization": 0.2787,
}
#: Their sum [s]: the reference machine's time for the whole workload (factor 1.0).
REFERENCE_SECONDS = sum(REFERENCE_PARTS.values())


def _displacement(vertices: np.ndarray) -> np.ndarray:
    """A fixed smooth displacement field (N, 3) [m]: a 2 % bend and twist of the unit box."""
    x, y, z = vertices.T
    return 0.02 * np.stack([z * z * np.sin(np.pi * y), z * np.cos(np.pi * x) * z,
                            -0.5 * z * z * x], axis=1)


def _best(func, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return min(times)


def part_seconds(repeats: int = 7) -> dict[str, float]:
    """Best seconds of each part of the workload (:data:`REFERENCE_PARTS`' keys)."""
    from physcomp.fem.energy import displacement_potential, displacement_residual, newton_matrix
    from physcomp.fem.linsolve import SymmetricSolver, blas_threads
    from physcomp.fem.problem import StaticProblem
    from physcomp.fem.scene import Scene, fixed_mask

    mesh = box_mesh(BOX_N)
    problem = StaticProblem.create(mesh, E547_MATERIAL, fixed_mask(mesh, Scene()))
    u = _displacement(mesh.vertices)
    solver = SymmetricSolver("auto")
    A = newton_matrix(problem, u, lower=solver.lower)
    with blas_threads(1):
        solver.factorize(A)          # symbolic analysis, and numba's kernels loaded
        newton_matrix(problem, u, project=True, lower=solver.lower)
        return {
            "energy": _best(lambda: displacement_potential(problem, u), repeats),
            "forces": _best(lambda: displacement_residual(problem, u), repeats),
            "hessian exact": _best(lambda: newton_matrix(problem, u, lower=solver.lower),
                                   repeats),
            "hessian projected": _best(lambda: newton_matrix(problem, u, project=True,
                                                             lower=solver.lower), repeats),
            "factorization": _best(lambda: solver.factorize(A), repeats),
        }


def machine_factor(repeats: int = 7) -> tuple[float, dict[str, float]]:
    """(this machine's time for the workload over the reference's, the parts' best seconds)."""
    parts = part_seconds(repeats)
    return sum(parts.values()) / REFERENCE_SECONDS, parts


def main(argv=None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="runs of each part (best counts)")
    args = parser.parse_args(argv)
    factor, parts = machine_factor(args.repeats)
    from physcomp.fem.linsolve import SymmetricSolver

    print(f"calibration workload: {6 * BOX_N ** 3} tets, best of {args.repeats}, "
          f"{SymmetricSolver('auto').backend}, {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}")
    for name, seconds in parts.items():
        print(f"  {name:18s} {seconds * 1e3:8.1f} ms   reference {REFERENCE_PARTS[name] * 1e3:7.1f} ms"
              f"   x{seconds / REFERENCE_PARTS[name]:.2f}")
    print(f"machine factor {factor:.2f} (1.0 = the reference machine; {sum(parts.values()):.3f} s "
          f"against {REFERENCE_SECONDS:.3f} s)")
    return factor


if __name__ == "__main__":
    main()
