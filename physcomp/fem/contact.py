"""Penalty ground contact for scenes that rest on the ground instead of being fixed to it.

The ground is the plane z = z0.  Each vertex below it is pushed up by a normal penalty
spring (energy k_n/2 (z0 - z)^2 while z < z0, paper appendix E), and the vertices that touch
the ground in the rest shape stick to their spot (static friction, no sliding: tangential
springs k_t/2 |xy - xy_0|^2), which also removes the free horizontal translation and spin that
a frictionless floor would leave.  k_n and k_t are in N/m per vertex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class GroundContact:
    """Ground plane z0 [m], normal and stick stiffness [N/m], sticking vertices and anchors."""

    z0: float
    k_normal: float
    k_stick: float
    stick: np.ndarray
    """Vertex indices (K,) that stick to the ground."""
    anchor_xy: np.ndarray
    """Their ground positions (K, 2) [m]."""

    def energy(self, x: np.ndarray, u: np.ndarray | None = None) -> float:
        """Penalty energy [J] of positions x (N, 3), or of x + u (see :meth:`gaps`)."""
        pen, d = self.gaps(x, u)
        return 0.5 * self.k_normal * float(pen @ pen) + 0.5 * self.k_stick * float(np.sum(d * d))

    def gradient(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """dE/dx (N, 3) [N] at positions x (N, 3), or at x + u (see :meth:`gaps`)."""
        pen, d = self.gaps(x, u)
        g = np.zeros_like(x)
        g[:, 2] = self.k_normal * pen
        g[self.stick, :2] += self.k_stick * d
        return g

    def gaps(self, x: np.ndarray, u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(penetration min(z - z0, 0) (N,), slip xy - anchor (K, 2)) [m] at positions x
        (N, 3); with u (N, 3), at x + u formed as (x - ground) + u, which keeps the digits of
        a displacement many orders below the coordinates (a stiff millimetre shape's 1e-12 m,
        whose stick forces would otherwise be rounding noise larger than its weight)."""
        z, xy = x[:, 2] - self.z0, x[self.stick, :2] - self.anchor_xy
        if u is not None:
            z, xy = z + u[:, 2], xy + u[self.stick, :2]
        return np.minimum(z, 0.0), xy

    def hessian_diagonal(self, x: np.ndarray) -> np.ndarray:
        """The (diagonal) Hessian (N, 3) [N/m]."""
        h = np.zeros_like(x)
        # Touching counts as contact (one-sided second derivative): keeps a body resting on
        # the ground from having a singular Newton matrix before it sinks in.
        h[:, 2] = np.where(x[:, 2] <= self.z0, self.k_normal, 0.0)
        h[self.stick, :2] += self.k_stick
        return h


def ground_contact(vertices: np.ndarray, tets: np.ndarray, E: float, *, tol: float,
                   stiffness: float) -> GroundContact:
    """Contact with the plane under the rest shape (N, 3): z0 = min z; the vertices within
    ``tol`` [m] of it stick.  Stiffness ``stiffness`` * E * h (h the mean edge length [m]) per
    vertex, so a vertex carrying the weight of its elements sinks a small fraction of h.
    """
    edges = vertices[tets[:, [1, 2, 3, 2, 3, 3]]] - vertices[tets[:, [0, 0, 0, 1, 1, 2]]]
    h = float(np.linalg.norm(edges, axis=2).mean())
    z0 = float(vertices[:, 2].min())
    stick = np.flatnonzero(vertices[:, 2] <= z0 + tol)
    k = stiffness * E * h
    return GroundContact(z0=z0, k_normal=k, k_stick=k, stick=stick, anchor_xy=vertices[stick, :2].copy())
