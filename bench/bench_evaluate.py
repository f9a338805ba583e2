"""Benchmark of the evaluate stage on the e547 reference example (14,102 tets), printed per metric.

    python bench/bench_evaluate.py [--baseline PATH] [--ours PATH|reference] [--repeat 2]

Evaluates a baseline (default: reconstruct_res.veg) and an ``ours`` rest shape (default:
physcomp's own optimized rest shape, computed first and not timed: task match, the
refinement alone (max_iter 0), fixed.txt; ``reference``: the reference's opt_rest.veg; or a run's
optimize/rest.vtu with that run's tetrahedralize/mesh.vtu as the baseline) with E 5e5,
nu 0.45, rho 1000, the default ground
attachment (the same 672 vertices as fixed.txt) and every metric at 512 x 512, at the example's
own size (2.5 cm; not normalized).  Prints the wall time of each step, then the reference
checks: the baseline's displacement field against that of the reference forward solve
static_eq_debug.veg (translation-free, so a normalized copy compares too), and the image L1 of
the reference's opt.veg and static_eq_debug.veg against the render of reconstruct_res.veg.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.mesh.io import read_tetmesh
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse.scene_rule import holding
from physcomp.metrics import EvaluateSettings, image_l1
from physcomp.metrics.evaluation import Conditions
from physcomp.metrics.render import frame_camera, render
from pipelines.scenes import read_vertex_list
from pipelines.evaluate import ShapeInputs, evaluate_shape

E547 = (Path(__file__).resolve().parents[2] / "shared" / "data" / "physcomp_examples"
        / "e547b70f8bb549e3ad5cea9a4eed800d")
STEPS = ("solve", "stress", "standability", "image", "fracture")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=E547, help="the e547 example folder")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="baseline rest shape (default: reconstruct_res.veg)")
    parser.add_argument("--ours", default=None,
                        help="ours rest shape: a path, or 'reference' for opt_rest.veg "
                             "(default: optimized here first, untimed)")
    parser.add_argument("--repeat", type=int, default=2, help="evaluations to time")
    args = parser.parse_args()
    if not args.data.is_dir():
        raise SystemExit(f"e547 example not found at {args.data}")
    base = read_tetmesh(args.baseline or args.data / "reconstruct_res.veg")
    material = Material(E=5e5, nu=0.45, rho=1000)
    if args.ours == "reference":
        ours = read_tetmesh(args.data / "opt_rest.veg")
    elif args.ours:
        ours = read_tetmesh(args.ours)
    else:
        fixed = np.zeros(base.n_vertices, dtype=bool)
        fixed[list(read_vertex_list(args.data / "fixed.txt"))] = True
        t0 = time.perf_counter()
        opt = optimize_rest_shape(base, material, holding(fixed), OptimizeSettings(task="match"))
        ours = base.with_vertices(opt.X_rest)
        print(f"ours: optimized here in {time.perf_counter() - t0:.1f} s (not timed below), "
              f"stress-free static {opt.summary['final_rms_m']:.2e} m RMS from the target")
    settings = EvaluateSettings()
    print(f"e547: {base.n_vertices} vertices, {base.n_tets} tets, images "
          f"{settings.image_size}x{settings.image_size}, ours = {args.ours or 'optimized here'}")

    for run in range(args.repeat):
        t0 = time.perf_counter()
        shape = evaluate_shape(ShapeInputs("e547", "reference", base, ours=ours, n_components=1),
                               Conditions(material, Scene(contact=False), evaluate=settings))
        total = time.perf_counter() - t0
        rest = total - sum(v.row["wall_s"] for v in shape.variants)
        print(f"\nrun {run + 1}: total {total:.2f} s (target render and set-up {rest:.3f} s)")
        print(f"  {'variant':9s} {'status':6s} {'iters':>5s} " + " ".join(f"{s:>12s}" for s in STEPS)
              + f" {'total':>8s}")
        for v in shape.variants:
            e = v.extra
            print(f"  {v.row['variant']:9s} {v.row['status']:6s} {e.get('iterations', 0):5d} "
                  + " ".join(f"{e.get(s + '_s', float('nan')):11.3f}s" for s in STEPS)
                  + f" {v.row['wall_s']:7.2f}s")
        metrics_s = sum(v.extra.get(s + "_s", 0.0) for v in shape.variants for s in STEPS[1:])
        print(f"  metrics other than the solve: {metrics_s:.3f} s; solves: "
              f"{sum(v.extra.get('solve_s', 0.0) for v in shape.variants):.2f} s")

    b = shape.variants[0]
    print("\nrows:")
    for v in shape.variants:
        r = v.row
        print(f"  {r['variant']:9s} mean vM {r['mean_von_mises_kpa']:.4f} kPa (vw "
              f"{v.extra['vw_mean_von_mises_kpa']:.4f}, max {v.extra['max_von_mises_kpa']:.2f}), "
              f"standable {r['standable']} margin {r['stand_margin_m'] * 1e3:.3f} mm, "
              f"image L1 {r['image_l1']:.5f}, fracture AUC {r['fracture_auc']:.4f} kPa")
    original = read_tetmesh(args.data / "reconstruct_res.veg")
    ref_disp = read_tetmesh(args.data / "static_eq_debug.veg").vertices - original.vertices
    max_disp = np.linalg.norm(ref_disp, axis=1).max()
    err = np.linalg.norm(b.arrays["static_vertices"] - base.vertices - ref_disp, axis=1).max()
    print(f"\nbaseline vs static_eq_debug.veg: max displacement error {err:.3e} m = "
          f"{100 * err / max_disp:.3f}% of the reference's max displacement {max_disp:.3e} m")
    faces = original.boundary_faces()
    camera = frame_camera(original.vertices, settings.camera)
    target, _ = render(original.vertices, faces, camera, settings.image_size)
    for name in ("opt", "static_eq_debug"):
        image, _ = render(read_tetmesh(args.data / f"{name}.veg").vertices, faces, camera,
                          settings.image_size)
        print(f"image L1 vs target: {name}.veg {image_l1(image, target):.5f}")


if __name__ == "__main__":
    main()
