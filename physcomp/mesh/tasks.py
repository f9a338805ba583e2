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
"""

from __future__ import annotations

import time

import numpy as np

from physcomp.errors import MeshingError
from physcomp.mesh.quality import cell_components


def is_closed_manifold(faces: np.ndarray) -> bool:
    """Every edge used by exactly two faces, traversed in opposite directions (F (M, 3)).

    That makes the surface closed and consistently oriented; faces with a repeated
    vertex fail the test. Self-intersections are not detected here (gmsh finds them).
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0 or np.any(faces[:, [0, 1, 2]] == faces[:, [1, 2, 0]]):
        return False
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    unique, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):  # an edge traversed twice the same way
        return False
    _, undirected = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    return bool(np.all(undirected == 2))


def sampled_hausdorff(va, fa, vb, fb, n_samples: int = 50_000) -> float:
    """Symmetric Hausdorff distance between two surfaces from seeded area-uniform samples
    plus the vertices, with exact point-to-triangle distances (AABB trees)."""
    from physcomp.mesh.implicit import surface_distances
    from physcomp.mesh.quality import sample_surface

    return max(float(surface_distances(sample_surface(va, fa, n_samples, 0), vb, fb).max()),
               float(surface_distances(sample_surface(vb, fb, n_samples, 1), va, fa).max()))


def remesh_checked(vertices, faces, options, ridge_angle_deg):
    """MMG remeshing whose result is verified: within ``max_error`` of the input (sampled),
    else remeshed with half the Hausdorff target, up to ``remesh_attempts`` times.

    MMG's ``hausd`` is a target, not a bound (it can cut a sharp beak by twice it).
    Returns (V, F, measured error, attempts).
    """
    from physcomp.mesh.volume import remesh_surface

    hausd = options["hausd"]
    for attempt in range(1, options["remesh_attempts"] + 1):
        sv, sf = remesh_surface(vertices, faces, hmax=options["hmax"], hmin=options["hmin"],
                                hausd=hausd, hgrad=options["hgrad"],
                                ridge_angle_deg=ridge_angle_deg, thin_ratio=options["thin_ratio"],
                                thin_floor=options.get("thin_floor", 0.1 * options["hmin"]))
        error = sampled_hausdorff(sv, sf, vertices, faces)
        if error <= options["max_error"]:
            break
        hausd /= 2
    return sv, sf, error, attempt


