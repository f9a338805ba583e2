"""Support polygons on a floor: the convex hull of contact points in the plane, and where a
point (a centre of mass) lies with respect to it.

Used by the resting scene (:mod:`physcomp.fem.resting`: which way a body tips, whether its
contacts can carry it) and by the standability metric (:mod:`physcomp.metrics.stand`).
"""

from __future__ import annotations

import numpy as np

#: Relative size (of the contact patch) below which contacts count as collinear.
COLLINEAR_RTOL = 1e-9

#: A hull's turn (the cross product of its two edges) below this fraction of the points'
#: extent squared counts as straight: the vertex lies on the edge within rounding (the hull
#: then has the vertices Qhull gives it, checked on random, grid and circle point sets).
STRAIGHT_RTOL = 1e-15


def hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull of points (M, 2) [m], M >= 1: counter-clockwise hull vertices (K, 2) for
    K >= 3, the two end points of a segment (K = 2) when the points are collinear, or one
    point (K = 1) when they coincide."""
    pts = np.unique(np.asarray(points, dtype=np.float64), axis=0)  # sorted by x, then y
    if len(pts) == 1:
        return pts
    centred = pts - pts.mean(axis=0)
    _, sing, vt = np.linalg.svd(centred, full_matrices=False)
    if len(pts) >= 3 and sing[1] > COLLINEAR_RTOL * sing[0]:
        hull = _monotone_chain(pts)
        if len(hull) >= 3:
            return pts[hull]
    t = centred @ vt[0]
    return pts[[np.argmin(t), np.argmax(t)]]


def _monotone_chain(pts: np.ndarray) -> list[int]:
    """Indices of the strictly convex hull's vertices, counter-clockwise from the first, of
    distinct points (M, 2) sorted by x then y (Andrew's monotone chain: the lower hull left to
    right, then the upper hull back; a turn within :data:`STRAIGHT_RTOL` of the extent
    squared counts as straight).  Written here, not taken from scipy.spatial: its import
    pulls in scipy.linalg and scipy.special (0.3 s on a 2-core VM), which a command that
    only needs the hull of its floor vertices would pay at every start."""
    xy = pts.tolist()
    tol = STRAIGHT_RTOL * float(np.ptp(pts, axis=0).max()) ** 2

    def chain(order):
        out: list[int] = []
        for i in order:
            while len(out) >= 2:
                (ax, ay), (bx, by), (px, py) = xy[out[-2]], xy[out[-1]], xy[i]
                if (bx - ax) * (py - ay) - (by - ay) * (px - ax) > tol:
                    break
                out.pop()       # not a left turn: b lies inside, or on the edge a-p
            out.append(i)
        return out

    forward = range(len(xy))
    return chain(forward)[:-1] + chain(reversed(forward))[:-1]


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
