"""Verified surface remeshing: MMG's result is checked and remeshed finer where it fails.

MMG (physcomp.mesh.volume.remesh_surface) turns a closed surface into well-shaped
triangles within a Hausdorff target of it, but the target is not a bound (a sharp tip
can be cut by twice it), it does not see thin parts (a rod thinner than an edge loses
its cross-section, two close sheets can be made to cross) and it sizes from local
curvature, so its smallest edge ``hmin`` must stay well above the size of a scan's
bumps or of an isosurface's cells. :func:`remesh_verified` therefore

1. bisects the input's long edges (exact: midpoints), so that the size field and MMG's
   interpolation have vertices to work with on a coarse input, then remeshes once with
   the global targets (MMG's own sizes, ``hmin`` as given);
2. checks the result (:func:`check`): every sample of the input within its local
   tolerance of the result (``max_error``, and on thin parts ``thin_ratio`` times the
   local thickness or gap, so that a rod keeps its cross-section, but not below
   ``refine_min_ratio`` x ``max_error``), every sample of the
   result within ``max_error`` of the input (MMG places new vertices on a smooth
   interpolation of the input, which bulges out of a coarse input's flat faces: that is
   bounded globally, not relative to the thickness), no face crossing another
   (physcomp.mesh.intersect: that keeps gaps open), and edges on thin parts at most
   ``thin_edge_ratio`` times the thickness (longer ones make flat tets across the part);
3. where it fails, remeshes again with MMG's isotropic metric: the sizes of the first
   result carried to the input vertices, capped on thin parts (the first time; the
   other sizes halved near every failure), then halved near every failure, down to
   ``refine_min_ratio`` x ``hmin``, with the Hausdorff target raised
   by a factor on isosurfaces so that the curvature sizing does not refine everywhere
   below the old ``hmin`` (their cell-sized bumps); up to ``remesh_attempts`` remeshings
   in all, and none that would make more than ``max_surface_faces`` triangles (a bound
   on the work). The best remeshing is kept: none crossing itself, then the fewest
   failing points.

Changing sizes only where the check fails keeps the face count of the first result
elsewhere (the old global halving of the target doubled it on the whole surface).
Everything is deterministic (seeded samples, MMG and libigl run sequentially).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from physcomp.mesh.intersect import self_intersecting_faces
from physcomp.mesh.quality import sample_surface

#: Samples per direction in the distance check.
CHECK_SAMPLES = 50_000
#: MMG's edges deviate from their metric by up to about this factor before it splits or
#: collapses them; an edge counts as too long for a thin part beyond it.
METRIC_SLACK = 1.5


def vertex_minimum(values: np.ndarray, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Per vertex (N,), the minimum of a per-face value (M,) over its faces (inf if none)."""
    out = np.full(n_vertices, np.inf)
    np.minimum.at(out, faces.ravel(), np.repeat(values, faces.shape[1]))
    return out


def mean_edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean length (N,) of the edges at each vertex of a triangle surface (0 if none)."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    total = np.bincount(edges.ravel(), np.repeat(length, 2), minlength=len(vertices))
    count = np.bincount(edges.ravel(), minlength=len(vertices))
    return total / np.maximum(count, 1)


class Reference:
    """The surface being remeshed, with what the check needs: an AABB tree, seeded
    samples, the local tolerance per face and at each sample, the thickness per vertex."""

    def __init__(self, vertices, faces, *, max_error, thin_ratio, thin_floor, min_ratio):
        # heavy (libigl): loaded when a mesh is repaired or measured
        import igl

        from physcomp.mesh.volume import face_clearance

        self.v, self.f = vertices, np.asarray(faces, dtype=np.int64)
        self.max_error = max_error
        self.tree = igl.AABB()
        self.tree.init(self.v, self.f)
        clearance = face_clearance(self.v, self.f, thin_floor)
        self.tolerance = np.full(len(self.f), max_error)
        if thin_ratio > 0:
            self.tolerance = np.clip(thin_ratio * clearance, min_ratio * max_error, max_error)
        self.thickness = vertex_minimum(clearance, self.f, len(self.v))
        self.samples = sample_surface(self.v, self.f, CHECK_SAMPLES, seed=0)
        self.sample_tolerance = self.tolerance[self.nearest(self.samples)[1]]
        self.vertex_tree = cKDTree(self.v)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (P,), nearest face (P,)) from points (P, 3) to the reference."""
        d2, face, _ = self.tree.squared_distance(self.v, self.f, points)
        return np.sqrt(d2), face


@dataclass(frozen=True)
class Check:
    """The check of one remeshed surface."""

    points: np.ndarray
    """Points (K, 3) near which it fails (none when it passes)."""
    error: float
    """Sampled symmetric Hausdorff distance to the reference (vertex units)."""
    crossing: int
    """Faces crossing another (gmsh refuses such a boundary)."""

    def rank(self) -> tuple[bool, int]:
        """Order of preference: no crossing first, then fewer failing points."""
        return self.crossing > 0, len(self.points)


def check(ref: Reference, sv: np.ndarray, sf: np.ndarray, thin_edge_ratio: float) -> Check:
    """Where a remeshed surface (sv, sf) fails (module docstring)."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    tree = igl.AABB()
    tree.init(sv, sf)
    d_in = np.sqrt(tree.squared_distance(sv, sf, ref.samples)[0])
    back = sample_surface(sv, sf, CHECK_SAMPLES, seed=1)
    d_out = ref.nearest(back)[0]
    crossing = self_intersecting_faces(sv, sf)
    cap = thin_edge_ratio * ref.thickness[ref.vertex_tree.query(sv)[1]] if thin_edge_ratio > 0 \
        else np.inf
    coarse = mean_edge_lengths(sv, sf) > METRIC_SLACK * cap
    points = np.concatenate([ref.samples[d_in > ref.sample_tolerance],
                             back[d_out > ref.max_error],
                             sv[sf[crossing]].mean(axis=1), sv[coarse]])
    return Check(points, float(max(d_in.max(), d_out.max())), int(crossing.sum()))


