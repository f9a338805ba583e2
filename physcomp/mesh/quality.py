"""Element quality of tet meshes and boundary fidelity of triangle surfaces.

Quality of a tet mesh for FEM: dihedral angles (a tet with a dihedral angle near
0 or 180 degrees makes the stiffness matrix ill-conditioned) and the aspect
ratio (circumradius over three times the inradius: 1 for a regular tet).
Boundary fidelity: a sampled symmetric Hausdorff distance between two triangle
surfaces.  Connectivity is :mod:`physcomp.mesh.components`.
"""

from __future__ import annotations

import numpy as np

from physcomp.mesh.tetmesh import _TET_FACES, signed_volumes

# The 4 faces of a tet pairwise share the 6 edges; the dihedral angle at an edge is
# pi minus the angle between the outward normals of its two faces.
_FACE_PAIRS = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def _outward_face_normals(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Unit normals (Z, 4, 3) of the four faces of each tet, outward for positive tets."""
    tri = vertices[tets[:, _TET_FACES]]  # (Z, 4, 3 corners, 3)
    n = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def dihedral_angles(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """The six interior dihedral angles (Z, 6) of each tet, in radians.

    vertices (N, 3), tets (Z, 4) positively oriented. A degenerate (flat) tet
    has angles of 0 or pi.
    """
    n = _outward_face_normals(vertices, tets)
    cos = np.einsum("zpk,zpk->zp", n[:, _FACE_PAIRS[:, 0]], n[:, _FACE_PAIRS[:, 1]])
    return np.pi - np.arccos(np.clip(cos, -1.0, 1.0))


def min_dihedral_deg(vertices: np.ndarray, tets: np.ndarray) -> float:
    """Smallest dihedral angle over the mesh, in degrees (nan for no tets)."""
    if len(tets) == 0:
        return float("nan")
    return float(np.degrees(dihedral_angles(vertices, tets).min()))


def aspect_ratios(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Aspect ratio (Z,) of each tet: circumradius / (3 * inradius), 1 for a regular tet.

    Grows without bound as a tet flattens (inf for zero volume).
    """
    p = vertices[tets]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    vol = np.abs(signed_volumes(vertices, tets))
    num = (np.sum(a * a, 1)[:, None] * np.cross(b, c) + np.sum(b * b, 1)[:, None] * np.cross(c, a)
           + np.sum(c * c, 1)[:, None] * np.cross(a, b))
    tri = p[:, _TET_FACES]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0]),
                                axis=-1).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        circumradius = np.linalg.norm(num, axis=1) / (12.0 * vol)
        inradius = 3.0 * vol / area
        return np.where(vol > 0, circumradius / (3.0 * inradius), np.inf)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed by area on a triangle surface, plus its vertices.

    Returns points (n + K, 3), deterministic for a given ``seed``; the K used
    vertices are included so that corners and tips count.
    """
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(faces), size=n, p=area / area.sum()) if area.sum() > 0 else \
        np.zeros(0, dtype=np.int64)
    r = rng.random((len(pick), 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    t = tri[pick]
    pts = t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])
    return np.concatenate([pts, vertices[np.unique(faces)]])


def distances_to_surface(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                          samples: np.ndarray, chunk: int = 20_000) -> np.ndarray:
    """Exact distance (P,) from points (P, 3) to a triangle surface.

    The distance to the nearest of the surface's sample points bounds the true one
    from above, so only faces whose centroid lies within that bound plus the face's
    circumradius (about its centroid) can be nearest; the exact point-triangle
    distance is taken over those.
    """
    # heavy (scipy, trimesh): loaded when used
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    tri = vertices[faces]
    centroid = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centroid[:, None], axis=2).max(axis=1)
    bound = cKDTree(samples).query(points, workers=-1)[0]
    faces_tree = cKDTree(centroid)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p, b = points[s:s + chunk], bound[s:s + chunk]
        cand = faces_tree.query_ball_point(p, b + radius.max(), workers=-1)
        owner = np.repeat(np.arange(len(p)), [len(c) for c in cand])
        face = np.concatenate(cand).astype(np.int64)
        keep = np.linalg.norm(centroid[face] - p[owner], axis=1) <= b[owner] + radius[face]
        owner, face = owner[keep], face[keep]
        d = np.linalg.norm(closest_point(tri[face], p[owner]) - p[owner], axis=1)
        best = np.full(len(p), np.inf)
        np.minimum.at(best, owner, d)
        out[s:s + chunk] = best
    return out


def directed_hausdorff(va: np.ndarray, fa: np.ndarray, vb: np.ndarray, fb: np.ndarray,
                       n_samples: int = 100_000, seed: int = 0) -> float:
    """How far surface A strays from surface B: max over A of the distance to B.

    The maximum, over ``n_samples`` area-uniform points (plus the vertices) of A, of the
    exact distance to B. It can miss a sharp peak between the points by at most the
    sample spacing (about sqrt(area / n_samples)).
    """
    pa = sample_surface(va, fa, n_samples, seed)
    pb = sample_surface(vb, fb, n_samples, seed + 1)
    return float(distances_to_surface(pa, vb, fb, pb).max())


def hausdorff_distance(va: np.ndarray, fa: np.ndarray, vb: np.ndarray, fb: np.ndarray,
                       n_samples: int = 100_000, seed: int = 0) -> float:
    """Symmetric Hausdorff distance between two triangle surfaces (same units as the input);
    see :func:`directed_hausdorff` for the sampling."""
    return max(directed_hausdorff(va, fa, vb, fb, n_samples, seed),
               directed_hausdorff(vb, fb, va, fa, n_samples, seed))
