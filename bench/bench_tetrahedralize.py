"""Tetrahedralize every mesh of ../shared/data/meshes at one profile and check the acceptance.

    python bench/bench_tetrahedralize.py [--resolution paper] [--only NAME ...] [--keep DIR]
    python bench/bench_tetrahedralize.py --resolution fast --files OTHER.obj ...
    python bench/bench_tetrahedralize.py --keep-all-components --only WheatSpike.obj

Prints one row per mesh: raw components, vertices, tets, min dihedral angle [deg],
volume kept (tet volume over the divergence-theorem volume of the normalized,
largest-component input surface; '-' where that surface is open), the sampled
Hausdorff distance between the output boundary and that input surface as a
percentage of the output's bounding-box diagonal (symmetric, and the input-to-output
part alone: the symmetric one also counts the caps fTetWild puts over holes), and the
wall time of the stage and the CPU time of the mesher process (wall time on a shared
machine grows with its load; CPU time much less).
Acceptance per mesh: no tet of zero or negative volume, longest side 1 and min z 0
within 1e-9, Hausdorff below 1% of the diagonal. Exit code 1 when a mesh fails.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from physcomp.mesh import io as mesh_io
from physcomp.mesh import surface
from physcomp.errors import PhyscompError
from physcomp.mesh.quality import directed_hausdorff
from physcomp.mesh.tetrahedralize import load_profile
from pipelines.tetrahedralize import tetrahedralize_file

MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"
TOL = 1e-9
MAX_HAUSDORFF = 0.01  # of the bbox diagonal


COLUMNS = [  # (title, key of the bench_one row, format)
    ("file", "file", "s"), ("raw components", "components", "d"), ("vertices", "vertices", "d"),
    ("tets", "tets", "d"), ("min dihedral (deg)", "min_dihedral", ".1f"),
    ("volume kept", "volume_kept", ".3f"), ("Hausdorff/diag (%)", "hausdorff_pct", ".3f"),
    ("input->output (%)", "in_to_out_pct", ".3f"), ("wall s", "wall_s", ".1f"),
    ("mesher CPU s", "cpu_s", ".1f"), ("sheet faces", "sheet_faces", "d"),
    ("inflated faces", "inflated_faces", "d"), ("acceptance", "acceptance", "s"),
]


def reference_surface(path: Path, keep_all: bool = False) -> tuple[np.ndarray, np.ndarray, bool]:
    """The normalized largest-component (or whole) input surface and whether it is closed."""
    if mesh_io.mesh_kind(path) == "tets":
        mesh = mesh_io.read_tetmesh(path)
        v, f = mesh.vertices, mesh.boundary_faces()
    else:
        v, f = mesh_io.read_surface(path)
    v, f = surface.remove_unreferenced(v, f) if keep_all else surface.largest_component(v, f)
    edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    closed = bool(np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2))
    return surface.normalize(v), f, closed


def bench_one(path: Path, settings, out_dir: Path, keep_all: bool = False) -> dict:
    t0 = time.perf_counter()
    out = out_dir / f"{path.stem}.vtu"
    rec = tetrahedralize_file(path, out, settings, keep_all_components=keep_all)
    wall = time.perf_counter() - t0
    mesh = mesh_io.read_tetmesh(out)
    v_ref, f_ref, closed = reference_surface(path, keep_all)
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    out_to_in = directed_hausdorff(mesh.vertices, mesh.boundary_faces(), v_ref, f_ref) / diag
    in_to_out = directed_hausdorff(v_ref, f_ref, mesh.vertices, mesh.boundary_faces()) / diag
    hd = max(out_to_in, in_to_out)
    ref_volume = abs(float(np.einsum("ij,ij->i", v_ref[f_ref[:, 0]],
                                     np.cross(v_ref[f_ref[:, 1]], v_ref[f_ref[:, 2]])).sum() / 6))
    extent = np.ptp(mesh.vertices, axis=0)
    checks = {
        "positive tets": bool(np.all(mesh.volumes() > 0)),
        "longest side 1": abs(extent.max() - 1.0) < TOL,
        "min z 0": abs(mesh.vertices[:, 2].min()) < TOL,
        "hausdorff < 1%": hd < MAX_HAUSDORFF,
    }
    return {
        "file": path.name, "components": rec["n_components"], "vertices": mesh.n_vertices,
        "tets": mesh.n_tets, "min_dihedral": rec["min_dihedral_deg"],
        "volume_kept": rec["volume_m3"] / ref_volume if closed else None,
        "hausdorff_pct": 100 * hd, "in_to_out_pct": 100 * in_to_out, "wall_s": wall,
        "cpu_s": rec["timings_s"].get("mesher_cpu", 0.0),
        "sheet_faces": rec["mesher"].get("n_sheet_faces", 0),
        "inflated_faces": rec["mesher"].get("n_inflated_faces", 0),
        "failed": [k for k, ok in checks.items() if not ok],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="paper")
    parser.add_argument("--only", nargs="*", help="file names to run (default: all)")
    parser.add_argument("--files", nargs="*", type=Path, help="other mesh files instead")
    parser.add_argument("--keep", type=Path, help="keep the outputs in this folder")
    parser.add_argument("--time-limit", type=float, help="mesher time limit [s] (default: the "
                        "profile's)")
    parser.add_argument("--keep-all-components", action="store_true",
                        help="mesh (and compare with) every piece, not only the largest")
    args = parser.parse_args(argv)
    if not args.files and not MESHES.is_dir():
        print(f"skipped: no test meshes at {MESHES}")
        return 0
    settings = load_profile(args.resolution, None if args.time_limit is None else
                            {"time_limit_s": args.time_limit})
    paths = args.files or sorted(p for p in MESHES.iterdir() if p.suffix.lower()
                                 in mesh_io.SURFACE_SUFFIXES + mesh_io.TET_SUFFIXES)
    if args.only:
        paths = [p for p in paths if p.name in args.only]
    print(f"profile {args.resolution}: {settings}")
    print("| " + " | ".join(title for title, _, _ in COLUMNS) + " |")
    print("|" + "|".join("---:" if i else "---" for i in range(len(COLUMNS))) + "|")
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.keep or Path(tmp)
        for path in paths:
            try:
                r = bench_one(path, settings, out_dir, args.keep_all_components)
            except PhyscompError as exc:
                failures += 1
                print(f"| {path.name} | failed: {exc} |", flush=True)
                continue
            failures += bool(r["failed"])
            r["acceptance"] = "ok" if not r["failed"] else "FAIL: " + ", ".join(r["failed"])
            cells = ("-" if r[key] is None else format(r[key], fmt) for _, key, fmt in COLUMNS)
            print("| " + " | ".join(cells) + " |", flush=True)
    print(f"{len(paths) - failures} of {len(paths)} meshes pass")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