def _candidates(vertices, faces, options, ridge_angle_deg, intersection_free):
    """Builders of the boundary surfaces to try in turn: functions () -> (V, F, details).

    MMG can fail, or fold a sharp tip or a narrow part so that the surface
    self-intersects (gmsh then refuses it). A closed input is remeshed as configured,
    then taken as it is (exact, if not well shaped); if gmsh refuses that too, the input
    intersects itself and the isosurface route takes over. On an isosurface (free of
    self-intersections) which MMG variant works varies from shape to shape, so several
    are tried in this order: as configured (ridges at ``iso_ridge_deg``) and without
    ridge detection, each at the Hausdorff target and closer to the input
    (``refill_hausd_ratio`` times it); without the thin-part targets; and last libigl's
    intersection-blocking quadric decimation to the face count of the first MMG result.
    """
    counts = []

    def mmgs(name, ridge=ridge_angle_deg, **changes):
        tried = {**options, **changes}
        sv, sf, error, attempts = remesh_checked(vertices, faces, tried, ridge)
        counts.append(len(sf))
        return sv, sf, {"surface": name, "remesh_error": error, "remesh_attempts": attempts}

    def qslim():
        import igl

        target = min(len(faces), counts[0] if counts else len(faces) // 8)
        qv, qf = igl.qslim(vertices, np.asarray(faces, dtype=np.int32), target, True)[:2]
        qf = np.asarray(qf, dtype=np.int64)
        return qv, qf, {"surface": "qslim", "remesh_attempts": 1,
                        "remesh_error": sampled_hausdorff(qv, qf, vertices, faces)}

    yield lambda: mmgs("mmgs")
    if not intersection_free:  # the input itself: exact, if not well shaped
        yield lambda: (vertices, faces, {"surface": "input", "remesh_error": 0.0,
                                         "remesh_attempts": 0})
        return  # an input gmsh refuses intersects itself: the isosurface route takes over
    finer = options["hausd"] * options["refill_hausd_ratio"]
    yield lambda: mmgs("mmgs-smooth", ridge=0.0)
    yield lambda: mmgs("mmgs-finer", hausd=finer)
    yield lambda: mmgs("mmgs-finer-smooth", ridge=0.0, hausd=finer)
    if options["thin_ratio"] > 0:
        yield lambda: mmgs("mmgs-uniform", ridge=0.0, thin_ratio=0.0)
    yield qslim


def _fill(vertices, faces, options, ridge_angle_deg, intersection_free=False):
    """Remesh a closed surface and fill it with gmsh: (V, T, details), trying the
    surfaces of :func:`_candidates` until one is made and accepted by gmsh (else a
    MeshingError listing every attempt's error)."""
    from physcomp.mesh.volume import tetrahedralize_closed

    errors = []
    for build in _candidates(vertices, faces, options, ridge_angle_deg, intersection_free):
        try:
            sv, sf, details = build()
            tv, tt = tetrahedralize_closed(sv, sf, size_max=options["size_max"],
                                           optimize_netgen=options["optimize_netgen"])
        except MeshingError as exc:
            errors.append(str(exc))
            continue
        return tv, tt, {**details, "surface_faces": int(len(sf))}
    raise MeshingError("; ".join(errors))


def grid_cell(vertices: np.ndarray, faces: np.ndarray, cell: float, max_cells: float) -> float:
    """The isosurface cell size: ``cell``, enlarged so that about area / cell**2 (the
    number of finest cells near the surface, which sets the work) stays below
    ``max_cells``."""
    from physcomp.mesh.surface import face_areas

    return max(cell, float(np.sqrt(face_areas(vertices, faces).sum() / max_cells)))


def gmsh_task(arrays: dict, options: dict) -> tuple[dict, dict]:
    """The deterministic mesher (module docstring); info: route, holes capped, why the
    direct route was left, isosurface cell, restored thin-part samples, surface faces,
    the remeshed surface's measured distance from the surface it remeshed, step times [s]."""
    from physcomp.mesh.implicit import solid_surface
    from physcomp.mesh.surface import cap_holes

    v, f = arrays["vertices"], np.asarray(arrays["faces"], dtype=np.int64)
    info = {"route": "direct", "holes_capped": 0, "direct_failed": None, "cell": None,
            "missed_samples": 0}
    t0 = time.perf_counter()
    cv, cf, holes = (v, f, 0) if is_closed_manifold(f) else cap_holes(v, f)
    # Several pieces may overlap or touch: their union is the isosurface's job.
    if is_closed_manifold(cf) and cell_components(cf, len(cv))[0] == 1:
        try:
            tv, tt, details = _fill(cv, cf, options, options["ridge_angle_deg"])
            info.update(details, holes_capped=holes, fill_s=time.perf_counter() - t0)
            return {"vertices": tv, "tets": tt}, info
        except MeshingError as exc:
            info["direct_failed"] = str(exc)
    cell = grid_cell(v, f, options["cell"], options["max_cells"])
    sv, sf, missed = solid_surface(v, f, cell, tube=options["tube"],
                                   miss_tol=options["miss_tol_cells"] * cell,
                                   offset=options["offset_cells"])
    t1 = time.perf_counter()
    tv, tt, details = _fill(sv, sf, {**options, "thin_floor": cell}, options["iso_ridge_deg"],
                            intersection_free=True)
    info.update(details, route="isosurface", cell=cell, missed_samples=missed,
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
    import pytetwild

    options = dict(options)
    max_faces = options.pop("max_faces")
    v, f = arrays["vertices"], np.asarray(arrays["faces"], dtype=np.int64)
    decimated = len(f) > max_faces and is_edge_manifold(f)
    if decimated:
        import igl

        v, f = igl.qslim(v, f.astype(np.int32), max_faces, False)[:2]
    tv, tt = pytetwild.tetrahedralize(np.asarray(v, dtype=np.float64),
                                      np.asarray(f, dtype=np.int32), **options)
    return ({"vertices": np.asarray(tv, dtype=np.float64), "tets": np.asarray(tt, dtype=np.int64)},
            {"decimated_to": int(len(f)) if decimated else None})


#: Task name -> function(arrays, options) -> (arrays, info).
TASKS = {"gmsh": gmsh_task, "ftetwild": ftetwild_task}
