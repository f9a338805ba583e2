"""How far a shape moved, as a user sees it: the symmetric Hausdorff distance between two
boundary surfaces of one connectivity (SPEC section 4, ``change_max_m``), and the volume
removed.

The distance from a surface A to a surface B is taken at A's boundary vertices, each to its
exact closest point on B's triangles (the ``CANDIDATES`` triangles of nearest centroid are
searched); the symmetric distance is the larger of both directions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from physcomp.mesh.tetmesh import signed_volumes

#: Triangles (by nearest centroid) searched for each point's closest point.
CANDIDATES = 16


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                         c: np.ndarray) -> np.ndarray:
    """The closest points (..., 3) to p on the triangles (a, b, c), all (..., 3) [m]
    (Ericson, Real-Time Collision Detection, 5.1.5: vertex, edge and face regions)."""
    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = (_dot(ab, ap), _dot(ac, ap), _dot(ab, bp), _dot(ac, bp),
                              _dot(ab, cp), _dot(ac, cp))
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2

    def ratio(n, d):
        return (n / np.where(d == 0, 1.0, d))[..., None]

    denom = va + vb + vc
    face = a + ab * ratio(vb, denom) + ac * ratio(vc, denom)
    choices = [
        (d1 <= 0) & (d2 <= 0), (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0), (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)]
    points = [a, b, a + ab * ratio(d1, d1 - d3), c, a + ac * ratio(d2, d2 - d6),
              b + (c - b) * ratio(d4 - d3, (d4 - d3) + (d5 - d6))]
    out = face
    for cond, q in zip(reversed(choices), reversed(points)):   # the first region wins
        out = np.where(cond[..., None], q, out)
    return out


def surface_distance(points: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distances (P,) [m] of points (P, 3) to the triangle surface (V (M, 3), F (K, 3))."""
    tri = V[F]
    k = min(CANDIDATES, len(F))
    _, idx = cKDTree(tri.mean(axis=1)).query(points, k=k)
    idx = idx.reshape(len(points), k)
    near = closest_on_triangles(points[:, None], tri[idx, 0], tri[idx, 1], tri[idx, 2])
    return np.linalg.norm(near - points[:, None], axis=2).min(axis=1)


def hausdorff(xa: np.ndarray, xb: np.ndarray, faces: np.ndarray) -> float:
    """Symmetric Hausdorff distance [m] between the boundary surfaces (faces (K, 3)) of two
    vertex sets (N, 3) of one connectivity, at the boundary vertices."""
    used = np.unique(faces)
    return float(max(surface_distance(xa[used], xb, faces).max(),
                     surface_distance(xb[used], xa, faces).max()))


def removed_volume_fraction(target: np.ndarray, shape: np.ndarray, tets: np.ndarray) -> float:
    """Volume of ``target`` (N, 3) that ``shape`` (N, 3) does not have, as a fraction of the
    target's (tets (Z, 4)) [-]; negative where it has more."""
    volume = np.abs(signed_volumes(target, tets)).sum()
    return float(1.0 - np.abs(signed_volumes(shape, tets)).sum() / volume)
