"""Peak memory of a 200k-tet forward solve (target: under 8 GB).

    python bench/bench_memory.py [--tets 200000] [--limit-gb 8]

Solves the static equilibrium of a 1 m box of at least 200k tets (215,622) (E 5e5, nu 0.45, rho 1000, base
fixed) in a fresh child process and prints its peak resident memory (ru_maxrss, the whole
process), wall time, Newton iterations and the time split.  Exit code 1 when the peak is over
the limit (memory is a hard target; wall time is only printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure import (E547_MATERIAL, box_mesh, box_n_for_tets, measure,  # noqa: E402
                     timed_forward_solve, warm_up)


def job_solve(target_tets: int) -> dict:
    from physcomp.fem.scene import Scene, fixed_mask

    warm_up()
    mesh = box_mesh(box_n_for_tets(target_tets))
    r = timed_forward_solve(mesh, E547_MATERIAL, fixed_mask(mesh, Scene()))
    r.pop("x")
    return r


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tets", type=int, default=200_000, help="target tet count")
    parser.add_argument("--limit-gb", type=float, default=8.0, help="peak memory target [GB]")
    args = parser.parse_args()
    r = measure(job_solve, args.tets)
    peak_gb = r["peak_rss_mb"] / 1024.0
    print(f"forward solve of a box of {r['n_tets']} tets ({r['n_vertices']} vertices): "
          f"{'converged' if r['converged'] else 'NOT converged'} in {r['newton_iterations']} Newton "
          f"iterations ({r['linear_solver']}), {r['solve_s']:.1f} s (assembly {r['assembly_s']:.1f} s, "
          f"factorization {r['factorization_s']:.1f} s, rest {r['rest_s']:.1f} s), "
          f"child wall {r['wall_s']:.1f} s")
    verdict = "within" if peak_gb < args.limit_gb else "OVER"
    print(f"peak memory {peak_gb:.2f} GB: {verdict} the {args.limit_gb:g} GB target")
    if peak_gb >= args.limit_gb:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
