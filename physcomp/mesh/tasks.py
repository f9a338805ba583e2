"""The mesher tasks that run in the child process (physcomp.mesh.child).

Each task takes arrays ``vertices`` (N, 3) and ``faces`` (M, 3) of a surface in the
unit frame (longest bounding-box side 1, so that no setting depends on the size) and
JSON options in that frame, and returns ({"vertices", "tets"}, info).

- ``gmsh`` (the default, deterministic): the surface is made closed and free of
  self-intersections, remeshed with MMG and filled with gmsh. A surface in one piece
  that is a closed, consistently oriented 2-manifold, or becomes one when its simple
  holes are capped, is remeshed as it is (route ``direct``: the input's thin parts and
  sharp features are kept); any other surface (several pieces, which may overlap or
  touch), or one on which gmsh fails (it self-intersects), is replaced by the
  winding-number isosurface of physcomp.mesh.implicit first (route ``isosurface``).
- ``ftetwild``: fTetWild (pytetwild), not deterministic from run to run.
- ``fill``: gmsh alone on a surface that is already a valid boundary (a tet mesh's), its
  triangles kept: the carving's finer interior (physcomp.inverse.carve).
"""

from __future__ import annotations

import time

import numpy as np

from physcomp.errors import MeshingError
from physcomp.mesh.components import cell_components
from physcomp.mesh.progress import report_progress
from physcomp.mesh.surface import is_closed_manifold


def sampled_hausdorff(va, fa, vb, fb, n_samples: int = 50_000) -> float:
    """Symmetric Hausdorff distance between two surfaces from seeded area-uniform samples
    plus the vertices, with exact point-to-triangle distances (AABB trees)."""
    # heavy (physcomp.mesh.implicit: the mesher or solver stack): imported when used
    from physcomp.mesh.implicit import surface_distances
    from physcomp.mesh.quality import sample_surface

    return max(float(surface_distances(sample_surface(va, fa, n_samples, 0), vb, fb).max()),
               float(surface_distances(sample_surface(vb, fb, n_samples, 1), va, fa).max()))


