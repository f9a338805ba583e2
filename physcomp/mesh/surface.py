"""Surface repair before tetrahedralization: welding, components, normalization, sheets, base.

Surfaces are vertices V (N, 3) float64 and triangles F (M, 3) int64. Real
reconstruction outputs are open, non-manifold, multi-piece and split at UV seams;
these functions make them ready for the mesher and the SPEC section 2 conventions:

- :func:`weld` merges vertices with identical positions (seam splits);
- :func:`count_components` counts pieces (faces sharing a vertex after welding);
- :func:`largest_component` keeps the piece of largest area, :func:`orient_outward`
  turns inside-out pieces right side out;
- :func:`up_rotation` and :func:`normalize` put the shape z-up, longest side
  ``size_m``, x/y centred at 0, min z at 0;
- :func:`sheet_faces` and :func:`thicken_sheets` give zero-thickness sheets
  (leaves, petals, cloth) a minimum thickness so that they become thin solids, and
  :func:`inflate_thin_components` does the same for closed pieces thinner than it;
- :func:`flatten_base` clips the bottom of the shape to a flat base.
"""

from __future__ import annotations

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.mesh.components import cell_components
from physcomp.mesh.settings import SIZE_M, UP_ROTATION_ROWS
from physcomp.settings import check_choice


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices with exactly equal positions; faces are re-indexed, none removed.

    vertices (N, 3), faces (M, k). Returns (V (N', 3), F (M, k)). Faces that become
    degenerate are kept: they still connect their vertices.
    """
    v = np.asarray(vertices, dtype=np.float64) + 0.0  # + 0.0 turns -0.0 into 0.0
    unique, inverse = np.unique(v, axis=0, return_inverse=True)
    return unique, inverse.ravel()[np.asarray(faces, dtype=np.int64)]


def remove_unreferenced(vertices: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop vertices no cell uses; cells (M, k) re-indexed, order kept."""
    used, inverse = np.unique(cells, return_inverse=True)
    return vertices[used], inverse.reshape(cells.shape)


def count_components(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Connected components: faces sharing a vertex after merging duplicate positions (SPEC 4.1)."""
    v, f = weld(vertices, faces)
    return cell_components(f, len(v))[0]


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas (M,) in the squared unit of the vertices."""
    t = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def largest_component(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The connected component (faces sharing a vertex) of largest surface area.

    Area rather than face count, so that a finely tessellated small part does not
    beat a coarse large one. Unreferenced vertices are dropped.
    """
    n, labels = cell_components(faces, len(vertices))
    if n > 1:
        area = np.bincount(labels, weights=face_areas(vertices, faces), minlength=n)
        faces = faces[labels == np.argmax(area)]
    return remove_unreferenced(vertices, faces)


def dropped_volume_share(vertices: np.ndarray, faces: np.ndarray) -> float:
    """The volume fraction [-] of a surface (V (N, 3), F (M, 3)) outside the component that
    :func:`largest_component` keeps; each component's volume by the divergence theorem (its
    absolute value: exact for a closed piece, an estimate for an open one)."""
    n, labels = cell_components(faces, len(vertices))
    if n <= 1:
        return 0.0
    t = vertices[faces] - vertices.mean(axis=0)
    signed = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    volume = np.abs(np.bincount(labels, weights=signed, minlength=n))
    area = np.bincount(labels, weights=face_areas(vertices, faces), minlength=n)
    total = volume.sum()
    return float(1.0 - volume[np.argmax(area)] / total) if total > 0 else 0.0


#: Proper rotations (3, 3) taking the named axis of a file to +z
#: (physcomp.mesh.settings.UP_ROTATION_ROWS, as arrays).
UP_ROTATIONS = {axis: np.array(rows) for axis, rows in UP_ROTATION_ROWS.items()}


def up_rotation(up: str) -> np.ndarray:
    """The rotation (3, 3) that maps the axis ``up`` (a key of :data:`UP_ROTATIONS`) to +z;
    ConfigError for another name."""
    return UP_ROTATIONS[check_choice(up, UP_ROTATIONS, "up")]


def normalize(vertices: np.ndarray, size_m: float) -> np.ndarray:
    """SPEC section 2: uniform scale to longest bbox side ``size_m`` [m], x/y centred, min z 0.

    vertices (N, 3) in any unit; returns (N, 3) in metres. The longest side and
    min z are exact to rounding (about 1e-16 relative).
    """
    origin, scale = normalization(vertices, size_m)
    return (vertices - origin) * scale


def normalization(vertices: np.ndarray, size_m: float = SIZE_M) -> tuple[np.ndarray, float]:
    """The (origin (3,), scale [m per unit]) of :func:`normalize`: v -> (v - origin) * scale."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    if not extent > 0:
        raise InvalidValue("the shape has zero extent")
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]), size_m / extent


def flatten_base(vertices: np.ndarray, depth: float) -> np.ndarray:
    """Clip the bottom ``depth`` (vertex units) of a surface to a flat base at the old min z.

    Vertices below min z + depth are projected up onto that plane and the shape is
    moved down by ``depth``, so min z is unchanged and the shape is ``depth`` lower.
    The surface stays closed where it was; the faces below the plane become the flat
    base (possibly degenerate, which the mesher tolerates).
    """
    z0 = vertices[:, 2].min()
    if not 0 < depth < vertices[:, 2].max() - z0:
        raise InvalidValue(f"base depth {depth} must be positive and below the shape height")
    out = vertices.copy()
    out[:, 2] = np.maximum(out[:, 2], z0 + depth) - depth
    return out


def winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                    chunk: int = 2_000_000) -> np.ndarray:
    """Generalized winding number (P,) of a triangle surface at points (P, 3).

    Sum of the signed solid angles of the triangles over 4 pi (Van Oosterom and
    Strackee): 1 inside and 0 outside a closed outward surface, about +-1/2 on
    either side of an open sheet. Every term of the formula is expanded in p
    (e.g. det[A-p, B-p, C-p] = det[A, B, C] - p . (AxB + BxC + CxA)), so that the
    (P, M) point-face interactions are matrix products; ``chunk`` bounds the number
    of interactions held at once. Coordinates should be of order 1 (normalized).
    """
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    det = np.einsum("mk,mk->m", a, np.cross(b, c))
    nsum = np.cross(a, b) + np.cross(b, c) + np.cross(c, a)
    sq = [np.einsum("mk,mk->m", u, v) for u, v in ((a, a), (b, b), (c, c), (a, b), (a, c), (b, c))]
    step = max(1, chunk // max(len(faces), 1))
    out = np.empty(len(points))
    for s in range(0, len(points), step):
        p = points[s:s + step]
        pp = np.einsum("pk,pk->p", p, p)[:, None]
        pa, pb, pc = p @ a.T, p @ b.T, p @ c.T
        la = np.sqrt(np.maximum(sq[0] - 2 * pa + pp, 0))
        lb = np.sqrt(np.maximum(sq[1] - 2 * pb + pp, 0))
        lc = np.sqrt(np.maximum(sq[2] - 2 * pc + pp, 0))
        num = det - p @ nsum.T
        den = (la * lb * lc + (sq[3] - pa - pb + pp) * lc + (sq[4] - pa - pc + pp) * lb
               + (sq[5] - pb - pc + pp) * la)
        out[s:s + step] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
    return out


def sheet_faces(vertices: np.ndarray, faces: np.ndarray, *, probe: float,
                threshold: float = 0.75, max_samples: int = 128, seed: int = 0) -> np.ndarray:
    """Mask (M,) of faces of zero-thickness sheets: open surfaces enclosing no volume.

    The test uses the generalized winding number w, as the mesher does (it keeps
    space where w > 1/2). A face of a solid has |w| about 1 just behind it and 0 just
    in front; a face of an open sheet about 1/2 on both sides (0 for a sheet stored
    twice with opposite windings), so the mesher would drop it. Up to
    ``max_samples`` faces (a seeded random subset of those with positive area) are
    probed at distance ``probe`` (vertex units) on both sides along their normal; a
    sample is a sheet where both |w| are below ``threshold``. Every face takes the
    verdict of the nearest sampled face centroid. Thin but closed parts are solids
    here: their thickness is left to the mesher's envelope.
    """
    from scipy.spatial import cKDTree  # heavy: scipy, imported where needed

    area = face_areas(vertices, faces)
    good = np.flatnonzero(area > 0)
    if len(good) == 0:
        return np.zeros(len(faces), dtype=bool)
    rng = np.random.default_rng(seed)
    sample = good if len(good) <= max_samples else rng.choice(good, max_samples, replace=False)
    t = vertices[faces[sample]]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    centroid = t.mean(axis=1)
    w = winding_numbers(np.concatenate([centroid + probe * normal, centroid - probe * normal]),
                        vertices, faces).reshape(2, -1)
    sheet = np.abs(w).max(axis=0) < threshold
    nearest = cKDTree(centroid).query(vertices[faces].mean(axis=1))[1]
    return sheet[nearest]


def _component_volumes(vertices: np.ndarray, faces: np.ndarray):
    """(labels (M,), signed volume (C,), area (C,)) of the components (faces sharing a vertex).

    The volume is the divergence-theorem sum of cones from the component's area
    centroid: exact for a closed piece, and for an open one the volume "seen" from its
    own centre, not from wherever the origin happens to be.
    """
    n, labels = cell_components(faces, len(vertices))
    t = vertices[faces]
    area = face_areas(vertices, faces)
    total = np.bincount(labels, weights=area, minlength=n)
    centre = np.stack([np.bincount(labels, weights=area * t[:, :, k].mean(axis=1), minlength=n)
                       for k in range(3)], axis=1) / np.where(total > 0, total, 1.0)[:, None]
    t = t - centre[labels][:, None, :]
    signed = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    return labels, np.bincount(labels, weights=signed, minlength=n), total


def orient_outward(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces (M, 3) with every inside-out component (negative enclosed volume) reversed.

    The mesher keeps space of winding number above 1/2; inside an inside-out piece it
    is -1, so the piece would vanish.
    """
    labels, volume, _ = _component_volumes(vertices, faces)
    out = faces.copy()
    flip = volume[labels] < 0
    out[flip] = out[flip][:, ::-1]
    return out


def inflate_thin_components(vertices: np.ndarray, faces: np.ndarray,
                            thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Inflate closed components whose mean thickness is below ``thickness`` (vertex units).

    A component's mean thickness is 2 |volume| / area (exact for a thin slab). Its
    vertices move outward along the vertex normals (outward by the sign of the
    volume) by half the missing thickness, so the surface stays closed and the part
    reaches about ``thickness``. Components of zero volume (sheets) are left to
    :func:`thicken_sheets`. Returns (vertices (N, 3), mask (M,) of inflated faces).
    """
    labels, volume, area = _component_volumes(vertices, faces)
    mean = np.divide(2.0 * np.abs(volume), area, out=np.full(len(area), np.inf), where=area > 0)
    grow = np.where((volume != 0) & (mean < thickness), 0.5 * (thickness - mean), 0.0)
    grow *= np.sign(volume)
    shift = np.zeros(len(vertices))
    shift[faces.ravel()] = np.repeat(grow[labels], 3)
    inflated = grow[labels] != 0
    return vertices + shift[:, None] * vertex_normals(vertices, faces), inflated


def consistent_winding(faces: np.ndarray) -> np.ndarray:
    """Faces (M, 3) with some flipped so that neighbours across manifold edges agree.

    Two faces sharing an edge agree when they traverse it in opposite directions.
    On the double cover (each face once as is and once flipped, linked where the
    choices agree) every orientable patch splits into two components, one per
    global orientation; each face keeps the choice of the lower-labelled one.
    """
    import scipy.sparse as sp  # heavy: scipy, imported where needed
    # heavy (scipy.sparse): imported where needed
    from scipy.sparse.csgraph import connected_components

    m = len(faces)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    owner = np.repeat(np.arange(m), 3)
    _, inverse, counts = np.unique(np.sort(directed, axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
    inverse = inverse.ravel()
    manifold = counts[inverse] == 2
    order = np.argsort(inverse[manifold], kind="stable")
    f, d = owner[manifold][order].reshape(-1, 2), directed[manifold][order].reshape(-1, 2, 2)
    agree = d[:, 0, 0] != d[:, 1, 0]  # opposite traversal: same orientation
    flip = (~agree).astype(np.int64)
    rows = np.concatenate([f[:, 0], f[:, 0] + m])
    cols = np.concatenate([f[:, 1] + m * flip, f[:, 1] + m * (1 - flip)])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * m, 2 * m))
    labels = connected_components(graph, directed=False)[1]
    flipped = labels[m:] < labels[:m]
    out = faces.copy()
    out[flipped] = out[flipped][:, ::-1]
    return out


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N, 3); zero where no face of positive area meets."""
    t = vertices[faces]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])  # length = 2 * area
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return vn / np.where(norm > 0, norm, 1.0)


def thicken_sheets(vertices: np.ndarray, faces: np.ndarray, sheet: np.ndarray,
                   thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """Replace the sheet faces (mask (M,)) by a closed thin solid of the given thickness.

    The sheet is offset by +-thickness/2 along its vertex normals (computed over the
    sheet faces, duplicates dropped and winding made consistent first), the lower copy reversed, and the
    two copies stitched along the sheet's boundary edges. The other faces are kept.
    Returns (V, F) without unreferenced vertices; the solid may self-intersect
    where the sheet is curved more tightly than the thickness (the mesher copes).
    """
    rest, sf = faces[~sheet], faces[sheet]
    # Duplicate faces (a two-sided sheet stored twice) would cancel the normals.
    sf = consistent_winding(sf[np.sort(np.unique(np.sort(sf, axis=1), axis=0, return_index=True)[1])])
    offset = 0.5 * thickness * vertex_normals(vertices, sf)
    n = len(vertices)
    top, bottom = vertices + offset, vertices - offset
    directed = sf[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, inverse, counts = np.unique(np.sort(directed, axis=1), axis=0, return_inverse=True,
                                   return_counts=True)
    a, b = directed[counts[inverse.ravel()] == 1].T
    stitch = np.concatenate([np.stack([b + n, a + n, a + 2 * n], axis=1),
                             np.stack([b + n, a + 2 * n, b + 2 * n], axis=1)])
    v = np.concatenate([vertices, top, bottom])
    f = np.concatenate([rest, sf + n, sf[:, ::-1] + 2 * n, stitch])
    return remove_unreferenced(v, f)


def cap_holes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Close every simple hole of a consistently oriented surface with a fan of triangles.

    A hole is a loop of boundary edges (edges used by one face) whose vertices each have
    one outgoing boundary edge; it is capped by triangles from each of its edges to a new
    vertex at the loop's centroid, oriented like the surface. Surfaces whose boundary is
    not made of such loops are returned unchanged. The caps may cut the surface where a
    hole is far from flat; the mesher checks. Returns (V (N', 3), F (M', 3), holes capped).
    """
    import scipy.sparse as sp  # heavy: scipy, imported where needed
    # heavy (scipy.sparse): imported where needed
    from scipy.sparse.csgraph import connected_components

    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    a, b = directed[counts[inverse.ravel()] == 1].T
    if len(a) == 0 or len(np.unique(a)) != len(a) or not np.array_equal(np.sort(a), np.sort(b)):
        return vertices, faces, 0
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(vertices),) * 2)
    labels = connected_components(graph, directed=False)[1][a]
    loops, loop_of_edge = np.unique(labels, return_inverse=True)
    centre = np.stack([np.bincount(loop_of_edge, weights=vertices[a, k]) for k in range(3)], 1)
    centre /= np.bincount(loop_of_edge)[:, None]
    cap = np.stack([b, a, len(vertices) + loop_of_edge], axis=1)
    return np.concatenate([vertices, centre]), np.concatenate([faces, cap]), int(len(loops))


