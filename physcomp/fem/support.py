"""Support polygons on a floor: the convex hull of contact points in the plane, and where a
point (a centre of mass) lies with respect to it.

Used by the resting scene (:mod:`physcomp.fem.resting`: which way a body tips, whether its
contacts can carry it) and by the standability metric (:mod:`physcomp.metrics.stand`).
"""

from __future__ import annotations

import numpy as np

#: Relative size (of the contact patch) below which contacts count as collinear.
COLLINEAR_RTOL = 1e-9


def hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull of points (M, 2) [m], M >= 1: counter-clockwise hull vertices (K, 2) for
    K >= 3, the two end points of a segment (K = 2) when the points are collinear, or one
    point (K = 1) when they coincide."""
    from scipy.spatial import ConvexHull, QhullError  # heavy: scipy, imported where needed

    pts = np.unique(np.asarray(points, dtype=np.float64), axis=0)
    if len(pts) == 1:
        return pts
    centred = pts - pts.mean(axis=0)
    _, sing, vt = np.linalg.svd(centred, full_matrices=False)
    if len(pts) >= 3 and sing[1] > COLLINEAR_RTOL * sing[0]:
        try:
            return pts[ConvexHull(pts).vertices]  # scipy orders 2-D hulls counter-clockwise
        except QhullError:
            pass
    t = centred @ vt[0]
    return pts[[np.argmin(t), np.argmax(t)]]


def polygon_area(polygon: np.ndarray) -> float:
    """Area [m^2] of a polygon (K, 2) from :func:`hull_2d` (0 for a point or a segment)."""
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def closest_point(p: np.ndarray, polygon: np.ndarray) -> tuple[np.ndarray, float]:
    """(the point (2,) of the polygon's boundary (K, 2) from :func:`hull_2d` nearest to p (2,),
    the signed distance [m] of p to that boundary: positive inside, negative outside; a
    point or segment has no inside)."""
    p = np.asarray(p, dtype=np.float64)[:2]
    poly = np.asarray(polygon, dtype=np.float64)
    if len(poly) == 1:
        return poly[0].copy(), -float(np.linalg.norm(p - poly[0]))
    a, b = (poly[:1], poly[1:]) if len(poly) == 2 else (poly, np.roll(poly, -1, axis=0))
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", p - a, ab) / np.where(length2 > 0, length2, 1.0)
    near = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    dist = np.linalg.norm(p - near, axis=1)
    k = int(np.argmin(dist))
    inside = len(poly) >= 3 and bool(np.all(ab[:, 0] * (p - a)[:, 1] - ab[:, 1] * (p - a)[:, 0] > 0))
    return near[k], float(dist[k]) if inside else -float(dist[k])


def signed_margin(p: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance [m] of p (2,) to the boundary of polygon (K, 2), positive inside."""
    return closest_point(p, polygon)[1]
