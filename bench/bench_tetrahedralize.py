"""Tetrahedralize every shared mesh (../shared/data/meshes and e547's boundary) at one profile
and check the acceptance (at a longest side of 1 m,
whatever the pipeline's default size: the mesher works in the unit frame).

    python bench/bench_tetrahedralize.py [--resolution paper] [--only NAME ...] [--keep DIR]
    python bench/bench_tetrahedralize.py --resolution fast --files OTHER.obj ...
    python bench/bench_tetrahedralize.py --mesher ftetwild --only spot.obj
    python bench/bench_tetrahedralize.py --keep-all-components --only WheatSpike.obj
    python bench/bench_tetrahedralize.py --only ogre.obj --set iso_ridge_deg=60

Prints one row per mesh: the mesher that made it (and its route: direct or isosurface),
raw components, vertices, tets, min dihedral angle [deg], volume kept (tet volume over
the divergence-theorem volume of the normalized, largest-component input surface; '-'
where that surface is open), the sampled Hausdorff distance between the output boundary
and that input surface as a percentage of the output's bounding-box diagonal (symmetric,
and the input-to-output part alone: the symmetric one also counts the caps put over
holes), the wall time of the stage and its CPU time (this process plus the mesher
process; wall time on a shared machine grows with its load, CPU time much less).
A third distance leaves out the input samples that lie inside the input's own solid
(winding number above 1/2 on both sides: parts covered by others, self-intersections),
which no solid can have on its boundary: from the boundary of the input's solid to the
output. Acceptance per mesh: no tet of zero or negative volume, longest side 1 and min z
0 within 1e-9, boundary within 1% of the diagonal (symmetric for a closed input; for an
open one, whose holes any solid must cap, from the boundary of the input's solid to the
output) and a stage wall time of at most --max-wall seconds. The load average is printed before and after.
Exit code 1 when a mesh fails.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from physcomp.mesh import io as mesh_io
from physcomp.mesh import surface
from physcomp.errors import PhyscompError
from physcomp.mesh.implicit import surface_distances
from physcomp.mesh.quality import directed_hausdorff, sample_surface
from physcomp.mesh.tetrahedralize import load_profile
from pipelines.tetrahedralize import tetrahedralize_file

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
MESHES = DATA / "meshes"
E547_BOUNDARY = DATA / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d" / "inverse_opt_init.obj"
TOL = 1e-9
MAX_HAUSDORFF = 0.01  # of the bbox diagonal


COLUMNS = [  # (title, key of the bench_one row, format)
    ("file", "file", "s"), ("mesher", "mesher", "s"), ("raw components", "components", "d"),
    ("vertices", "vertices", "d"),
    ("tets", "tets", "d"), ("min dihedral (deg)", "min_dihedral", ".1f"),
    ("volume kept", "volume_kept", ".3f"), ("Hausdorff/diag (%)", "hausdorff_pct", ".3f"),
    ("input->output (%)", "in_to_out_pct", ".3f"),
    ("input solid's boundary->output (%)", "solid_to_out_pct", ".3f"), ("wall s", "wall_s", ".1f"),
    ("CPU s", "cpu_s", ".1f"),
    ("kept piece vs its input solid (%)", "kept_solid_pct", ".3f"), ("acceptance", "acceptance", "s"),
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
    return surface.normalize(v, 1.0), f, closed


def solid_boundary_points(v_ref, f_ref, n_samples=100_000, probe=1e-4) -> np.ndarray:
    """Samples (area-uniform plus vertices) of the boundary of the input's solid (K, 3).

    Input samples with winding number above 1/2 on both sides (probed at ``probe`` times the
    size along the nearest face's normal) lie inside the input's own solid (a part covered
    by another, a self-intersection): no solid can have them on its boundary, so they are
    left out.
    """
    import igl

    f_ref = np.asarray(f_ref, dtype=np.int64)
    points = sample_surface(v_ref, f_ref, n_samples)
    tree = igl.AABB()
    tree.init(v_ref, f_ref)
    face = tree.squared_distance(v_ref, f_ref, points)[1]
    t = v_ref[f_ref[face]]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    step = probe * float(np.ptp(v_ref, axis=0).max())
    w = [igl.fast_winding_number(v_ref, f_ref, points + side * step * normal) for side in (1, -1)]
    return points[np.minimum(*w) < 0.5]


def boundary_to_output(v_ref, f_ref, v_out, f_out) -> float:
    """Max distance from the boundary of the input's solid to the output boundary."""
    return float(surface_distances(solid_boundary_points(v_ref, f_ref), v_out, f_out).max())


class PieceRecorder:
    """Keeps the mesh the mesher made before its smaller pieces were dropped (it wraps
    physcomp.mesh.tetrahedralize.largest_piece while in use)."""

    def __enter__(self):
        from physcomp.mesh import tetrahedralize as tz

        self.module, self.original, self.mesh = tz, tz.largest_piece, None

        def record(mesh):
            self.mesh = mesh
            return self.original(mesh)

        tz.largest_piece = record
        return self

    def __exit__(self, *exc):
        self.module.largest_piece = self.original
        return False


def dropped_pieces(full, v_ref, f_ref) -> dict | None:
    """Where the mesher's output ``full`` (before the drop, in the input's normalized frame)
    fell into pieces: the kept (largest) piece measured against the part of the input's solid
    boundary it stands for (the samples nearer to it than to any dropped piece), both ways,
    and the dropped pieces: count, volume share, the share of the input's solid-boundary
    samples they stand for and how far those lie from the kept piece.  Distances relative to
    the bounding-box diagonal of ``full``; None when it is in one piece."""
    from physcomp.mesh.tetmesh import TetMesh

    n, labels = full.pieces
    if n <= 1:
        return None
    volume = np.bincount(labels, weights=np.abs(full.volumes()), minlength=n)
    keep = int(np.argmax(volume))
    boundary = {k: TetMesh(full.vertices, full.tets[labels == k]).boundary_faces()
                for k in range(n)}
    points = solid_boundary_points(v_ref, f_ref)
    to_kept = surface_distances(points, full.vertices, boundary[keep])
    to_dropped = np.min([surface_distances(points, full.vertices, boundary[k])
                         for k in range(n) if k != keep], axis=0)
    mine = to_kept <= to_dropped
    diag = float(np.linalg.norm(np.ptp(full.vertices, axis=0)))
    kept_to_in = directed_hausdorff(full.vertices, boundary[keep], v_ref, f_ref)
    return {"pieces_dropped": n - 1, "dropped_volume_share": 1.0 - volume[keep] / volume.sum(),
            "kept_solid_pct": 100 * max(float(to_kept[mine].max()), kept_to_in) / diag,
            "dropped_input_share": float(np.mean(~mine)),
            "dropped_input_from_kept_pct": 100 * float(to_kept[~mine].max()) / diag}


def cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children [s]."""
    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def mesher_label(rec: dict) -> str:
    info = rec["mesher"]
    if not info.get("remeshed"):
        return "passed through"
    label = info["name"] + (f" ({info['route']})" if info.get("route") else "")
    return label + (" [fallback]" if info.get("fallback_reason") else "")


def bench_one(path: Path, settings, out_dir: Path, keep_all: bool = False,
              max_wall: float = 30.0) -> dict:
    t0, c0 = time.perf_counter(), cpu_seconds()
    out = out_dir / f"{path.stem}.vtu"
    with PieceRecorder() as recorder:
        rec = tetrahedralize_file(path, out, settings, keep_all_components=keep_all, size_m=1.0)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    mesh = mesh_io.read_tetmesh(out)
    v_ref, f_ref, closed = reference_surface(path, keep_all)
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    out_to_in = directed_hausdorff(mesh.vertices, mesh.boundary_faces(), v_ref, f_ref) / diag
    in_to_out = directed_hausdorff(v_ref, f_ref, mesh.vertices, mesh.boundary_faces()) / diag
    hd = max(out_to_in, in_to_out)
    solid_to_out = boundary_to_output(v_ref, f_ref, mesh.vertices, mesh.boundary_faces()) / diag
    ref_volume = abs(float(np.einsum("ij,ij->i", v_ref[f_ref[:, 0]],
                                     np.cross(v_ref[f_ref[:, 1]], v_ref[f_ref[:, 2]])).sum() / 6))
    extent = np.ptp(mesh.vertices, axis=0)
    pieces = None if recorder.mesh is None else dropped_pieces(recorder.mesh, v_ref, f_ref)
    boundary = (hd if closed else solid_to_out) if pieces is None else pieces["kept_solid_pct"] / 100
    checks = {
        "positive tets": bool(np.all(mesh.volumes() > 0)),
        "longest side 1": abs(extent.max() - 1.0) < TOL,
        "min z 0": abs(mesh.vertices[:, 2].min()) < TOL,
        "boundary < 1%": boundary < MAX_HAUSDORFF,
        f"wall <= {max_wall:g} s": wall <= max_wall,
    }
    return {
        "file": path.name, "mesher": mesher_label(rec), "components": rec["n_components"],
        "vertices": mesh.n_vertices,
        "tets": mesh.n_tets, "min_dihedral": rec["min_dihedral_deg"],
        "volume_kept": rec["volume_m3"] / ref_volume if closed else None,
        "hausdorff_pct": 100 * hd, "in_to_out_pct": 100 * in_to_out,
        "solid_to_out_pct": 100 * solid_to_out, "wall_s": wall,
        "cpu_s": cpu, "failed": [k for k, ok in checks.items() if not ok],
        "kept_solid_pct": None if pieces is None else pieces["kept_solid_pct"], "pieces": pieces,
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
    parser.add_argument("--mesher", choices=("gmsh", "ftetwild"), help="override the mesher")
    parser.add_argument("--max-wall", type=float, default=30.0,
                        help="acceptance: stage wall time per mesh [s]")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="override settings fields (YAML values), e.g. iso_ridge_deg=60")
    args = parser.parse_args(argv)
    if not args.files and not MESHES.is_dir():
        print(f"skipped: no test meshes at {MESHES}")
        return 0
    overrides = {k: v for k, v in (("time_limit_s", args.time_limit), ("mesher", args.mesher))
                 if v is not None}
    overrides.update((k, yaml.safe_load(v)) for k, v in (item.split("=", 1) for item in args.set))
    settings = load_profile(args.resolution, overrides)
    paths = args.files or sorted(p for p in MESHES.iterdir() if p.suffix.lower()
                                 in mesh_io.SURFACE_SUFFIXES + mesh_io.TET_SUFFIXES)
    if not args.files and E547_BOUNDARY.is_file():
        paths.append(E547_BOUNDARY)
    if args.only:
        paths = [p for p in paths if p.name in args.only]
    print(f"profile {args.resolution}: {settings}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} CPUs")
    print("| " + " | ".join(title for title, _, _ in COLUMNS) + " |")
    print("|" + "|".join("---:" if i else "---" for i in range(len(COLUMNS))) + "|")
    failures, notes = 0, []
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.keep or Path(tmp)
        for path in paths:
            try:
                r = bench_one(path, settings, out_dir, args.keep_all_components, args.max_wall)
            except PhyscompError as exc:
                failures += 1
                print(f"| {path.name} | failed: {exc} |", flush=True)
                continue
            failures += bool(r["failed"])
            r["acceptance"] = "ok" if not r["failed"] else "FAIL: " + ", ".join(r["failed"])
            cells = ("-" if r[key] is None else format(r[key], fmt) for _, key, fmt in COLUMNS)
            print("| " + " | ".join(cells) + " |", flush=True)
            if r["pieces"]:
                p = r["pieces"]
                notes.append(f"{path.name}: {p['pieces_dropped']} piece(s) dropped, "
                             f"{100 * p['dropped_volume_share']:.2f} % of the volume, standing for "
                             f"{100 * p['dropped_input_share']:.2f} % of the input solid's boundary "
                             f"samples, which lie up to {p['dropped_input_from_kept_pct']:.2f} % of "
                             f"the diagonal from the kept piece")
    for note in notes:
        print(note)
    print(f"load average after: {os.getloadavg()[0]:.2f} (1 min)")
    print(f"{len(paths) - failures} of {len(paths)} meshes pass")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
