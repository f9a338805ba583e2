"""Tetrahedralization of repaired surfaces: a deterministic default, fTetWild as fallback.

The default mesher (``mesher: gmsh``, physcomp.mesh.tasks) gives the same tet mesh for
the same input and settings in every process: the surface is made closed and free of
self-intersections (kept as it is when it already is; else the isosurface of its
generalized winding number, physcomp.mesh.implicit), remeshed with MMG (well-shaped
triangles within a Hausdorff distance of the input) and filled with gmsh. fTetWild
(PyPI ``pytetwild``, not deterministic from run to run) is the fallback when that
fails, or the mesher by setting. Each runs in a child process with a time and memory
limit that dies with its parent (physcomp.mesh.child), so a crash or a hang fails only
that input, with a :class:`~physcomp.errors.MeshingError`.

The meshers see the surface in the unit frame (longest bounding-box side 1): no setting
depends on the absolute size. ``edge_length_fac`` (target edge length) and ``epsilon``
(how far the boundary may stray from the input) are RELATIVE to the bounding-box
diagonal; the resolution profiles fast, paper and fine in
``configs/tetrahedralize.yaml`` set them (docs/tetrahedralize.md has the measured trade).
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from physcomp.mesh import surface
from physcomp.errors import InvalidValue, MeshingError
from physcomp.mesh.child import ChildResult, run_task
# the settings (light, for the command line), here beside the meshing that uses them
from physcomp.mesh.settings import (MESHERS, PROFILES, SIZE_M,  # noqa: F401
                                    TetrahedralizeSettings, allocated_threads, load_profile)
from physcomp.mesh.tetmesh import TetMesh


def mesher_options(mesher: str, settings: TetrahedralizeSettings, vertices: np.ndarray,
                   num_threads: int) -> dict:
    """The task options of ``mesher`` for a surface in the unit frame (absolute there)."""
    if mesher == "ftetwild":
        return dict(edge_length_fac=settings.edge_length_fac, epsilon=settings.epsilon,
                    stop_energy=settings.stop_energy, num_opt_iter=settings.num_opt_iter,
                    coarsen=settings.coarsen, num_threads=num_threads, quiet=True,
                    max_faces=settings.ftetwild_max_faces)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    hmax = settings.edge_length_fac * diag
    return dict(hmax=hmax, hmin=settings.min_edge_ratio * hmax, hausd=settings.epsilon * diag,
                hgrad=settings.size_grading, size_max=settings.interior_edge_fac * diag,
                ridge_angle_deg=settings.ridge_angle_deg, optimize_netgen=settings.optimize_netgen,
                cell=1.0 / settings.grid_cells, max_cells=settings.max_grid_cells,
                tube=settings.min_thickness / 2, miss_tol_cells=settings.thin_miss_cells,
                offset_cells=settings.grid_offset_cells, carve_cells=settings.carve_cells,
                max_error=settings.max_error_ratio * settings.epsilon * diag,
                remesh_attempts=settings.remesh_attempts,
                refill_hausd_ratio=settings.refill_hausd_ratio,
                iso_ridge_deg=settings.iso_ridge_deg,
                iso_retry_ridge_deg=settings.iso_retry_ridge_deg,
                boundary_budget=settings.boundary_budget * diag,
                thin_ratio=settings.thin_hausd_ratio, thin_edge_ratio=settings.thin_edge_ratio,
                thin_floor=0.1 * settings.min_edge_ratio * hmax,
                refine_min_ratio=settings.refine_min_ratio,
                iso_refine_hausd_factor=settings.iso_refine_hausd_factor,
                split_length=settings.split_edge_ratio * hmax,
                split_max_faces=settings.split_max_faces,
                max_surface_faces=settings.max_surface_faces)


def run_mesher(mesher: str, vertices: np.ndarray, faces: np.ndarray,
               settings: TetrahedralizeSettings, num_threads: int,
               progress: Callable[[str], None] | None = None) -> ChildResult:
    """One mesher on a surface (V (N, 3), F (M, 3)) in its child process.

    The surface is moved to the unit frame and the result back. Returns the child's
    result with arrays vertices (N', 3) and tets (Z, 4) as the mesher orients them.
    MeshingError when it fails, crashes, passes the time or memory limit, or makes no tet
    (so that the fallback gets its turn).  ``progress`` gets the mesher's progress lines.
    """
    lo = vertices.min(axis=0)
    length = float(np.ptp(vertices, axis=0).max())
    unit = (vertices - lo) / length
    result = run_task(mesher, {"vertices": unit, "faces": np.asarray(faces, dtype=np.int64)},
                      mesher_options(mesher, settings, unit, num_threads),
                      time_limit_s=settings.time_limit_s, memory_limit_gb=settings.memory_limit_gb,
                      threads=num_threads, progress=progress)
    if len(result.arrays["tets"]) == 0:
        raise MeshingError(f"{mesher} produced no tets (the surface encloses no volume)")
    result.arrays["vertices"] = result.arrays["vertices"] * length + lo
    return result


def mesh_with_fallback(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings,
                       num_threads: int, progress: Callable[[str], None] | None = None
                       ) -> tuple[ChildResult, dict]:
    """The configured mesher, then fTetWild if it fails and ``fallback`` is on.

    Returns (result, record) with record: name (the mesher that made the mesh),
    fallback_reason (the default's error, or None) and the task's details.  ``progress``
    gets one line per mesher and attempt, and a ``warning:`` line when the fallback runs.
    """
    say = progress or (lambda line: None)
    say(f"meshing with {settings.mesher} ({len(faces)} faces)")
    try:
        result = run_mesher(settings.mesher, vertices, faces, settings, num_threads, progress)
        return result, {"name": settings.mesher, "fallback_reason": None, **result.info}
    except MeshingError as exc:
        if not settings.fallback or settings.mesher == "ftetwild":
            raise
        reason = str(exc)
    say(f"warning: {settings.mesher} failed ({reason}); falling back to fTetWild, which is "
        "not deterministic (another run may give another mesh)")
    try:
        result = run_mesher("ftetwild", vertices, faces, settings, num_threads, progress)
    except MeshingError as exc:
        raise MeshingError(f"{reason}; fallback ftetwild: {exc}") from None
    return result, {"name": "ftetwild", "fallback_reason": reason, **result.info}


def prepare_surface(vertices: np.ndarray, faces: np.ndarray, settings: TetrahedralizeSettings, *,
                    up: str = "z", size_m: float | None = SIZE_M,
                    keep_all_components: bool = False,
                    flatten_base: float | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The surface the mesher gets: pieces kept and turned outward, z up, normalized, base
    flattened, thin pieces inflated, sheets thickened.

    vertices (N, 3) welded, faces (M, 3). ``size_m``: the longest side after normalization
    [m], or None to keep the input's units. ``flatten_base`` is a depth in metres of
    the normalized shape (of the input's units without normalization). Returns
    (V, F, info) with info: n_faces_kept, raw_dropped_volume_fraction (of the pieces left
    out: surface.dropped_volume_share), n_sheet_faces, n_inflated_faces (of closed
    pieces thinner than the minimum thickness), min_thickness_m (absolute).
    """
    dropped = 0.0 if keep_all_components else surface.dropped_volume_share(vertices, faces)
    if not keep_all_components:
        vertices, faces = surface.largest_component(vertices, faces)
    else:
        vertices, faces = surface.remove_unreferenced(vertices, faces)
    faces = surface.orient_outward(vertices, faces)
    vertices = vertices @ surface.up_rotation(up).T
    vertices = vertices if size_m is None else surface.normalize(vertices, size_m)
    if flatten_base is not None:
        vertices = surface.flatten_base(vertices, flatten_base)
    length = float(np.ptp(vertices, axis=0).max())
    if not length > 0:
        raise InvalidValue("the shape has zero extent")
    thickness = settings.min_thickness * length
    sheet = inflated = np.zeros(len(faces), dtype=bool)
    if thickness > 0:
        vertices, inflated = surface.inflate_thin_components(vertices, faces, thickness)
        # The winding-number test wants coordinates of order 1.
        sheet = surface.sheet_faces((vertices - vertices.mean(axis=0)) / length, faces,
                                    probe=settings.sheet_probe,
                                    max_samples=settings.sheet_samples)
    info = {"n_faces_kept": int(len(faces)), "raw_dropped_volume_fraction": dropped,
            "n_sheet_faces": int(sheet.sum()),
            "n_inflated_faces": int(inflated.sum()), "min_thickness_m": thickness}
    if sheet.any():
        vertices, faces = surface.thicken_sheets(vertices, faces, sheet, thickness)
    return vertices, faces, info


def finish_tetmesh(vertices: np.ndarray, tets: np.ndarray, *,
                   size_m: float | None) -> TetMesh:
    """Positively oriented, unreferenced vertices dropped, normalized exactly to a longest
    side of ``size_m`` [m] (SPEC 2; None: the input's units kept).

    MeshingError when no tet is left or a tet has zero volume.
    """
    vertices, tets = surface.remove_unreferenced(np.asarray(vertices, dtype=np.float64),
                                                 np.asarray(tets, dtype=np.int64))
    if len(tets) == 0:
        raise MeshingError("the mesher produced no tets (the surface encloses no volume)")
    if size_m is not None:
        vertices = surface.normalize(vertices, size_m)
    mesh = TetMesh.oriented(vertices, tets)
    if not np.all(mesh.volumes() > 0):
        raise MeshingError(f"{int(np.sum(mesh.volumes() <= 0))} tets of zero volume")
    return mesh


def largest_piece(mesh: TetMesh) -> tuple[np.ndarray, int, float]:
    """(the tets (Z', 4) of the largest piece by volume, tets sharing a vertex forming a piece;
    the number of other pieces; their share of the volume [-])."""
    n, labels = mesh.pieces
    if n <= 1:
        return mesh.tets, 0, 0.0
    volume = np.bincount(labels, weights=np.abs(mesh.volumes()), minlength=n)
    keep = int(np.argmax(volume))
    return mesh.tets[labels == keep], n - 1, float(1.0 - volume[keep] / volume.sum())


def tetrahedralize_surface(vertices: np.ndarray, faces: np.ndarray,
                           settings: TetrahedralizeSettings = TetrahedralizeSettings(), *,
                           up: str = "z", size_m: float | None = SIZE_M,
                           keep_all_components: bool = False,
                           flatten_base: float | None = None,
                           progress: Callable[[str], None] | None = None
                           ) -> tuple[TetMesh, dict]:
    """Surface (V (N, 3), F (M, 3), welded) to a normalized, positively oriented TetMesh.
    ``size_m``: the longest side after normalization [m], or None to keep the input's units
    (no normalization).  ``progress`` gets the mesher's progress lines
    (:func:`mesh_with_fallback`).

    Returns (mesh, info): info holds what :func:`prepare_surface` did, which mesher made
    the mesh (``name``; ``fallback_reason`` when the default failed) and its details, the
    thread count, the wall times [s] of preparation and meshing and the mesher's CPU time [s].
    """
    t0 = time.perf_counter()
    v, f, info = prepare_surface(vertices, faces, settings, up=up,
                                 size_m=size_m, keep_all_components=keep_all_components,
                                 flatten_base=flatten_base)
    t1 = time.perf_counter()
    threads = settings.num_threads or allocated_threads()
    result, record = mesh_with_fallback(v, f, settings, threads, progress)
    mesh = finish_tetmesh(result.arrays["vertices"], result.arrays["tets"], size_m=size_m)
    pieces, share = 0, 0.0
    if not keep_all_components:  # a repair can split a part joined only by a thin neck
        tets, pieces, share = largest_piece(mesh)
        if pieces:
            mesh = finish_tetmesh(mesh.vertices, tets, size_m=size_m)
    raw = info.get("raw_dropped_volume_fraction", 0.0)
    info.update(tet_pieces_dropped=pieces, tet_dropped_volume_fraction=share,
                dropped_volume_fraction=1.0 - (1.0 - raw) * (1.0 - share))
    # CPU time of the mesher process: a measure of its cost that a busy machine does not inflate
    info.update(record, num_threads=threads, prepare_s=t1 - t0, mesher_s=result.wall_s,
                mesher_cpu_s=result.cpu_s)
    return mesh, info


def prepare_tetmesh(mesh: TetMesh, *, up: str = "z", size_m: float | None = SIZE_M,
                    keep_all_components: bool = False) -> TetMesh:
    """A tet-mesh input passed through: largest piece (tets sharing a vertex, by volume)
    unless all are kept, z up, normalized to ``size_m`` [m] (None: not normalized). Vertex
    order is kept where nothing is dropped."""
    tets = mesh.tets if keep_all_components else largest_piece(mesh)[0]
    vertices = mesh.vertices @ surface.up_rotation(up).T
    return finish_tetmesh(vertices, tets, size_m=size_m)
