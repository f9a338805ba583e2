"""Random cases shared by the FEM tests: deformation gradients, SPD matrices, elements."""

from __future__ import annotations

import numpy as np

from physcomp.fem.elements import deformation_gradient, rest_data
from physcomp.fem.material import Material, lame

MU, LAM = lame(Material(E=1.0e5, nu=0.45))
RNG = np.random.default_rng(7)


def random_F(n, inverted=False):
    F = np.eye(3) + 0.4 * RNG.standard_normal((n, 3, 3))
    if inverted:
        F[:, :, 0] *= -1.0
    return F


def random_spd(n, spread=0.3):
    A = RNG.standard_normal((n, 3, 3)) * spread
    S = np.eye(3) + 0.5 * (A + np.swapaxes(A, 1, 2))
    w, Q = np.linalg.eigh(S)
    return np.einsum("zij,zj,zkj->zik", Q, np.maximum(w, 0.3), Q)


def random_elements(n):
    """Rest matrices of random well-shaped tets and random current positions."""
    X = RNG.standard_normal((n, 4, 3)) * 0.1
    D = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    flip = np.linalg.det(D) < 0
    X[flip, 1], X[flip, 2] = X[flip, 2].copy(), X[flip, 1].copy()
    x = X + 0.03 * RNG.standard_normal(X.shape)
    return X, x


def element_state(X, x, Fp=None):
    """Rest data of the tets X (Z, 4, 3) (under Fp (Z, 3, 3)) and F at positions x (Z, 4, 3)."""
    R = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    rest = rest_data(R if Fp is None else Fp @ R)
    return rest, deformation_gradient(x, rest.G)
