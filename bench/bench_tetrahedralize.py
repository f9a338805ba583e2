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
wall time of the stage.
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

from physcomp import mesh_io, surface
from physcomp.errors import PhyscompError
from physcomp.quality import directed_hausdorff
from physcomp.tetrahedralize import load_profile
from pipelines.tetrahedralize import tetrahedralize_file

MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"
TOL = 1e-9
MAX_HAUSDORFF = 0.01  # of the bbox diagonal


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
        "sheet_faces": rec["mesher"].get("n_sheet_faces", 0),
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
    header = (f"| {'file':<28} | comps | vertices |   tets | min dihedral (deg) | volume kept "
              f"| Hausdorff/diag (%) | input->output (%) | wall s | sheet faces | acceptance |")
    print(header)
    print("|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.keep or Path(tmp)
        for path in paths:
            try:
                r = bench_one(path, settings, out_dir, args.keep_all_components)
            except PhyscompError as exc:
                failures += 1
                print(f"| {path.name:<28} | failed: {exc}", flush=True)
                continue
            failures += bool(r["failed"])
            kept = "-" if r["volume_kept"] is None else f"{r['volume_kept']:.3f}"
            verdict = "ok" if not r["failed"] else "FAIL: " + ", ".join(r["failed"])
            print(f"| {r['file']:<28} | {r['components']:>5} | {r['vertices']:>8} | "
                  f"{r['tets']:>6} | {r['min_dihedral']:>18.1f} | {kept:>11} | "
                  f"{r['hausdorff_pct']:>18.3f} | {r['in_to_out_pct']:>17.3f} | {r['wall_s']:>6.1f} | {r['sheet_faces']:>11} | "
                  f"{verdict} |", flush=True)
    print(f"{len(paths) - failures} of {len(paths)} meshes pass")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