def _candidates(vertices, faces, options, ridge_angle_deg, isosurface):
    """Builders of the boundary surfaces to try in turn: functions () -> (V, F, details).

    First the verified MMG remeshing (physcomp.mesh.remesh; on an isosurface
    possibly twice, :func:`smooth_else_ridges`). gmsh can still refuse it
    (a crossing the sampled check missed, a coplanar overlap): a closed input is then
    taken as it is (exact, if not well shaped; it was checked free of crossings); on an
    isosurface MMG without ridges (if they were on), MMG closer to it
    (``refill_hausd_ratio`` times the target) and last libigl's intersection-blocking
    quadric decimation to the face count of the first MMG result.
    """
    # heavy (physcomp.mesh.remesh: the mesher or solver stack): imported when used
    from physcomp.mesh.remesh import remesh_verified

    counts = []

    factor = options["iso_refine_hausd_factor"] if isosurface else 1.0

    def mmgs(name, ridge=ridge_angle_deg, **changes):
        sv, sf, details = remesh_verified(vertices, faces, {**options, **changes}, ridge, factor)
        counts.append(len(sf))
        return sv, sf, {"surface": name, **details}

    def qslim():
        # heavy (libigl): loaded when a mesh is repaired or measured
        import igl

        target = min(len(faces), counts[0] if counts else len(faces) // 8)
        qv, qf = igl.qslim(vertices, np.asarray(faces, dtype=np.int32), target, True)[:2]
        qf = np.asarray(qf, dtype=np.int64)
        return qv, qf, {"surface": "qslim", "remesh_attempts": 1,
                        "remesh_error": sampled_hausdorff(qv, qf, vertices, faces)}

    def smooth_else_ridges():
        """On an isosurface: without ridges (smoother, fewer slivers), unless that misses
        ``iso_max_error``; then also with ridges at ``iso_retry_ridge_deg``, the closer kept."""
        first = mmgs("mmgs")
        if not isosurface or first[2]["remesh_error"] <= options["iso_max_error"] \
                or options["iso_retry_ridge_deg"] <= 0:
            return first
        second = mmgs("mmgs-ridges", ridge=options["iso_retry_ridge_deg"])
        return min(first, second, key=lambda r: (r[2]["remesh_crossing"] > 0,
                                                 r[2]["remesh_error"]))

    yield smooth_else_ridges
    if not isosurface:  # the input itself: exact, if not well shaped
        yield lambda: (vertices, faces, {"surface": "input", "remesh_error": 0.0,
                                         "remesh_attempts": 0})
        return
    if ridge_angle_deg > 0:
        yield lambda: mmgs("mmgs-smooth", ridge=0.0)
    yield lambda: mmgs("mmgs-finer", hausd=options["hausd"] * options["refill_hausd_ratio"])
    yield qslim


def _fill(vertices, faces, options, ridge_angle_deg, isosurface=False):
    """Remesh a closed surface and fill it with gmsh: (V, T, details), trying the
    surfaces of :func:`_candidates` until one is made and accepted by gmsh (else a
    MeshingError listing every attempt's error)."""
    # heavy (physcomp.mesh.volume: the mesher or solver stack): imported when used
    from physcomp.mesh.volume import tetrahedralize_closed

    errors = []
    route = "isosurface" if isosurface else "direct"
    for build in _candidates(vertices, faces, options, ridge_angle_deg, isosurface):
        report_progress(f"gmsh, {route} route: surface attempt {len(errors) + 1}")
        try:
            sv, sf, details = build()
            tv, tt = tetrahedralize_closed(sv, sf, size_max=options["size_max"],
                                           optimize_netgen=options["optimize_netgen"])
        except MeshingError as exc:
            errors.append(str(exc))
            report_progress(f"gmsh, {route} route: attempt {len(errors)} failed: {exc}")
            continue
        return tv, tt, {**details, "surface_faces": int(len(sf))}
    raise MeshingError("; ".join(errors))


def grid_cell(vertices: np.ndarray, faces: np.ndarray, cell: float, max_cells: float) -> float:
    """The isosurface cell size: ``cell``, enlarged so that about area / cell**2 (the
    number of finest cells near the surface, which sets the work) stays below
    ``max_cells``."""
    # heavy (physcomp.mesh.surface: the mesher or solver stack): imported when used
    from physcomp.mesh.surface import face_areas

    return max(cell, float(np.sqrt(face_areas(vertices, faces).sum() / max_cells)))


def direct_surface(vertices: np.ndarray, faces: np.ndarray) -> tuple[tuple | None, str | None]:
    """The input as a closed surface for the direct route: ((V, F, holes capped), None), or
    (None, why not): several pieces (their union is the isosurface's job), not a closed
    oriented 2-manifold after capping simple holes, or crossing itself."""
    # heavy (physcomp.mesh.intersect: the mesher or solver stack): imported when used
    from physcomp.mesh.intersect import self_intersecting_faces
    from physcomp.mesh.surface import cap_holes

    cv, cf, holes = (vertices, faces, 0) if is_closed_manifold(faces) else cap_holes(vertices, faces)
    if not is_closed_manifold(cf):
        return None, "not a closed 2-manifold after capping its simple holes"
    if cell_components(cf, len(cv))[0] != 1:
        return None, "in several pieces"
    crossing = int(self_intersecting_faces(cv, cf).sum())
    if crossing:
        return None, f"{crossing} faces cross another (capped holes included)"
    return (cv, cf, holes), None


def gmsh_task(arrays: dict, options: dict) -> tuple[dict, dict]:
    """The deterministic mesher (module docstring); info: route, holes capped, why the
    direct route was left, isosurface cell, restored thin-part samples, surface faces,
    the remeshed surface's measured distance from the surface it remeshed, step times [s]."""
    # heavy (physcomp.mesh.implicit: the mesher or solver stack): imported when used
    from physcomp.mesh.implicit import solid_surface

    v, f = arrays["vertices"], np.asarray(arrays["faces"], dtype=np.int64)
    info = {"route": "direct", "holes_capped": 0, "direct_failed": None, "cell": None,
            "missed_samples": 0, "carved_samples": 0}
    t0 = time.perf_counter()
    closed, info["direct_failed"] = direct_surface(v, f)
    if closed is not None:
        cv, cf, holes = closed
        try:
            tv, tt, details = _fill(cv, cf, options, options["ridge_angle_deg"])
            info.update(details, holes_capped=holes, fill_s=time.perf_counter() - t0)
            return {"vertices": tv, "tets": tt}, info
        except MeshingError as exc:
            info["direct_failed"] = str(exc)
    cell = grid_cell(v, f, options["cell"], options["max_cells"])
    report_progress(f"gmsh: isosurface route (direct route: {info['direct_failed']}), "
                    f"cell {cell:.3g} of the size")
    sv, sf, restored = solid_surface(v, f, cell, tube=options["tube"],
                                     miss_tol=options["miss_tol_cells"] * cell,
                                     offset=options["offset_cells"], carve=options["carve_cells"])
    t1 = time.perf_counter()
    # The remeshing's error adds to the grid's (up to half a cell diagonal at corners).
    iso_max_error = min(options["max_error"], options["boundary_budget"] - 0.5 * np.sqrt(3) * cell)
    tv, tt, details = _fill(sv, sf, {**options, "thin_floor": cell, "iso_max_error": iso_max_error},
                            options["iso_ridge_deg"], isosurface=True)
    info.update(details, route="isosurface", cell=cell, missed_samples=restored["tubes"],
                carved_samples=restored["carved"], grid_shift=restored["grid_shift"],
                isosurface_s=t1 - t0, fill_s=time.perf_counter() - t1)
    return {"vertices": tv, "tets": tt}, info


def is_edge_manifold(faces: np.ndarray) -> bool:
    """No edge used by more than two faces (F (M, 3)); boundary edges allowed."""
    edges = np.sort(np.asarray(faces)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return bool(np.unique(edges, axis=0, return_counts=True)[1].max() <= 2)


def ftetwild_task(arrays: dict, options: dict) -> tuple[dict, dict]:
    """fTetWild on the surface; ``options`` are pytetwild.tetrahedralize's keywords plus
    ``max_faces``: an edge-manifold input with more faces is first decimated to that many
    (libigl's qslim), which bounds fTetWild's input simplification, the step that took
    minutes on the 69k-face bunny scan (docs/tetrahedralize.md)."""
    # optional mesher (fTetWild), loaded when it runs
    import pytetwild

    options = dict(options)
    max_faces = options.pop("max_faces")
    v, f = arrays["vertices"], np.asarray(arrays["faces"], dtype=np.int64)
    decimated = len(f) > max_faces and is_edge_manifold(f)
    if decimated:
        # heavy (libigl): loaded when a mesh is repaired or measured
        import igl

        v, f = igl.qslim(v, f.astype(np.int32), max_faces, False)[:2]
    tv, tt = pytetwild.tetrahedralize(np.asarray(v, dtype=np.float64),
                                      np.asarray(f, dtype=np.int32), **options)
    return ({"vertices": np.asarray(tv, dtype=np.float64), "tets": np.asarray(tt, dtype=np.int64)},
            {"decimated_to": int(len(f)) if decimated else None})


def fill_task(arrays: dict, options: dict) -> tuple[dict, dict]:
    """gmsh's fill of a closed surface, its triangles and vertices kept as they are (the
    carving's interior refill, physcomp.inverse.carve); ``options``: size_max (unit frame)."""
    # heavy (gmsh): imported in the child process that runs the task
    from physcomp.mesh.volume import tetrahedralize_closed

    tv, tt = tetrahedralize_closed(arrays["vertices"], np.asarray(arrays["faces"], dtype=np.int64),
                                   size_max=options["size_max"], optimize_netgen=False)
    return {"vertices": tv, "tets": tt}, {}


#: Task name -> function(arrays, options) -> (arrays, info).
TASKS = {"gmsh": gmsh_task, "ftetwild": ftetwild_task, "fill": fill_task}
