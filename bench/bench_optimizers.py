"""Optimizer comparison on the reference matching example (issue 4): loss versus wall time.

Runs the Fp stage with each optimizer (gd = the reference's plain gradient steps, adam,
lbfgs; method fp) under the same wall-time budget, then L-BFGS followed by the rest refinement,
the default (method inverse: inverse statics, the Fp stage only where it does not converge) and
Gauss-Newton through forward solves alone, each verified
by a cold stress-free solve of its rest shape; prints a table and writes
bench/out/optimizers.csv and bench/out/optimizers.png (loss and RMS of the static shape
versus time).  The default row is the issue-14 target (matching in seconds).

    python bench/bench_optimizers.py [--budget 60]

Needs ../shared/data (the e547 example). E 5e5, nu 0.45, rho 1000, fixed = its fixed.txt.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from physcomp.fem.material import Material
from physcomp.mesh.io import read_tetmesh
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse.scene_rule import holding
from pipelines.scenes import read_vertex_list

ROOT = Path(__file__).resolve().parents[1]
E547 = ROOT.parent / "shared" / "data" / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="Fp-stage wall time per optimizer [s]")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out")
    args = ap.parse_args()
    if not E547.is_dir():
        print(f"skipped: {E547} not found")
        return 0
    mesh = read_tetmesh(E547 / "reconstruct_res.veg")
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[list(read_vertex_list(E547 / "fixed.txt"))] = True
    material = Material(E=5e5, nu=0.45, rho=1000)
    fp = dict(task="match", method="fp", max_iter=100000, max_seconds=args.budget, refine=False,
              verify_cold=False)
    runs = {
        "gd (reference)": OptimizeSettings(optimizer="gd", **fp),
        "adam": OptimizeSettings(optimizer="adam", **fp),
        "lbfgs": OptimizeSettings(optimizer="lbfgs", **fp),
        "lbfgs 3 + refine": OptimizeSettings(task="match", method="fp", max_iter=3),
        "default: inverse statics (Fp only where it fails)": OptimizeSettings(task="match"),
        "refinement only (gauss-newton)": OptimizeSettings(task="match", max_iter=0,
                                                           refine_method="gauss-newton"),
    }
    rows, table = [], []
    for name, settings in runs.items():
        t0 = time.perf_counter()
        res = optimize_rest_shape(mesh, material, holding(fixed), settings)
        wall = time.perf_counter() - t0
        for h in res.history:
            rows.append({"optimizer": name, "phase": "fp", "wall_s": h["wall_s"], "loss": h["loss"],
                         "rms_m": h["rms_m"]})
        offset = res.summary["fp_seconds"]
        for h in res.refine_history:
            err = h.get("rms_m", h.get("gap_m"))   # inverse statics: the gap estimate of it
            rows.append({"optimizer": name, "phase": "refine", "wall_s": offset + h["wall_s"],
                         "loss": 0.5 * len(mesh.vertices) * err ** 2, "rms_m": err})
        s = res.summary
        table.append({"optimizer": name, "status": s["optimize_status"],
                      "fp_iterations": s["fp_iterations"],
                      "equilibrium_solves": s["equilibrium_solves"],
                      "fp_equilibrium_rms_m": s["fp_equilibrium_rms_m"],
                      "stress_free_rms_m": s["final_rms_m"], "stress_free_max_m": s["final_max_m"],
                      "wall_s": wall})
        print(f"{name}: done in {wall:.1f} s", file=sys.stderr, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(args.out / "optimizers.csv", index=False)
    summary = pd.DataFrame(table)
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    _plot(pd.DataFrame(rows), args.out / "optimizers.png")
    return 0


def _plot(frame: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, g in frame.groupby("optimizer", sort=False):
        ax.plot(g["wall_s"], g["rms_m"], marker=".", label=name)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("RMS of the static shape to the target [m]\n(inverse statics: its gap estimate)")
    ax.set_yscale("log")
    ax.set_title("e547 matching: optimizer comparison")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
