"""Surface repair before tetrahedralization: welding, components, normalization, sheets, base.

Surfaces are vertices V (N, 3) float64 and triangles F (M, 3) int64. Real
reconstruction outputs are open, non-manifold, multi-piece and split at UV seams;
these functions make them ready for the mesher and the SPEC section 2 conventions:

- :func:`weld` merges vertices with identical positions (seam splits);
- :func:`count_components` counts pieces (faces sharing a vertex after welding);
- :func:`largest_component` keeps the piece of largest area;
- :func:`up_rotation` and :func:`normalize` put the shape z-up, longest side
  ``size_m``, x/y centred at 0, min z at 0;
- :func:`sheet_faces` and :func:`thicken_sheets` give zero-thickness sheets
  (leaves, petals) a minimum thickness so that they become thin solids;
- :func:`flatten_base` clips the bottom of the shape to a flat base.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from physcomp.quality import cell_components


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


#: Proper rotations (det +1) taking the named axis of a file to +z.
UP_ROTATIONS = {
    "z": np.eye(3),
    "-z": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "x": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    "-x": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
}


def up_rotation(up: str) -> np.ndarray:
    """The rotation (3, 3) that maps the axis ``up`` (z, -z, y, -y, x, -x) to +z."""
    try:
        return UP_ROTATIONS[up]
    except KeyError:
        raise ValueError(f"unknown up axis {up!r} (choose from {', '.join(UP_ROTATIONS)})") from None


def normalize(vertices: np.ndarray, size_m: float = 1.0) -> np.ndarray:
    """SPEC section 2: uniform scale to longest bbox side ``size_m`` [m], x/y centred, min z 0.

    vertices (N, 3) in any unit; returns (N, 3) in metres. The longest side and
    min z are exact to rounding (about 1e-16 relative).
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    if not extent > 0:
        raise ValueError("the shape has zero extent")
    origin = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return (vertices - origin) * (size_m / extent)


def flatten_base(vertices: np.ndarray, depth: float) -> np.ndarray:
    """Clip the bottom ``depth`` (vertex units) of a surface to a flat base at the old min z.

    Vertices below min z + depth are projected up onto that plane and the shape is
    moved down by ``depth``, so min z is unchanged and the shape is ``depth`` lower.
    The surface stays closed where it was; the faces below the plane become the flat
    base (possibly degenerate, which the mesher tolerates).
    """
    z0 = vertices[:, 2].min()
    if not 0 < depth < vertices[:, 2].max() - z0:
        raise ValueError(f"base depth {depth} must be positive and below the shape height")
    out = vertices.copy()
    out[:, 2] = np.maximum(out[:, 2], z0 + depth) - depth
    return out


def winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                    chunk_bytes: float = 1e8) -> np.ndarray:
    """Generalized winding number (P,) of a triangle surface at points (P, 3).

    Sum of the signed solid angles of the triangles over 4 pi (Van Oosterom and
    Strackee): 1 inside and 0 outside a closed outward surface, about +-1/2 on
    either side of an open sheet. Computed in chunks of points of about
    ``chunk_bytes`` of temporaries.
    """
    tri = vertices[faces]  # (M, 3, 3)
    step = max(1, int(chunk_bytes // (len(faces) * 3 * 3 * 8 * 4)))
    out = np.empty(len(points))
    for s in range(0, len(points), step):
        d = tri[None] - points[s:s + step, None, None, :]  # (p, M, 3 corners, 3)
        length = np.linalg.norm(d, axis=-1)
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, lc = length[..., 0], length[..., 1], length[..., 2]
        num = np.einsum("pmk,pmk->pm", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pmk,pmk->pm", a, b) * lc
               + np.einsum("pmk,pmk->pm", a, c) * lb + np.einsum("pmk,pmk->pm", b, c) * la)
        out[s:s + step] = 2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi)
    return out


def sheet_faces(vertices: np.ndarray, faces: np.ndarray, *, probe: float,
                threshold: float = 0.75, max_samples: int = 512, seed: int = 0) -> np.ndarray:
    """Mask (M,) of faces that belong to zero-thickness sheets enclosing no volume.

    A face of a closed surface has winding number about 1 on one side and 0 on the
    other; a face of an open sheet about 1/2 on both (the mesher, which keeps
    space of winding number above 1/2, would drop it). Up to ``max_samples`` faces
    (a seeded random subset) are probed at distance ``probe`` (vertex units) on both
    sides along their normal: a sample is a sheet where both |w| are below
    ``threshold``. Every face takes the verdict of the nearest sampled face
    centroid. A closed surface (every edge used by two faces) has no sheets.
    """
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    area = face_areas(vertices, faces)
    if np.all(counts != 1):
        return np.zeros(len(faces), dtype=bool)
    good = np.flatnonzero(area > 0)
    rng = np.random.default_rng(seed)
    sample = good if len(good) <= max_samples else rng.choice(good, max_samples, replace=False)
    t = vertices[faces[sample]]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    centroid = t.mean(axis=1)
    w = winding_numbers(np.concatenate([centroid + probe * normal, centroid - probe * normal]),
                        vertices, faces)
    is_sheet = np.maximum(np.abs(w[:len(sample)]), np.abs(w[len(sample):])) < threshold
    nearest = cKDTree(centroid).query(vertices[faces].mean(axis=1))[1]
    return is_sheet[nearest]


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
    sheet faces, winding made consistent first), the lower copy reversed, and the
    two copies stitched along the sheet's boundary edges. The other faces are kept.
    Returns (V, F) without unreferenced vertices; the solid may self-intersect
    where the sheet is curved more tightly than the thickness (the mesher copes).
    """
    import trimesh

    rest = faces[~sheet]
    sheet_mesh = trimesh.Trimesh(vertices, faces[sheet], process=False)
    trimesh.repair.fix_winding(sheet_mesh)
    sf = np.asarray(sheet_mesh.faces, dtype=np.int64)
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
