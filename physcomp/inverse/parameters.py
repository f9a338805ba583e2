"""The symmetric plastic field Fp: 6 parameters per tet, eigenvalue floor, smoothness.

Parameters p (Z, 6) hold (xx, yy, zz, xy, yz, xz) of each symmetric Fp (Z, 3, 3).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from physcomp.mesh.tetmesh import face_adjacency

_ROWS = np.array([0, 1, 2, 0, 1, 0])
_COLS = np.array([0, 1, 2, 1, 2, 2])


def identity_params(n_tets: int) -> np.ndarray:
    """p (Z, 6) of Fp = I."""
    p = np.zeros((n_tets, 6))
    p[:, :3] = 1.0
    return p


def to_matrix(p: np.ndarray) -> np.ndarray:
    """Symmetric Fp (Z, 3, 3) from p (Z, 6)."""
    Fp = np.empty((len(p), 3, 3))
    Fp[:, _ROWS, _COLS] = p
    Fp[:, _COLS, _ROWS] = p
    return Fp


def to_params(Fp: np.ndarray) -> np.ndarray:
    """p (Z, 6) of symmetric matrices (Z, 3, 3) (the symmetric part is taken)."""
    S = 0.5 * (Fp + np.swapaxes(Fp, 1, 2))
    return S[:, _ROWS, _COLS]


def matrix_gradient_to_params(G: np.ndarray) -> np.ndarray:
    """dJ/dp (Z, 6) from a gradient dJ/dFp (Z, 3, 3) taken over all 9 entries."""
    g = G[:, _ROWS, _COLS].copy()
    g[:, 3:] += G[:, _COLS[3:], _ROWS[3:]]
    return g


def eigenvalue_floor(p: np.ndarray, floor: float) -> tuple[np.ndarray, int]:
    """p with every Fp eigenvalue raised to at least ``floor``; and how many tets changed.

    This is the non-inversion guarantee of the plastic parameterization: det Fp > 0.
    """
    Fp = to_matrix(p)
    w, Q = np.linalg.eigh(Fp)
    low = w.min(axis=1) < floor
    if not np.any(low):
        return p, 0
    w = np.maximum(w[low], floor)
    out = p.copy()
    out[low] = to_params(np.einsum("zij,zj,zkj->zik", Q[low], w, Q[low]))
    return out, int(low.sum())


def element_laplacian(tets: np.ndarray) -> sp.csr_matrix:
    """Graph Laplacian (Z, Z) of the element graph (tets sharing a face are neighbours)."""
    pairs = face_adjacency(tets)
    Z = len(tets)
    A = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(Z, Z))
    A = (A + A.T).tocsr()
    return (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr()


def smoothness(L: sp.csr_matrix, p: np.ndarray) -> tuple[float, np.ndarray]:
    """||L p||^2 summed over the 6 parameters, and its gradient (Z, 6)."""
    Lp = L @ p
    return float(np.sum(Lp * Lp)), 2.0 * (L.T @ Lp)