def _edge_ids(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(edge id (M, 3) of each face's edges (f0 f1, f1 f2, f2 f0), unique edges (E, 2))."""
    a, b = faces, np.roll(faces, -1, axis=1)
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    return inverse.reshape(faces.shape), np.stack([unique // n_vertices, unique % n_vertices], 1)


def _bisection_edges(vertices, faces, eid, edges, max_length):
    """Per face its longest edge (M,) and the edges to bisect in this round (mask (E,)):
    every edge longer than ``max_length``, closed under "a face with a marked edge marks
    its longest" (Rivara), of which those that are the longest of all their faces."""
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    rank = np.empty(len(edges), dtype=np.int64)
    rank[np.lexsort((np.arange(len(edges)), length))] = np.arange(len(edges))  # ties by id
    local = np.argmax(rank[eid], axis=1)
    longest = eid[np.arange(len(faces)), local]
    mark = length > max_length
    while True:
        grown = mark.copy()
        grown[longest[mark[eid].any(axis=1)]] = True
        if np.array_equal(grown, mark):
            break
        mark = grown
    as_longest = np.bincount(longest, minlength=len(edges))
    return local, mark & (as_longest == np.bincount(eid.ravel(), minlength=len(edges)))


def split_long_edges(vertices: np.ndarray, faces: np.ndarray, max_length: float,
                     max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Longest-edge bisection (Rivara) of a triangle surface until no edge is longer than
    ``max_length`` (vertex units) or another round would pass ``max_faces`` faces.

    New vertices are edge midpoints, so the geometry, closedness and orientation are
    unchanged; each round splits the edges that are the longest of all their faces, so
    every face is split across at most one edge and the result stays conforming. A
    remesher whose size field lives on the input vertices, or which interpolates between
    them, needs a few per target edge (MMG on a coarse input bulges out of its faces).
    Returns (V (N', 3), F (M', 3)).
    """
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    while True:
        eid, edges = _edge_ids(f, len(v))
        local, split = _bisection_edges(v, f, eid, edges, max_length)
        at = np.flatnonzero(split[eid[np.arange(len(f)), local]])
        if len(at) == 0 or len(f) + len(at) > max_faces:
            return v, f
        new = np.full(len(edges), -1, dtype=np.int64)
        new[split] = len(v) + np.arange(split.sum())
        v = np.concatenate([v, v[edges[split]].mean(axis=1)])
        k = local[at]
        a, b, c = (f[at, (k + s) % 3] for s in range(3))
        m = new[eid[at, k]]
        f = np.concatenate([np.delete(f, at, axis=0), np.stack([a, m, c], 1), np.stack([m, b, c], 1)])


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
