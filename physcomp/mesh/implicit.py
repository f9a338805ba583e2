"""A closed, non-self-intersecting surface for any input: an isosurface of the winding number.

Inputs may be open (scans with holes), non-manifold, self-intersecting or in
overlapping pieces. Their solid is the space where the generalized winding number w
exceeds 1/2, as for fTetWild. The field

    s(p) = -d(p) where w(p) > 1/2, else +d(p),   minus an offset, clipped to +-band,

with d the distance to the input triangles, has that solid's boundary, grown by the
offset (half a cell), as its zero set; across a hole it jumps from +d to -d, which caps the hole. Marching cubes
extract the zero set on the finest cells of an octree, refined only where the zero set
can pass: cells that can reach the surface (a corner distance below the cell
diagonal), with a sign change, or with w near 1/2 (hole caps). Marching cubes give a
closed, oriented 2-manifold without self-intersections, which a constrained mesher
needs. Everything is deterministic: w (libigl's fast winding number) and d (an AABB
tree) are evaluated point by point.

Parts thinner than a cell can fall between the grid points and vanish. Every input
sample outside the extracted surface and farther than ``miss_tol`` from it marks such a
part; the solid is then extended by a tube of radius ``tube`` around those samples (at
least a cell, so that the grid sees it) and extracted again (:func:`solid_surface`).
Slits and cavities narrower than a cell are closed by the grid.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from physcomp.mesh.quality import sample_surface
from physcomp.mesh.surface import face_areas, is_closed_manifold

#: Grid origin offsets, in cells (irrational fractions), tried in turn by
#: :func:`solid_surface` until the extracted surface is closed: the octree's refinement
#: can skip a cell the zero set crosses, leaving a crack (the stanford bunny turned y-up:
#: 3 open edges of 170,733 at the first offset, none at the second), which gmsh then
#: cannot fill.
GRID_SHIFTS = (0.5 * (np.sqrt(5.0) - 1.0), np.sqrt(2.0) - 1.0, np.sqrt(3.0) - 1.6)
GRID_SHIFT = GRID_SHIFTS[0]
#: Field values closer to 0 than this many cells are moved to it (keeping their sign).
SNAP = 0.01
#: Octree depth, clipping band [cells] and hole-cap margin of :func:`isosurface`'s defaults.
LEVELS, BAND, MARGIN = 4, 2.0, 0.25
#: Samples nearer than this many cells to the first isosurface are not carved: they are
#: on its outer side (a lip next to a closed slit), which a ball would erode.
CARVE_DEPTH = 0.25
#: Corner offsets of a cube in the order libigl's marching cubes expects.
CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                    [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)


class _Field:
    """Point values of the winding-number-signed distance (see the module docstring),
    before the tubes, the carving and the clipping (:func:`_shaped`)."""

    def __init__(self, vertices, faces, offset):
        # heavy (libigl): loaded when a mesh is repaired or measured
        import igl

        self.v, self.f, self.offset = vertices, faces, offset
        self.tree = igl.AABB()
        self.tree.init(vertices, faces)

    def __call__(self, points):
        """(s (P,), distance to the zero set's sources (P,), w (P,)) at points (P, 3)."""
        # heavy (libigl): loaded when a mesh is repaired or measured
        import igl

        w = igl.fast_winding_number(self.v, self.f, points)
        d = np.sqrt(self.tree.squared_distance(self.v, self.f, points)[0])
        return np.where(w > 0.5, -d, d) - self.offset, np.abs(d - self.offset), w


def _shaped(points, values, band, tubes, carve):
    """Field values (K, 3) at points (K, 3) from :class:`_Field`'s (values (K, 3)): the
    union with the balls ``tubes`` (cKDTree, radius), less the balls ``carve``, clipped
    to +-``band``."""
    s, near, w = values[:, 0], values[:, 1], values[:, 2]
    if tubes is not None:
        tree, radius = tubes
        dt = tree.query(points, distance_upper_bound=radius + 4 * band)[0] - radius
        s, near = np.minimum(s, dt), np.minimum(near, np.abs(dt))
    if carve is not None:  # balls removed from the solid
        tree, radius = carve
        dc = tree.query(points, distance_upper_bound=radius + 4 * band)[0] - radius
        s, near = np.maximum(s, -dc), np.minimum(near, np.abs(dc))
    return np.stack([np.clip(s, -band, band), near, w], axis=1)


class _Cache:
    """:class:`_Field` values at integer grid points (keys), computed once each."""

    def __init__(self, field, origin, cell, shape):
        self.field, self.origin, self.cell, self.shape = field, origin, cell, shape
        self.keys = np.zeros(0, dtype=np.int64)
        self.values = np.zeros((0, 3))

    def key(self, ijk):
        return (ijk[..., 0] * self.shape[1] + ijk[..., 1]) * self.shape[2] + ijk[..., 2]

    def point(self, keys):
        n1, n2 = self.shape[1], self.shape[2]
        ijk = np.stack([keys // (n1 * n2), (keys // n2) % n1, keys % n2], axis=-1)
        return self.origin + self.cell * ijk

    def lookup(self, keys):
        """Values (K, 3) = (s, near, w) at the grid points ``keys`` (K,), computing new ones."""
        unique, inverse = np.unique(keys, return_inverse=True)
        at = np.searchsorted(self.keys, unique)
        known = np.append(self.keys, -1)[np.minimum(at, len(self.keys))] == unique
        new = unique[~known]
        if len(new):
            self.keys = np.concatenate([self.keys, new])
            self.values = np.concatenate([self.values, np.stack(self.field(self.point(new)), 1)])
            order = np.argsort(self.keys, kind="stable")
            self.keys, self.values = self.keys[order], self.values[order]
        return self.values[np.searchsorted(self.keys, unique)][inverse.ravel()]


def _flags(values, diagonal, margin):
    """Per cell (C,): a sign change, the surface within ``diagonal``, w near 1/2 (values (C, 8, 3))."""
    s, near, w = values[..., 0], values[..., 1], values[..., 2]
    mixed = (s < 0).any(axis=1) & (s >= 0).any(axis=1)
    return mixed, near.min(axis=1) <= diagonal, np.abs(w - 0.5).min(axis=1) < margin


def isosurface(vertices: np.ndarray, faces: np.ndarray, cell: float, *, levels: int = LEVELS,
               offset: float = 0.0,
               tubes: tuple[np.ndarray, float] | None = None,
               carve: tuple[np.ndarray, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The zero set of the clipped winding-number-signed distance of a triangle soup.

    vertices (N, 3), faces (M, 3); ``cell`` is the finest cell size (vertex units),
    ``levels`` the octree depth below the coarsest cells (2**levels cells); the field is
    clipped at :data:`BAND` cells, and a cell is refined as a possible hole cap where a
    corner's w comes within :data:`MARGIN` of 1/2. The solid is grown by ``offset``
    cells: every part is then at least twice that thick and gaps narrower than that are
    closed, so the surface has no two sheets closer than about a cell, which remeshing
    could make cross. ``tubes`` (points (K, 3), radius)
    adds the union of balls of that radius around the points to the solid, ``carve``
    (points, radius) removes such balls from it (after the tubes). Returns an
    outward-oriented closed surface (V (N', 3), F (M', 3)).
    """
    cache = _grid(vertices, faces, cell, levels, offset)
    return _extract(cache, levels, BAND, MARGIN, tubes, carve)


def _grid(vertices, faces, cell, levels, offset, shift=GRID_SHIFT) -> "_Cache":
    """The field's cache on the grid of :func:`isosurface` (cell size ``cell``, coarsest
    cells 2**levels, ``offset`` in cells, origin ``shift`` cells off), shared by
    extractions with other tubes."""
    coarse = 2**levels
    # A grid origin off any round number, so that axis-aligned faces do not lie on grid planes.
    lo = vertices.min(axis=0) - (2 + shift) * cell
    n0 = np.ceil((vertices.max(axis=0) + 2 * cell - lo) / (coarse * cell)).astype(np.int64)
    field = _Field(vertices, np.asarray(faces, dtype=np.int64), offset * cell)
    return _Cache(field, lo, cell, n0 * coarse + 1)


def _extract(cache: "_Cache", levels, band, margin, tubes, carve):
    """Marching cubes on the octree of :func:`isosurface` over ``cache``'s grid."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    cell, coarse = cache.cell, 2**levels
    trees = [None if b is None else (cKDTree(b[0]), b[1]) for b in (tubes, carve)]

    def lookup(keys):
        unique, inverse = np.unique(keys, return_inverse=True)
        values = _shaped(cache.point(unique), cache.lookup(unique), band * cell, *trees)
        return values[inverse.ravel()]

    n0 = (cache.shape - 1) // coarse
    cells = np.stack(np.meshgrid(*(np.arange(n) for n in n0), indexing="ij"), -1).reshape(-1, 3)
    cells = cells * coarse
    step = coarse
    while True:
        corners = cells[:, None, :] + CORNERS * step
        values = lookup(cache.key(corners).ravel()).reshape(-1, 8, 3)
        mixed, close, cap = _flags(values, step * cell * np.sqrt(3), margin)
        if step == 1:
            cells = cells[mixed]
            break
        keep = mixed | close | cap
        cells, values = cells[keep], values[keep]
        # A child holds one corner of its parent: it can reach the surface only if that
        # corner is within the child's diagonal; caps (w near 1/2) are refined whole.
        step //= 2
        whole = (cap | (mixed & ~close))[keep]
        child = (values[..., 1] <= step * cell * np.sqrt(3)) | whole[:, None]
        cells = (cells[:, None, :] + CORNERS * step)[child]
    keys = cache.key(cells[:, None, :] + CORNERS)
    unique, inverse = np.unique(keys, return_inverse=True)
    s = lookup(unique)[:, 0]
    # Crossings at least 1 % of an edge away from grid points: no (nearly) degenerate triangle.
    s = np.where(np.abs(s) < SNAP * cell, np.where(s < 0, -SNAP, SNAP) * cell, s)
    v, f, _ = igl.marching_cubes(s, cache.point(unique), inverse.reshape(-1, 8), 0.0)
    return _outward(v, np.asarray(f, dtype=np.int64))


def _outward(vertices, faces):
    """Faces reversed if the surface encloses negative volume."""
    t = vertices[faces]
    volume = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum()
    return vertices, (faces if volume >= 0 else faces[:, ::-1].copy())


def surface_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact distance (P,) from points (P, 3) to a triangle surface (AABB tree)."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    tree = igl.AABB()
    faces = np.asarray(faces, dtype=np.int64)
    tree.init(vertices, faces)
    return np.sqrt(tree.squared_distance(vertices, faces, points)[0])


def open_sided(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray,
               probe: float) -> np.ndarray:
    """Mask (P,): on at least one side of each point (on the surface), ``probe`` along its
    nearest face's normal, the surface's winding number is below 1/2: the point lies on
    the boundary of the surface's solid, not inside it (a part covered by another)."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    tree = igl.AABB()
    tree.init(vertices, faces)
    t = vertices[faces[tree.squared_distance(vertices, faces, points)[1]]]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    w = [igl.fast_winding_number(vertices, faces, points + side * probe * normal)
         for side in (1.0, -1.0)]
    return np.minimum(*w) < 0.5


def _with_neighbours(samples: np.ndarray, marked: np.ndarray, radius: float) -> np.ndarray:
    """Mask (P,) of the marked samples and those within ``radius`` of one."""
    return cKDTree(samples[marked]).query(samples, distance_upper_bound=radius)[0] < np.inf


def _carve_points(vertices, faces, v, f, samples, depth, wall, cell) -> np.ndarray:
    """The samples to carve around: the walls (mask ``wall``) and the samples within two
    cells of them that lie inside the first isosurface (v, f) at least ``CARVE_DEPTH``
    cells deep (``depth`` (P,), distances to it) and on the boundary of the input's solid:
    the rest of the closed slit up to its mouth, not the outer side of its walls."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    near = _with_neighbours(samples, wall, 2 * cell) & (depth > CARVE_DEPTH * cell) & ~wall
    at = np.flatnonzero(near)
    keep = igl.fast_winding_number(v, f, samples[at]) >= 0.5
    at = at[keep][open_sided(vertices, faces, samples[at[keep]], SNAP * cell)]
    return np.concatenate([samples[wall], samples[at]])


def solid_surface(vertices: np.ndarray, faces: np.ndarray, cell: float, *, tube: float,
                  miss_tol: float, offset: float = 0.0, carve: float = 1.0,
                  max_samples: int = 1_000_000) -> tuple[np.ndarray, np.ndarray, dict]:
    """:func:`isosurface` with the thin parts and narrow slits it loses restored.

    The input is sampled (area-uniform, about one sample per cell face, at most
    ``max_samples``, plus its vertices; seeded). Samples farther than ``miss_tol`` from
    the first isosurface are lost: outside it, a part thinner than a cell, which gets
    tubes of radius ``tube`` (at least a cell, so that the grid sees it); inside it and
    on the boundary of the input's solid (:func:`open_sided`), the wall of a slit or
    cavity narrower than a cell that the grid closed, which is carved open by balls of
    ``carve`` cells around those samples. The samples within two cells of lost ones get
    the same, so that a tube reaches the part that was kept and a slit its mouth (for a
    slit only those inside the first isosurface: :func:`_carve_points`). Samples
    inside the input's own solid (covered parts) are left. Returns (V, F, {"tubes": number
    of tube samples, "carved": number of carved samples, "grid_shift": the grid offset
    of :data:`GRID_SHIFTS` that gave a closed surface}).
    """
    faces = np.asarray(faces, dtype=np.int64)
    options = {"tube": tube, "miss_tol": miss_tol, "offset": offset, "carve": carve,
               "max_samples": max_samples}
    for shift in GRID_SHIFTS:
        v, f, counts = _solid_surface_on(vertices, faces, cell, shift, options)
        if is_closed_manifold(f):
            break
    return v, f, {**counts, "grid_shift": float(shift)}


def _solid_surface_on(vertices, faces, cell, shift, options: dict):
    """:func:`solid_surface` on the grid offset ``shift``; ``options``: its keyword arguments
    (tube, miss_tol, offset, carve, max_samples)."""
    # heavy (libigl): loaded when a mesh is repaired or measured
    import igl

    tube, miss_tol, offset, carve, max_samples = (
        options[k] for k in ("tube", "miss_tol", "offset", "carve", "max_samples"))
    cache = _grid(vertices, faces, cell, LEVELS, offset, shift)
    v, f = _extract(cache, LEVELS, BAND, MARGIN, None, None)
    area = float(face_areas(vertices, faces).sum())
    samples = sample_surface(vertices, faces, int(min(max_samples, area / cell**2)), seed=0)
    depth = surface_distances(samples, v, f)
    far = depth > miss_tol
    inside = np.zeros(len(samples), dtype=bool)
    inside[far] = igl.fast_winding_number(v, f, samples[far]) >= 0.5
    wall = np.zeros(len(samples), dtype=bool)
    wall[inside] = open_sided(vertices, faces, samples[inside], SNAP * cell)
    lost = far & ~inside
    counts = {"tubes": 0, "carved": 0}
    if not (lost.any() or wall.any()):
        return v, f, counts
    tubes = carved = None
    if lost.any():
        tubes = (samples[_with_neighbours(samples, lost, 2 * cell)], max(tube, cell))
        counts["tubes"] = int(len(tubes[0]))
    if wall.any():
        carved = (_carve_points(vertices, faces, v, f, samples, depth, wall, cell), carve * cell)
        counts["carved"] = int(len(carved[0]))
    v, f = _extract(cache, LEVELS, BAND, MARGIN, tubes, carved)  # the field computed once
    return v, f, counts
