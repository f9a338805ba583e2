"""Standability: does the simulated shape, as a rigid body on flat ground, stay upright?

SPEC section 4, metric 3.  The shape rests on the plane z = min z.  Its support
polygon is the convex hull, in xy, of the vertices within ``tol`` of min z; it
stands when the ground projection of its centre of mass lies inside that polygon.
The margin is the signed distance of the projection to the polygon boundary,
positive inside [m].  A single contact vertex (a point) or collinear contacts (a
segment) have no interior: the margin is minus the distance to the point or
segment, so such a shape never counts as standable.

A margin is a property of the mesh as much as of the shape: an equally good mesh of the
same surface moves it (docs/evaluate.md measures by how much).  :func:`stand_verdict`
therefore calls a shape ``marginal`` where its margin lies within a tolerance of zero,
so that the verdicts ``stands`` and ``topples`` are ones that mesh noise does not flip.
"""

from __future__ import annotations

import numpy as np

from physcomp.fem.scene import CONTACT_TOL
from physcomp.fem.support import hull_2d, signed_margin
from physcomp.mesh.tetmesh import signed_volumes

def support_polygon(x: np.ndarray, tol: float = CONTACT_TOL) -> np.ndarray:
    """Support polygon of a shape resting on z = min z.

    x: vertices (N, 3) [m]; tol: contact tolerance [m].  Returns the convex hull
    of the contact vertices' xy coordinates (:func:`physcomp.fem.support.hull_2d`):
    counter-clockwise hull vertices (K, 2) for K >= 3, a segment's end points (K = 2)
    or one point (K = 1).
    """
    x = np.asarray(x, dtype=np.float64)
    return hull_2d(x[x[:, 2] <= x[:, 2].min() + tol, :2])


def stand_margin(com_xy: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance [m] of com_xy (2,) to the boundary of polygon (K, 2), + inside.

    polygon is the output of :func:`support_polygon` (counter-clockwise for K >= 3).
    For a point or segment (K <= 2) the result is minus the distance to it.
    """
    return signed_margin(com_xy, polygon)


def tet_masses(rest_vertices: np.ndarray, tets: np.ndarray, rho: float) -> np.ndarray:
    """Per-tet masses (Z,) [kg] = rho * rest volume; mass is conserved by deformation."""
    return rho * np.abs(signed_volumes(rest_vertices, tets))


def center_of_mass(x: np.ndarray, tets: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Centre of mass (3,) [m] of a deformed tet mesh.

    x: current vertices (N, 3) [m]; tets: (Z, 4); masses: per-tet masses (Z,) [kg],
    taken from the REST volumes times rho (:func:`tet_masses`), since mass is
    conserved.  Each tet's mass sits at its current centroid (exact for a tet of
    uniform density deformed affinely): sum_e m_e c_e / sum_e m_e.
    """
    x = np.asarray(x, dtype=np.float64)
    masses = np.asarray(masses, dtype=np.float64)
    centroids = x[tets].mean(axis=1)
    return masses @ centroids / masses.sum()


def standability(x: np.ndarray, tets: np.ndarray, masses: np.ndarray,
                 tol: float = CONTACT_TOL) -> dict:
    """The standability metric of a static shape.

    Returns ``standable`` (bool), ``stand_margin_m`` (float, m), ``com`` (3,) [m]
    and ``support_polygon`` (K, 2) [m]; arguments as in :func:`center_of_mass`
    and :func:`support_polygon`.
    """
    com = center_of_mass(x, tets, masses)
    polygon = support_polygon(x, tol)
    margin = stand_margin(com[:2], polygon)
    return {"standable": bool(margin > 0), "stand_margin_m": margin, "com": com,
            "support_polygon": polygon}


#: The verdicts of :func:`stand_verdict`, from best to worst.
STAND_VERDICTS = ("stands", "marginal", "topples")


def stand_verdict(margin: float, tolerance: float) -> str:
    """``stands`` where the margin [m] is positive and at least ``tolerance`` [m],
    ``topples`` where it is at most -``tolerance`` (or not positive, with a zero
    tolerance), else ``marginal``: a remeshing can flip its sign."""
    if margin > 0 and margin >= tolerance:
        return "stands"
    if margin <= -tolerance:
        return "topples"
    return "marginal"
