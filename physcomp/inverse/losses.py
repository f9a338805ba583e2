"""Losses of the static shape x (N, 3) [m]: matching a target and standing (SPEC section 3).

Each loss returns (value [m^2], dL/dx (N, 3), dL/dm or None) where m are the element masses
(Z,) [kg]: the standing loss depends on them through the centre of mass (the standability
metric's, :func:`physcomp.metrics.stand.center_of_mass`), and they depend on the rest
shape, so the adjoint needs that partial derivative too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.metrics.stand import center_of_mass, stand_margin, support_polygon


def match_loss(x: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, None]:
    """L = 1/2 ||x - X_target||^2 over all vertices."""
    d = x - target
    return 0.5 * float(np.sum(d * d)), d, None


@dataclass(frozen=True, eq=False)
class StandTarget:
    """The support polygon (K, 2) [m] the centre of mass must stay inside, by at least
    ``safe_margin`` [m]."""

    polygon: np.ndarray
    safe_margin: float


def stand_target(x: np.ndarray, contact_tol: float, safe_margin: float) -> StandTarget:
    """The support polygon of the static shape x (N, 3) (contacts within ``contact_tol`` [m] of
    its lowest point) and the safe margin [m]."""
    return StandTarget(polygon=support_polygon(x, contact_tol), safe_margin=float(safe_margin))


def margin_gradient(p: np.ndarray, polygon: np.ndarray) -> tuple[float, np.ndarray]:
    """The signed margin (:func:`~physcomp.metrics.stand.stand_margin`) of p (2,) in the
    polygon (K, 2) and its gradient (2,): the inward normal of the nearest edge inside, the
    unit vector from p towards the nearest boundary point outside."""
    m = stand_margin(p, polygon)
    poly = np.asarray(polygon, dtype=np.float64)
    if len(poly) >= 3 and m > 0:
        a, b = poly, np.roll(poly, -1, axis=0)
        e = b - a
        n = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]
        return m, n[np.argmin(np.einsum("ij,ij->i", p - a, n))]
    q = _nearest_boundary_point(p, poly)
    d = q - p
    norm = float(np.linalg.norm(d))
    return m, (d / norm if norm > 0 else np.zeros(2))


def _nearest_boundary_point(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    if len(poly) == 1:
        return poly[0]
    a, b = (poly[:1], poly[1:]) if len(poly) == 2 else (poly, np.roll(poly, -1, axis=0))
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / length2, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return closest[np.argmin(np.linalg.norm(closest - p, axis=1))]


def stand_loss(x: np.ndarray, tets: np.ndarray, masses: np.ndarray,
               target: StandTarget) -> tuple[float, np.ndarray, np.ndarray]:
    """L = 1/2 max(0, safe - margin(P_xy CoM(x)))^2, zero once the centre of mass is safely
    inside (an exterior penalty of the constraint margin >= safe: no term is switched on or
    off, so the objective stays one continuously differentiable function), with its partial
    derivatives in x (N, 3) and in the element masses (Z,) [kg] of tets (Z, 4)."""
    M = masses.sum()
    com = center_of_mass(x, tets, masses)
    m, dm_dp = margin_gradient(com[:2], target.polygon)
    short = max(target.safe_margin - m, 0.0)
    e = np.zeros(3)
    e[:2] = -short * dm_dp                                # dL/dCoM
    share = np.bincount(tets.ravel(), weights=np.repeat(masses / 4.0, 4), minlength=len(x))
    dx = share[:, None] / M * e
    dmass = (x[tets].mean(axis=1) - com) @ e / M
    return 0.5 * short * short, dx, dmass
