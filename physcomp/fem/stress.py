"""Per-tet stresses at a deformed state: Cauchy stress and its von Mises equivalent."""

from __future__ import annotations

import numpy as np

from physcomp.fem import neohookean as nh
from physcomp.fem.elements import deformation_gradient, rest_matrices, shape_gradients
from physcomp.fem.material import Material, lame
from physcomp.mesh.tetmesh import TetMesh


def cauchy_stress(F: np.ndarray, mu: float, lam: float) -> np.ndarray:
    """sigma = P F^T / det F (Z, 3, 3) [Pa] of the elastic deformation gradients F (Z, 3, 3)."""
    P = nh.first_piola(F, mu, lam)
    return P @ np.swapaxes(F, 1, 2) / nh.det3(F)[:, None, None]


def von_mises_of(sigma: np.ndarray) -> np.ndarray:
    """von Mises stress sqrt(3/2 s:s) (Z,) [Pa] of Cauchy stresses (Z, 3, 3), s the deviator."""
    s = sigma - np.trace(sigma, axis1=1, axis2=2)[:, None, None] / 3.0 * np.eye(3)
    return np.sqrt(1.5 * np.einsum("zij,zij->z", s, s))


def von_mises(mesh: TetMesh, x: np.ndarray, material: Material, Fp: np.ndarray | None = None) -> np.ndarray:
    """von Mises stress per tet (Z,) [Pa] of positions x (N, 3), rest = mesh (under Fp)."""
    G = shape_gradients(np.linalg.inv(rest_matrices(mesh.vertices, mesh.tets, Fp)))
    F = deformation_gradient(np.asarray(x, dtype=np.float64)[mesh.tets], G)
    return von_mises_of(cauchy_stress(F, *lame(material)))
