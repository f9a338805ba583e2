"""Agreement of the two standability verdicts, support polygon and rigid body (MuJoCo), and cost.

    python bench/bench_rigid.py [OUT ...]

Shapes: leaning columns at the 5 cm default size with known margins, the reference examples'
shapes (e547 and the unicorn, before and after optimization) as stored, and the static shape of
every ok row of each run folder OUT (OUT/metrics.h5; the tets come from the meshes the run
recorded).  For the rows of a run the stored rigid-body tilt is compared with the recomputed one
(two runs must give the same tilt).  Per shape it prints the support-polygon verdict and margin
[mm], the rigid-body verdict, final and largest tilt [deg], how far the body slid [mm], the hull's
vertex count and the CPU time of the rigid-body test [s], and the verdict again with a 5 times
finer time step and stiffer contact (``fine``: dt 2e-4 s, contact time constant 1 ms), which
shows whether a verdict is a numerical artefact; then the agreement (also with the support
polygon at narrower contact bands) and the disagreements, each with the hull facet straight below
the centre of mass (the first one the body rocks onto).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from scipy.spatial import ConvexHull

from physcomp.mesh.io import read_tetmesh
from physcomp.mesh.tetmesh import box_mesh
from physcomp.metrics import standability, tet_masses
from physcomp.metrics.rigid import RigidSettings, rigid_body, simulate_standing
from pipelines.tables import read_metrics_h5

EXAMPLES = Path(__file__).resolve().parents[2] / "shared" / "data" / "physcomp_examples"
REFERENCE = {"e547b70f8bb549e3ad5cea9a4eed800d": ("reconstruct_res", "static_eq_debug", "opt",
                                                 "opt_rest"),
             "unicorn": ("make_it_stand_init_flattened", "stand_opt_rest", "stand_opt")}


def columns():
    """Leaning 1 x 1 x 6 cm columns whose centre of mass projects 0 to 1.5 half widths off."""
    for offset in (0.0, 0.5, 0.9, 0.98, 1.02, 1.1, 1.5):
        col = box_mesh(1, 1, 6, size=(0.01, 0.01, 0.06))
        x = col.vertices + np.outer(col.vertices[:, 2], [offset * 0.005 / 0.03, 0.0, 0.0])
        yield f"column, CoM {offset:.2f} half widths off", x, col, 1000.0, None


def references():
    for folder, names in REFERENCE.items():
        for name in names:
            path = EXAMPLES / folder / f"{name}.veg"
            if path.is_file():
                mesh = read_tetmesh(path)
                yield f"{folder[:8]}/{name}", mesh.vertices, mesh, 1000.0, None


def run_rows(out: Path):
    """The ok rows of a run folder: (name, static x, rest mesh, rho, stored row)."""
    data = read_metrics_h5(out / "metrics.h5")
    for row in data.frame[data.frame["status"] == "ok"].to_dict("records"):
        key = (row["shape_id"], row["variant"])
        settings = data.settings[row["shape_id"]]
        mesh = read_tetmesh(settings["tet_path" if row["variant"] == "baseline" else "rest_path"])
        yield (f"{key[0]}/{key[1]}", data.arrays[key]["static_vertices"], mesh,
               settings["material"]["rho"], row)


def facet_below(hull_points: np.ndarray, com: np.ndarray) -> tuple[float, float]:
    """The hull facet straight below the centre of mass: its tilt from horizontal [deg] and how
    high its highest corner lies above the lowest point [m] (where a rigid body first rocks to)."""
    hull = ConvexHull(hull_points)
    for (nx, ny, nz, _), simplex in zip(hull.equations, hull.simplices):
        if nz >= 0:
            continue
        a, b, c = hull_points[simplex][:, :2]
        u, v = np.linalg.lstsq(np.stack([b - a, c - a], axis=1), com[:2] - a, rcond=None)[0]
        if min(u, v) >= -1e-9 and u + v <= 1 + 1e-9:
            height = hull_points[simplex][:, 2].max() - hull_points[:, 2].min()
            return float(np.degrees(np.arccos(-nz))), float(height)
    return float("nan"), float("nan")


#: Contact bands of the support polygon [m] whose agreement with the rigid body is printed.
BANDS = (1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 1e-5)
#: The cross-check of each verdict: 5 times finer time step, contact 5 times stiffer.
FINE = RigidSettings(time_step_s=2e-4, contact_timeconst_s=1e-3)


def measure(x, mesh, rho, settings: RigidSettings) -> dict:
    masses = tet_masses(mesh.vertices, mesh.tets, rho)
    static = standability(x, mesh.tets, masses)
    start = time.process_time()
    body = rigid_body(x, mesh.tets, masses)
    dynamic = simulate_standing(body, settings)
    cpu = time.process_time() - start
    return {**static, **dynamic, "cpu_s": cpu, "hull": len(body.hull),
            "facet": facet_below(body.hull, body.com),
            "bands": [standability(x, mesh.tets, masses, band)["standable"] for band in BANDS],
            "fine": simulate_standing(body, FINE)["standable_dynamic"],
            "size_m": float(np.ptp(x, axis=0).max())}


def main():
    settings = RigidSettings()
    sources = [columns(), references()] + [run_rows(Path(a)) for a in sys.argv[1:]]
    print(f"{'shape':42s} {'polygon':>7s} {'margin mm':>9s} {'rigid':>6s} {'tilt':>6s} "
          f"{'max':>6s} {'slide mm':>8s} {'hull':>5s} {'cpu s':>6s} {'fine':>6s}")
    results = []
    for source in sources:
        for name, x, mesh, rho, stored in source:
            r = measure(x, mesh, rho, settings)
            same = "" if stored is None else (
                "" if stored.get("dynamic_tilt_deg") == r["dynamic_tilt_deg"]
                else f"  stored tilt {stored.get('dynamic_tilt_deg')}")
            agree = r["standable"] == r["standable_dynamic"]
            print(f"{name:42s} {str(r['standable']):>7s} {r['stand_margin_m'] * 1e3:+9.3f} "
                  f"{str(r['standable_dynamic']):>6s} {r['dynamic_tilt_deg']:6.1f} "
                  f"{r['dynamic_max_tilt_deg']:6.1f} {r['dynamic_slide_m'] * 1e3:8.3f} "
                  f"{r['hull']:5d} {r['cpu_s']:6.3f} {str(r['fine']):>6s}"
                  + ("" if agree else "  DISAGREE") + same)
            results.append((name, r, agree))
    agree = sum(a for _, _, a in results)
    cpu = np.array([r["cpu_s"] for _, r, _ in results])
    stable = sum(r["fine"] == r["standable_dynamic"] for _, r, _ in results)
    print(f"\nagreement: {agree}/{len(results)} ({100.0 * agree / len(results):.1f} %); rigid-body "
          f"test CPU per shape: median {np.median(cpu):.3f} s, max {cpu.max():.3f} s; the fine "
          f"settings give the same rigid-body verdict on {stable}/{len(results)}")
    bands = [sum(r["bands"][i] == r["standable_dynamic"] for _, r, _ in results)
             for i in range(len(BANDS))]
    print("agreement with the support polygon's contact band: "
          + ", ".join(f"{1e3 * b:g} mm {n}/{len(results)}" for b, n in zip(BANDS, bands)))
    for name, r, a in results:
        if not a:
            print(f"disagreement {name}: margin {r['stand_margin_m'] * 1e3:+.3f} mm "
                  f"({100 * r['stand_margin_m'] / r['size_m']:+.2f} % of the size); the hull facet "
                  f"below the centre of mass is tilted {r['facet'][0]:.2f} deg and reaches "
                  f"{r['facet'][1] * 1e3:.2f} mm above the lowest point; final tilt "
                  f"{r['dynamic_tilt_deg']:.1f} deg")


if __name__ == "__main__":
    main()
