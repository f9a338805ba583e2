"""How often the rigid-body drop test (pybullet) agrees with the support-polygon standability.

    python bench/bench_rigid.py [OUT/metrics.h5 ...]

Shapes: the static shapes of the given metrics.h5 files (ok rows), the reference examples'
shapes (e547 and the unicorn, before and after optimization) taken as they are, and leaning
columns with known margins.  Needs the ``rigid`` extra (pybullet).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from physcomp.mesh.io import read_tetmesh
from physcomp.metrics import standability, tet_masses
from physcomp.metrics.rigid import rigid_drop
from pipelines.tables import read_metrics_h5

EXAMPLES = Path(__file__).resolve().parents[2] / "shared" / "data" / "physcomp_examples"
REFERENCE = {"e547b70f8bb549e3ad5cea9a4eed800d": ("reconstruct_res", "static_eq_debug", "opt",
                                                 "opt_rest"),
             "unicorn": ("make_it_stand_init_flattened", "stand_opt_rest", "stand_opt")}


def cases():
    """(name, static vertices (N, 3), centre of mass (3,), support-polygon verdict, margin)."""
    from conftest import box_mesh  # the tests' constructed meshes

    for shear in (0.0, 0.05, 0.09, 0.11, 0.2, 0.5):
        col = box_mesh(1, 1, 6, size=(0.2, 0.2, 2.0))
        x = col.vertices + np.outer(col.vertices[:, 2], [shear, 0.0, 0.0])
        s = standability(x, col.tets, tet_masses(col.vertices, col.tets, 1000.0))
        yield f"column shear {shear}", x, s["com"], s["standable"], s["stand_margin_m"]
    for folder, names in REFERENCE.items():
        for name in names:
            path = EXAMPLES / folder / f"{name}.veg"
            if path.is_file():
                mesh = read_tetmesh(path)
                s = standability(mesh.vertices, mesh.tets,
                                 tet_masses(mesh.vertices, mesh.tets, 1000.0))
                yield f"{folder}/{name}", mesh.vertices, s["com"], s["standable"], s["stand_margin_m"]
    for h5 in sys.argv[1:]:
        data = read_metrics_h5(h5)
        for row in data.frame[data.frame["status"] == "ok"].to_dict("records"):
            key = (row["shape_id"], row["variant"])
            yield (f"{key[0]}/{key[1]}", data.arrays[key]["static_vertices"],
                   data.extra[key]["com_m"], bool(row["standable"]), row["stand_margin_m"])


def main():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    agree = total = 0
    print(f"{'shape':45s} {'polygon':>8s} {'margin':>10s} {'rigid':>6s} {'tilt':>7s}")
    for name, x, com, stands, margin in cases():
        drop = rigid_drop(x, com)
        total += 1
        agree += drop["stands"] == stands
        rel = margin / float(np.ptp(x, axis=0).max())
        print(f"{name:45s} {str(stands):>8s} {rel:+10.4f} {str(drop['stands']):>6s} "
              f"{drop['tilt_deg']:6.1f}°" + ("" if drop["stands"] == stands else "  DISAGREE"))
    print(f"\nagreement: {agree}/{total} (margin relative to the longest side)")


if __name__ == "__main__":
    main()