def refined_sizes(ref: Reference, sizes: np.ndarray, points: np.ndarray, floor: float,
                  fixed: np.ndarray) -> np.ndarray:
    """``sizes`` (N,) at the reference vertices halved (not below ``floor``) at the vertices
    of the faces nearest to ``points`` (K, 3) and at those within a local size of them,
    except at the vertices marked ``fixed`` (N,)."""
    _, face = ref.nearest(points)
    near = ref.vertex_tree.query_ball_point(points, sizes[ref.f[face, 0]])
    hit = np.unique(np.concatenate([ref.f[face].ravel()] + [np.asarray(n, dtype=np.int64)
                                                            for n in near]))
    hit = hit[~fixed[hit]]
    out = sizes.copy()
    out[hit] = np.maximum(out[hit] / 2, floor)
    return out


def first_sizes(ref: Reference, sv: np.ndarray, sf: np.ndarray, options: dict
                ) -> tuple[np.ndarray, np.ndarray]:
    """The sizes (N,) of a first result (sv, sf) carried to the reference vertices (its mean
    edge length at the nearest vertex), capped on thin parts at ``thin_edge_ratio`` times
    the thickness, within [floor, hmax]; and the mask (N,) of the capped vertices."""
    sizes = mean_edge_lengths(sv, sf)[cKDTree(sv).query(ref.v)[1]]
    cap = options["thin_edge_ratio"] * ref.thickness if options["thin_edge_ratio"] > 0 \
        else np.full(len(sizes), np.inf)
    floor = options["refine_min_ratio"] * options["hmin"]
    return np.clip(np.minimum(sizes, cap), floor, options["hmax"]), cap < sizes


def predicted_faces(ref: Reference, sizes: np.ndarray) -> float:
    """About how many triangles MMG makes for ``sizes`` (N,) at the reference vertices:
    each face's area over that of an equilateral triangle of its mean vertex size."""
    # heavy (physcomp.mesh.surface: the mesher or solver stack): imported when used
    from physcomp.mesh.surface import face_areas

    h = sizes[ref.f].mean(axis=1)
    return float((face_areas(ref.v, ref.f) / (np.sqrt(3) / 4 * h**2)).sum())


def remesh_verified(vertices: np.ndarray, faces: np.ndarray, options: dict,
                    ridge_angle_deg: float, hausd_factor: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray, dict]:
    """MMG remeshing of a closed surface, checked and refined (module docstring).

    ``options`` (vertex units): hmax, hmin, hausd, hgrad, max_error, thin_ratio,
    thin_floor (the ray offset of the thickness measure), thin_edge_ratio,
    refine_min_ratio, remesh_attempts, split_length and split_max_faces (edges of the
    input longer than split_length are bisected first, within that many faces),
    max_surface_faces (no refinement that would make more); ``hausd_factor`` raises the
    Hausdorff target of the refined remeshings. Of the remeshings, the best by
    :meth:`Check.rank` is returned: (V, F, details) with remesh_error (sampled symmetric
    Hausdorff distance to the input), remesh_attempts, remesh_failures (points still
    failing the check, 0 when it holds), remesh_crossing (faces crossing another).
    """
    # heavy (physcomp.mesh.surface: the mesher or solver stack): imported when used
    from physcomp.mesh.surface import split_long_edges
    from physcomp.mesh.volume import remesh_surface

    vertices, faces = split_long_edges(vertices, faces, options["split_length"],
                                       options["split_max_faces"])
    ref = Reference(vertices, faces, max_error=options["max_error"],
                    thin_ratio=options["thin_ratio"], thin_floor=options["thin_floor"],
                    min_ratio=options["refine_min_ratio"])
    targets = dict(hmax=options["hmax"], hgrad=options["hgrad"],
                   ridge_angle_deg=ridge_angle_deg)
    floor = options["refine_min_ratio"] * options["hmin"]
    surface = remesh_surface(ref.v, ref.f, hmin=options["hmin"], hausd=options["hausd"],
                             **targets)
    best, sizes = None, None
    for attempt in range(1, options["remesh_attempts"] + 1):
        result = check(ref, *surface, options["thin_edge_ratio"])
        if best is None or result.rank() < best[0].rank():
            best = (result, surface, attempt)
        if len(result.points) == 0 or attempt == options["remesh_attempts"]:
            break
        if sizes is None:  # the first refinement caps thin parts and halves elsewhere
            sizes, fixed = first_sizes(ref, *surface, options)
        refined = refined_sizes(ref, sizes, result.points, floor, fixed)
        fixed[:] = False
        if predicted_faces(ref, refined) > options["max_surface_faces"]:
            break  # a bound on the work
        sizes = refined
        surface = remesh_surface(ref.v, ref.f, hmin=floor, sizes=sizes,
                                 hausd=options["hausd"] * hausd_factor, **targets)
    result, (sv, sf), attempt = best
    return sv, sf, {"remesh_error": result.error, "remesh_attempts": attempt,
                    "remesh_failures": int(len(result.points)),
                    "remesh_crossing": result.crossing}
