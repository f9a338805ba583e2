"""Losses of the static shape x (N, 3) [m]: matching a target and standing (SPEC section 3).

Each loss returns (value [m^2], dL/dx (N, 3), dL/dm or None) where m are the element masses
(Z,) [kg]: the standing loss depends on them through the centre of mass (the standability
metric's, :func:`physcomp.metrics.standability.center_of_mass`), and they depend on the rest
shape, so the adjoint needs that partial derivative too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.metrics.standability import center_of_mass, stand_margin, support_polygon


def match_loss(x: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, None]:
    """L = 1/2 ||x - X_target||^2 over all vertices."""
    d = x - target
    return 0.5 * float(np.sum(d * d)), d, None


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a counter-clockwise polygon (K, 2); the mean for K <= 2."""
    if len(poly) < 3:
        return poly.mean(axis=0)
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    area = cross.sum() / 2.0
    if abs(area) < 1e-300:
        return poly.mean(axis=0)
    return ((a + b) * cross[:, None]).sum(axis=0) / (6.0 * area)


@dataclass(frozen=True)
class StandTarget:
    """Where the centre of mass should be: c (2,) [m] and the margin that counts as safe [m]."""

    c: np.ndarray
    safe_margin: float


def stand_target(x: np.ndarray, contact_tol: float, safety: float) -> StandTarget:
    """Target point: the support polygon's centroid; safe once the margin reaches ``safety``
    times the centroid's own margin (0 < safety <= 1)."""
    poly = support_polygon(x, contact_tol)
    c = polygon_centroid(poly)
    return StandTarget(c=c, safe_margin=safety * max(stand_margin(c, poly), 0.0))


def stand_loss(x: np.ndarray, tets: np.ndarray, masses: np.ndarray,
               target: StandTarget) -> tuple[float, np.ndarray, np.ndarray]:
    """L = 1/2 |P_xy (CoM(x) - c)|^2, with its partial derivatives in x (N, 3) and in the
    element masses (Z,) [kg] of tets (Z, 4) (each at its element's centroid)."""
    M = masses.sum()
    com = center_of_mass(x, tets, masses)
    e = np.zeros(3)
    e[:2] = com[:2] - target.c
    share = np.bincount(tets.ravel(), weights=np.repeat(masses / 4.0, 4), minlength=len(x))
    dx = share[:, None] / M * e
    dm = (x[tets].mean(axis=1) - com) @ e / M
    return 0.5 * float(e @ e), dx, dm
