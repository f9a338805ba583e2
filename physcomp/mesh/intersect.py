"""Self-intersections of a triangle surface: which faces cross another face.

gmsh refuses a boundary that intersects itself, and says so only after seconds of work
and without saying where. :func:`self_intersecting_faces` finds the crossing faces
beforehand (vectorized, deterministic): the direct route skips an input that crosses
itself, and the remeshing refines its sizes where its result does (physcomp.mesh.remesh).

Candidate pairs are faces whose bounding boxes overlap (a uniform grid of about twice
the median box size buckets them); a pair crosses when an edge of one face passes
strictly through the other (orientation tests). Edges that end at a vertex the two
faces share are not tested (they touch there by construction), and faces sharing an
edge are not tested at all. Touching or coplanar overlaps are not counted: this is a
guide for where to refine, gmsh stays the judge.
"""

from __future__ import annotations

import numpy as np


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Six times the signed volume (P,) of the tets (a, b, c, d), rows (P, 3) each."""
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))


def segments_cross_triangles(p, q, a, b, c) -> np.ndarray:
    """Mask (P,): segment pq passes strictly through triangle abc (all rows (P, 3))."""
    straddle = _orient(a, b, c, p) * _orient(a, b, c, q) < 0
    t1, t2, t3 = _orient(p, q, a, b), _orient(p, q, b, c), _orient(p, q, c, a)
    inside = ((t1 > 0) & (t2 > 0) & (t3 > 0)) | ((t1 < 0) & (t2 < 0) & (t3 < 0))
    return straddle & inside


def _bucketed(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(grid cell key, box index) for every grid cell each box (lo, hi (M, 3)) overlaps,
    sorted by key; cells about twice the median box size."""
    h = max(2.0 * float(np.median((hi - lo).max(axis=1))), 1e-300)
    first = np.floor(lo / h).astype(np.int64)
    n = np.floor(hi / h).astype(np.int64) - first + 1
    count = n.prod(axis=1)
    owner = np.repeat(np.arange(len(lo)), count)
    k = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    nn = n[owner]
    ijk = first[owner] + np.stack([k // (nn[:, 1] * nn[:, 2]), (k // nn[:, 2]) % nn[:, 1],
                                   k % nn[:, 2]], axis=1)
    ijk -= ijk.min(axis=0)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    order = np.argsort(key, kind="stable")
    return key[order], owner[order]


def box_pairs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Pairs (P, 2) with i < j of axis-aligned boxes (lo, hi (M, 3)) that overlap, sorted."""
    key, owner = _bucketed(lo, hi)
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    size = np.diff(np.r_[start, len(key)])
    position = np.arange(len(key))
    later = np.repeat(start + size, size) - position - 1  # members after each in its cell
    first = np.repeat(position, later)
    second = first + 1 + np.arange(len(first)) - np.repeat(np.cumsum(later) - later, later)
    i, j = owner[first], owner[second]
    i, j = np.minimum(i, j), np.maximum(i, j)
    keep = (i != j) & np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    m = len(lo)
    unique = np.unique(i[keep] * m + j[keep])
    return np.stack([unique // m, unique % m], axis=1)


def _pairs_cross(t: np.ndarray, faces: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Mask (P,): face i crosses face j (corners t (M, 3, 3)), pairs sharing an edge excluded."""
    same = faces[i][:, :, None] == faces[j][:, None, :]  # (P, 3 corners of i, 3 of j)
    hit = np.zeros(len(i), dtype=bool)
    for x, y, shared in ((i, j, same.any(axis=2)), (j, i, same.any(axis=1))):
        for e in range(3):
            free = ~(shared[:, e] | shared[:, (e + 1) % 3])
            hit |= free & segments_cross_triangles(t[x, e], t[x, (e + 1) % 3],
                                                   t[y, 0], t[y, 1], t[y, 2])
    return hit & (same.any(axis=2).sum(axis=1) < 2)


def self_intersecting_faces(vertices: np.ndarray, faces: np.ndarray,
                            chunk: int = 500_000) -> np.ndarray:
    """Mask (M,) of the faces (M, 3) that cross another face of the surface (V (N, 3)).

    ``chunk`` bounds the candidate pairs tested at once (memory).
    """
    faces = np.asarray(faces, dtype=np.int64)
    t = np.asarray(vertices, dtype=np.float64)[faces]
    pairs = box_pairs(t.min(axis=1), t.max(axis=1))
    mask = np.zeros(len(faces), dtype=bool)
    for s in range(0, len(pairs), chunk):
        i, j = pairs[s:s + chunk, 0], pairs[s:s + chunk, 1]
        hit = _pairs_cross(t, faces, i, j)
        mask[i[hit]] = mask[j[hit]] = True
    return mask
