"""The benchmark suite in one command: per stage and mesh, wall time, peak memory and the targets.

    python bench/run_all.py [--quick] [--only tetrahedralize,simulate,optimize,evaluate,scaling]
                            [--meshes spot.obj,bob_tri.obj] [--profile paper] [--opt-iter N]
    python bench/run_all.py --check [--figures ID,...]

``--check`` reruns the README's timed figures (bench/expected_times.yaml) and prints each
measured time beside the README's, scaled by this machine's factor (bench/calibrate.py), and
their ratio (bench/check.py).

Each measurement runs in a fresh child process (bench/measure.py): ``wall s`` is the whole call,
``peak MB`` the child's peak resident memory (ru_maxrss, interpreter included).  Stages:

- tetrahedralize: each mesh of ../shared/data/meshes named by --meshes, at the resolution of
  the profile (fast with --quick);
- simulate: the e547 forward solve (reconstruct_res.veg, E 5e5, nu 0.45, rho 1000, fixed.txt),
  split into setup, assembly, factorization and the rest, with its Newton iterations and its
  distance from the reference solve static_eq_debug.veg; and the forward solve of each
  tetrahedralized mesh (1 m, E 5e5, the default ground attachment);
- optimize: the e547 rest shape (task match, the profile's optimizer and budget; 3 Fp
  iterations with --quick): RMS / max distance of the stress-free static shape of the rest
  shape from the target (always by a cold solve of the rest shape, verify_cold), the
  Fp-equilibrium RMS, iterations, equilibrium solves;
- evaluate: the five metrics of e547 (baseline and the reference's opt_rest.veg as ours);
- scaling: bench/bench_scaling.py (forward solve and one optimization iteration, 1k-100k tets,
  with the fitted exponents; up to 30k tets with --quick).

Benchmarks print; they assert nothing about time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure import (E547, E547_MATERIAL, MESHES, e547_fixed, measure,  # noqa: E402
                     timed_forward_solve, warm_up)

STAGES = ("tetrahedralize", "simulate", "optimize", "evaluate", "scaling")


def job_tetrahedralize(path: str, resolution: str, out: str) -> dict:
    from physcomp.mesh.tetrahedralize import load_profile
    from pipelines.tetrahedralize import tetrahedralize_file

    rec = tetrahedralize_file(path, out, load_profile(resolution))
    return {"n_tets": rec["n_tets"],
            "figures": f"{resolution}: {rec['n_vertices']} vertices, min dihedral "
                       f"{rec['min_dihedral_deg']:.1f} deg, mesher {rec['timings_s']['mesher']:.1f} s"}


def _split(r: dict) -> str:
    return (f"{r['newton_iterations']} Newton its ({'converged' if r['converged'] else 'NOT converged'}"
            f", {r['linear_solver']}): setup {r['setup_s']:.2f} s, assembly {r['assembly_s']:.2f} s, "
            f"factorization {r['factorization_s']:.2f} s, rest {r['rest_s']:.2f} s")


def job_simulate_e547() -> dict:
    warm_up()
    from physcomp.mesh.io import read_tetmesh

    mesh = read_tetmesh(E547 / "reconstruct_res.veg")
    r = timed_forward_solve(mesh, E547_MATERIAL, e547_fixed(mesh.n_vertices))
    ref = read_tetmesh(E547 / "static_eq_debug.veg").vertices
    ref_disp = np.linalg.norm(ref - mesh.vertices, axis=1).max()
    gap = np.linalg.norm(r.pop("x") - ref, axis=1).max() / ref_disp
    return {**r, "figures": _split(r) + f"; max distance from static_eq_debug.veg "
                                        f"{100 * gap:.3f}% of its max displacement"}


def job_simulate_mesh(tet_path: str) -> dict:
    warm_up()
    from physcomp.mesh.io import read_tetmesh
    from physcomp.fem.scene import Scene, fixed_mask

    mesh = read_tetmesh(tet_path)
    r = timed_forward_solve(mesh, E547_MATERIAL, fixed_mask(mesh, Scene()))
    disp = np.linalg.norm(r.pop("x") - mesh.vertices, axis=1).max()
    return {**r, "figures": _split(r) + f"; max displacement {disp:.3g} m"}


def job_optimize_e547(profile: str, max_iter: int | None) -> dict:
    warm_up()
    from physcomp.mesh.io import read_tetmesh
    from physcomp.inverse import optimize_rest_shape
    from physcomp.inverse.scene_rule import holding
    from physcomp.settings import replace
    from pipelines.config import load_settings

    s = load_settings(profile)
    # verify_cold: the figure is always an independent cold solve of the rest shape.
    settings = replace(s.optimize, {"task": "match", "verify_cold": True,
                                    **({"max_iter": max_iter} if max_iter else {})})
    mesh = read_tetmesh(E547 / "reconstruct_res.veg")
    res = optimize_rest_shape(mesh, E547_MATERIAL, holding(e547_fixed(mesh.n_vertices)), settings,
                              s.solver)
    m = res.summary
    fp_rms = m["fp_equilibrium_rms_m"]
    return {"n_tets": mesh.n_tets,
            "figures": f"{profile} {settings.method}, max_iter {settings.max_iter}: stress-free "
                       f"static RMS {m['final_rms_m']:.2e} m / max {m['final_max_m']:.2e} m (from "
                       f"{m['initial_rms_m']:.2e}), {m['optimize_status']} by {m['method']}, "
                       + (f"Fp-equilibrium RMS {fp_rms:.2e} m, " if fp_rms is not None else "")
                       + f"{m['fp_iterations']} Fp + {m['refine_iterations']} refine its, "
                       f"{m['equilibrium_solves']} equilibrium solves, Fp stage "
                       f"{m['fp_seconds']:.1f} s ({m['stop_reason']}), times {m['timings_s']}"}


def job_evaluate_e547() -> dict:
    warm_up()
    from physcomp.mesh.io import read_tetmesh
    from physcomp.fem.scene import Scene
    from physcomp.metrics.evaluation import Conditions
    from pipelines.evaluate import ShapeInputs, evaluate_shape

    base = read_tetmesh(E547 / "reconstruct_res.veg")
    ours = read_tetmesh(E547 / "opt_rest.veg")
    shape = evaluate_shape(ShapeInputs("e547", "reference", base, ours=ours, n_components=1),
                           Conditions(E547_MATERIAL, Scene(contact=False)))
    parts = []
    for v in shape.variants:
        r = v.row
        parts.append(f"{r['variant']} {r['status']} {r['wall_s']:.1f} s (solve "
                     f"{v.extra.get('solve_s', float('nan')):.1f} s): stress "
                     f"{r['mean_von_mises_kpa']:.3g} kPa, L1 {r['image_l1']:.4f}, "
                     f"standable {r['standable']}")
    return {"n_tets": base.n_tets, "figures": "; ".join(parts)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budgets (a few minutes)")
    parser.add_argument("--only", default=",".join(STAGES), help="comma-separated stages")
    parser.add_argument("--meshes", default="spot.obj", help="meshes of ../shared/data/meshes")
    parser.add_argument("--profile", default="paper", help="profile of optimize (fast with --quick)")
    parser.add_argument("--opt-iter", type=int, default=None, help="Fp iteration budget override")
    parser.add_argument("--check", action="store_true",
                        help="rerun the README's timed figures against bench/expected_times.yaml")
    parser.add_argument("--figures", default="", help="with --check: the figure ids to rerun")
    args = parser.parse_args()
    if args.check:
        import check

        check.check([f.strip() for f in args.figures.split(",") if f.strip()] or None)
        return
    stages = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise SystemExit(f"unknown stage(s) {', '.join(unknown)} (known: {', '.join(STAGES)})")
    if not E547.is_dir() or not MESHES.is_dir():
        raise SystemExit(f"shared data not found at {E547.parents[1]}: nothing to benchmark")
    profile = "fast" if args.quick else args.profile
    opt_iter = args.opt_iter or (3 if args.quick else None)
    resolutions = ["fast"] if args.quick else ["fast", "paper"]
    work = Path(tempfile.mkdtemp(prefix="physcomp_bench_"))
    jobs = []
    tet_paths = []
    for name in (m.strip() for m in args.meshes.split(",") if m.strip()):
        for res in resolutions:
            out = work / f"{Path(name).stem}_{res}.vtu"
            tet_paths.append((f"{name} ({res})", out))
            if "tetrahedralize" in stages or "simulate" in stages:
                jobs.append(("tetrahedralize", f"{name} ({res})", job_tetrahedralize,
                             (str(MESHES / name), res, str(out))))
    if "simulate" in stages:
        jobs.append(("simulate", "e547", job_simulate_e547, ()))
        jobs += [("simulate", label, job_simulate_mesh, (str(p),)) for label, p in tet_paths]
    if "optimize" in stages:
        jobs.append(("optimize", "e547", job_optimize_e547, (profile, opt_iter)))
    if "evaluate" in stages:
        jobs.append(("evaluate", "e547", job_evaluate_e547, ()))

    rows = []
    print(f"physcomp benchmarks ({'quick' if args.quick else 'full'}), work files in {work}")
    for stage, mesh, func, fargs in jobs:
        t0 = time.perf_counter()
        try:
            r = measure(func, *fargs)
        except Exception as exc:  # a failed measurement is a row, not the end of the suite
            r = {"wall_s": time.perf_counter() - t0, "figures": f"FAILED: {exc}"}
        rows.append((stage, mesh, r))
        print(f"  {stage:14s} {mesh:24s} {r['wall_s']:8.1f} s  {r.get('peak_rss_mb', 0):7.0f} MB",
              flush=True)

    print(f"\n{'stage':14s} {'mesh':24s} {'tets':>7s} {'wall s':>8s} {'peak MB':>8s}  figures")
    for stage, mesh, r in rows:
        print(f"{stage:14s} {mesh:24s} {r.get('n_tets', 0):7d} {r['wall_s']:8.1f} "
              f"{r.get('peak_rss_mb', 0):8.0f}  {r['figures']}")
    if "scaling" in stages:
        import bench_scaling

        print()
        bench_scaling.main(["--quick"] if args.quick else [])


if __name__ == "__main__":
    main()
