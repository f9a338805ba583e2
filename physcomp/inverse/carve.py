"""Carving: voids inside the body that move its centre of mass over the support, the outer
surface untouched (Make It Stand, Prevost et al. 2013, here on a tet mesh with elastic statics).

1. Refill (:func:`refill`): the shape's outer boundary, its vertices and triangles exactly as
   they are, filled again by gmsh with the interior size ``cell``: a tetrahedralized shape's
   interior tets are often as large as the shape is thick, too coarse to carve.
2. Removable tets (:func:`removable`): those whose four vertices all lie at least ``min_wall``
   from the outer boundary surface (exact point-triangle distances).  No removed tet touches
   the outer surface, and the walls left are at least that thick at the void's vertices.
3. Which to remove (:func:`threshold_scan`): the centre of mass of what remains after removing
   a set R is c(R) = (M c0 - sum_R m_i p_i) / (M - sum_R m_i) (p_i: tet centroids).  Along a
   unit direction d its projection is a ratio of two linear functions of R; removing tet i
   raises it exactly where p_i.d lies below its current value, so its maximum over sets is a
   threshold set {i: p_i.d < lambda} (and so is the least mass that reaches a given value:
   the greedy order of a fractional knapsack).  The margin inside a convex support polygon
   is the minimum over its edges of such projections on the inward normals; its relaxation
   to densities in [0, 1] is a linear-fractional program (an LP after Charnes-Cooper) whose
   optimal basic solution is again a threshold set, along d = a convex combination of the
   active edges' inward normals, but for at most one fractional tet per active edge.  So
   every prefix of the removable tets sorted by p.d is scanned for ``directions`` directions
   around the circle and each edge's inward normal, then across the best direction's
   neighbourhood (``rounds``): the least removed mass whose margin reaches ``aim`` times the
   safe margin, else the largest margin (tests/test_carve.py: within 0.5 % of the LP's).
4. Clean-up: removed tets around an edge where two void pieces touch are kept again (the
   surface stays a 2-manifold, as a print needs), and kept tets that the void cuts off from
   the shell (through faces) are removed too.

The carved body is a :class:`~physcomp.mesh.tetmesh.TetMesh` of the kept tets on compacted
vertices (:func:`sub_mesh`); its masses and stiffness follow from its tets, so the static
problem and inverse statics work on it unchanged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from physcomp.errors import MeshingError
from physcomp.inverse.settings import CarveSettings
from physcomp.mesh.child import run_task
from physcomp.mesh.implicit import surface_distances
from physcomp.mesh.io import CARVED_TARGET, INPUT_VERTEX
from physcomp.mesh.quality import sample_surface
from physcomp.mesh.tetmesh import TET_EDGES, TetMesh, boundary_faces, face_adjacency
from physcomp.metrics.stand import center_of_mass, stand_margin, support_polygon, tet_masses

#: Relative distance [-] (of the size) within which gmsh's output vertex is the input's.
_SAME_POINT_RTOL = 1e-9
#: Area-uniform samples of the void surface for its wall thickness (plus its vertices).
_WALL_SAMPLES = 20_000


@dataclass(frozen=True, eq=False)
class Carving:
    """A carved body and what the carving did."""

    mesh: TetMesh
    """The kept tets on compacted vertices, at the carved shape (the refilled target)."""
    source: np.ndarray
    """(N',) int: the input mesh's vertex at the same place (outer surface), -1 elsewhere."""
    removed_volume_fraction: float
    """Removed volume over the solid's volume [-]."""
    mass_before_kg: float
    mass_after_kg: float
    min_wall_m: float
    """The wall-thickness setting [m]."""
    margin_m: float
    """The margin of the carved body's centre of mass at the carved shape [m]."""
    reachable_margin_m: float
    """The largest margin of any threshold carving (the best any carving reaches) [m]."""
    seconds: float
    """Wall time of the carving (refill, distances, scan) [s]."""

    @property
    def outer(self) -> np.ndarray:
        """(N',) bool: the vertices of the outer surface."""
        return self.source >= 0


def carved_point_data(carving: "Carving") -> dict:
    """The point data that a carved result's rest.vtu carries: :data:`INPUT_VERTEX` and
    :data:`CARVED_TARGET`."""
    return {INPUT_VERTEX: carving.source, CARVED_TARGET: carving.mesh.vertices}


def on_input(points: np.ndarray, input_vertex: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``points`` (N', 3) that are vertices of the input mesh and their indices
    there: (points (K, 3), indices (K,)); ``input_vertex`` (N',) int (-1: not one), None:
    every row is the input vertex of its index (an uncarved result)."""
    if input_vertex is None:
        return points, np.arange(len(points))
    on = input_vertex >= 0
    return points[on], input_vertex[on]


def outer_faces(tets: np.ndarray, input_vertex: np.ndarray | None) -> np.ndarray:
    """The boundary triangles (F, 3) of ``tets`` (Z, 4) on the outer surface: all of them for
    an uncarved result (``input_vertex`` None), else those whose vertices are input
    vertices (a carved body's void touches none)."""
    faces = boundary_faces(tets)
    return faces if input_vertex is None else faces[np.all(input_vertex[faces] >= 0, axis=1)]


def refill(tets: np.ndarray, shape: np.ndarray, cell_m: float, settings: CarveSettings
           ) -> tuple[TetMesh, np.ndarray]:
    """The solid bounded by the boundary of (shape (N, 3) [m], tets (Z, 4)) filled again by
    gmsh with interior size ``cell_m`` [m]: (mesh, source (N',) int: the input vertex of each
    outer vertex, -1 for new ones).  The outer vertices keep their coordinates bit for bit and
    the outer triangles are the input's; MeshingError where gmsh does not keep them."""
    faces = boundary_faces(tets)
    used, inverse = np.unique(faces, return_inverse=True)
    V, F = shape[used], inverse.reshape(faces.shape)
    lo, length = V.min(axis=0), float(np.ptp(V, axis=0).max())
    out = run_task("fill", {"vertices": (V - lo) / length, "faces": F},
                   {"size_max": cell_m / length}, time_limit_s=settings.time_limit_s,
                   memory_limit_gb=settings.memory_limit_gb)
    tv = out.arrays["vertices"] * length + lo
    dist, near = cKDTree(V).query(tv)
    source = np.where(dist <= _SAME_POINT_RTOL * length, used[near], -1)
    if (source >= 0).sum() != len(used):
        raise MeshingError("the refill moved or split the outer surface's vertices")
    tv[source >= 0] = shape[source[source >= 0]]
    mesh = TetMesh.oriented(tv, out.arrays["tets"])
    if not same_outer_faces(mesh.tets, source, faces):
        raise MeshingError("the refill did not keep the outer surface's triangles")
    return mesh, source


def same_outer_faces(tets: np.ndarray, source: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the boundary of ``tets`` contains every triangle of ``faces`` (input vertex
    indices; ``source`` maps the mesh's vertices to them), with the same orientation."""
    mine = boundary_faces(tets)
    mine = source[mine[np.all(source[mine] >= 0, axis=1)]]
    rolled = lambda f: {tuple(np.roll(t, -int(np.argmin(t)))) for t in f.tolist()}  # noqa: E731
    return rolled(faces) <= rolled(mine)


def removable(mesh: TetMesh, outer_faces: np.ndarray, wall_m: float) -> np.ndarray:
    """(Z,) bool: the tets whose four vertices lie at least ``wall_m`` [m] from the surface
    of the triangles ``outer_faces`` (F, 3)."""
    depth = surface_distances(mesh.vertices, mesh.vertices, outer_faces)
    return np.all(depth[mesh.tets] >= wall_m, axis=1)


def inward_edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals (K, 2) and offsets (K,) of a counter-clockwise convex polygon
    (K, 2): a point q is inside where n . q >= off for every edge."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    e = b - a
    n = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]
    return n, np.einsum("ij,ij->i", n, a)


def threshold_scan(p: np.ndarray, m: np.ndarray, M: float, moment: np.ndarray,
                   polygon: np.ndarray, aim: float, directions: int, rounds: int = 2
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The threshold carvings (module docstring, step 3) of the removable tets (centroids
    p (R, 2) [m], masses m (R,) [kg]; M [kg] and moment (2,) [kg m]: the whole body's mass
    and first moment in xy): (indices to remove: the least mass whose margin reaches ``aim``
    [m], else the largest margin; indices of the largest margin).  ``directions`` angles
    around the circle and the edges' inward normals, then ``rounds`` times ``directions``
    angles across the neighbourhood of the best one so far, each round narrower."""
    n, off = inward_edges(polygon)
    best = {"chosen": (False, -np.inf, None, 0.0), "top": (-np.inf, None, 0.0)}

    def scan(angle: float) -> None:
        d = np.array([np.cos(angle), np.sin(angle)])
        order = np.argsort(p @ d, kind="stable")
        cm = np.concatenate([[0.0], np.cumsum(m[order])])
        cmom = np.concatenate([np.zeros((1, 2)), np.cumsum(m[order, None] * p[order], axis=0)])
        g = (((moment - cmom) / (M - cm)[:, None]) @ n.T - off).min(axis=1)
        k = int(np.argmax(g))      # g: the margin where inside (a lower bound outside)
        if g[k] > best["top"][0]:
            best["top"] = (g[k], order[:k], angle)
        reach = np.flatnonzero(g >= aim)
        cand = (True, -cm[reach[0]], order[:reach[0]], angle) if len(reach) else \
            (False, g[k], order[:k], angle)
        if cand[:2] > best["chosen"][:2]:
            best["chosen"] = cand

    step = 2 * np.pi / directions
    for angle in np.concatenate([np.arange(directions) * step, np.arctan2(n[:, 1], n[:, 0])]):
        scan(angle)
    for _ in range(rounds):
        centre = best["chosen"][3]
        for angle in centre + np.linspace(-step, step, directions):
            scan(angle)
        step *= 2.0 / directions
    return best["chosen"][2], best["top"][1]


def remaining_margin(p: np.ndarray, m: np.ndarray, removed: np.ndarray,
                     polygon: np.ndarray) -> float:
    """The margin [m] in ``polygon`` of the centre of mass (xy) of the tets (centroids p
    (Z, 2), masses m (Z,)) left after removing the indices ``removed``."""
    keep = np.ones(len(m), dtype=bool)
    keep[removed] = False
    return stand_margin(m[keep] @ p[keep] / m[keep].sum(), polygon)


def shell_piece(tets: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``keep`` (Z,) bool without the kept tets cut off from the largest face-connected piece."""
    idx = np.flatnonzero(keep)
    local = np.full(len(tets), -1)
    local[idx] = np.arange(len(idx))
    pairs = face_adjacency(tets)
    pairs = local[pairs[np.all(keep[pairs], axis=1)]]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (len(idx), len(idx)))
    labels = connected_components(graph, directed=False)[1]
    out = np.zeros_like(keep)
    out[idx[labels == np.bincount(labels).argmax()]] = True
    return out


def manifold_void(tets: np.ndarray, keep: np.ndarray, max_rounds: int = 50) -> np.ndarray:
    """``keep`` (Z,) bool with the removed tets around every boundary edge that more than
    two boundary triangles share (two void pieces touching along an edge: a surface that
    is not a 2-manifold, which no slicer reads) kept again, until there is none."""
    keep = keep.copy()
    n = int(tets.max()) + 1
    code = lambda e: e.min(axis=-1) * n + e.max(axis=-1)  # noqa: E731
    tet_edges = code(tets[:, TET_EDGES])                 # (Z, 6)
    for _ in range(max_rounds):
        faces = boundary_faces(tets[keep])
        edges, counts = np.unique(code(faces[:, [[0, 1], [1, 2], [2, 0]]]).ravel(),
                                  return_counts=True)
        bad = edges[counts > 2]
        if not len(bad):
            break
        keep |= np.isin(tet_edges, bad).any(axis=1)
    return keep


def sub_mesh(mesh: TetMesh, keep: np.ndarray) -> tuple[TetMesh, np.ndarray]:
    """The tets ``keep`` (Z,) bool of ``mesh`` on their own vertices: (sub-mesh, the index
    in ``mesh`` of each of its vertices (N',))."""
    used, inverse = np.unique(mesh.tets[keep], return_inverse=True)
    return TetMesh(mesh.vertices[used], inverse.reshape(-1, 4)), used


def carve(tets: np.ndarray, shape: np.ndarray, rho: float, contact_tol: float, safe_m: float,
          size: float, settings: CarveSettings) -> tuple[Carving | None, str]:
    """The carving of the body (tets (Z, 4) at ``shape`` (N, 3) [m], density rho [kg/m^3])
    that brings its centre of mass over its support (module docstring): (carving, '') or
    (None, why there is none).  ``safe_m``: the safe margin [m]; ``size`` [m]."""
    t0 = time.perf_counter()
    polygon = support_polygon(shape, contact_tol)
    if len(polygon) < 3:
        kind = "a point" if len(polygon) == 1 else "a segment"
        return None, f"the support is {kind}: no centre of mass can lie inside it"
    m0 = tet_masses(shape, tets, rho)
    solid_margin = stand_margin(center_of_mass(shape, tets, m0)[:2], polygon)
    if solid_margin >= settings.aim * safe_m:
        return None, (f"the centre of mass already lies {solid_margin:.3g} m inside the "
                      "support: no carving is needed for it")
    wall = settings.min_wall * size
    try:
        solid, source = refill(tets, shape, settings.cell * size, settings)
    except MeshingError as exc:
        return None, f"the refill failed ({exc})"
    outer_faces = boundary_faces(solid.tets)
    can = removable(solid, outer_faces, wall)
    if not can.any():
        return None, f"too thin to hollow: no tet lies {wall:.3g} m inside the outer surface"
    masses = tet_masses(solid.vertices, solid.tets, rho)
    p = solid.vertices[solid.tets].mean(axis=1)[:, :2]
    idx = np.flatnonzero(can)
    removed, top = threshold_scan(p[idx], masses[idx], masses.sum(), masses @ p, polygon,
                                  settings.aim * safe_m, settings.directions, settings.rounds)
    keep = np.ones(solid.n_tets, dtype=bool)
    keep[idx[removed]] = False
    keep = shell_piece(solid.tets, manifold_void(solid.tets, keep))
    if keep.all():
        return None, "no carving moves the centre of mass towards the support"
    if not same_outer_faces(solid.tets[keep], source, boundary_faces(tets)):
        return None, "the void would cut the outer surface apart"
    body, used = sub_mesh(solid, keep)
    return Carving(body, source[used], float(masses[~keep].sum() / masses.sum()),
                   float(masses.sum()), float(masses[keep].sum()), wall,
                   remaining_margin(p, masses, np.flatnonzero(~keep), polygon),
                   remaining_margin(p, masses, idx[top], polygon),
                   time.perf_counter() - t0), ""


def min_wall(vertices: np.ndarray, tets: np.ndarray, outer: np.ndarray) -> float:
    """The thinnest wall [m] between the void surface and the outer surface of a carved body
    (vertices (N, 3) [m], tets (Z, 4), ``outer`` (N,) bool its outer-surface vertices): the
    least distance from the void surface (its vertices and area-uniform samples) to the
    outer triangles; inf without a void."""
    faces = boundary_faces(tets)
    on_outer = np.all(outer[faces], axis=1)
    if on_outer.all():
        return float("inf")
    points = sample_surface(vertices, faces[~on_outer], _WALL_SAMPLES)
    return float(surface_distances(points, vertices, faces[on_outer]).min())
