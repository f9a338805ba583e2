"""Linear tetrahedral elements: rest data, elastic energy, forces, Hessians, adjoint terms.

Each element has a rest matrix R (3, 3) whose columns are its rest edges X1-X0, X2-X0, X3-X0,
or, with a plastic parameter Fp, R = Fp Dm (so the elastic part is Fe = Ds R^-1 = F Fp^-1 and
the rest volume is V_init det Fp).  With B = R^-1 and the shape-function gradients
G (4, 3) (rows g_1..g_3 = rows of B, g_0 = -(g_1 + g_2 + g_3)), the deformation gradient of
element positions x_e (4, 3) is F = x_e^T G, the element force is W P G^T and the element
Hessian is W G^T (dP/dF) G, with W = det(R) / 6 the rest volume [m^3].

Arrays: element positions (Z, 4, 3) [m], F (Z, 3, 3), forces (Z, 4, 3) [N],
Hessians (Z, 12, 12) [N/m] with dof order (vertex a, coordinate r) -> 3 a + r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.fem import neohookean as nh
from physcomp.fem.compiled import hessian_blocks
from physcomp.mesh.tetmesh import edge_matrices


@dataclass(frozen=True, eq=False)
class ElementRest:
    """Per-element rest data, constant while the rest shape is.

    B = R^-1 (Z, 3, 3); volumes W (Z,) [m^3]; shape-function gradients G (Z, 4, 3) [1/m];
    their Gram matrices GG = G G^T (Z, 4, 4) and cross products g_a x g_b (Z, 16, 3), which
    the Hessian needs at every Newton iteration.
    """

    B: np.ndarray
    W: np.ndarray
    G: np.ndarray
    GG: np.ndarray
    cross: np.ndarray


def rest_matrices(vertices: np.ndarray, tets: np.ndarray, Fp: np.ndarray | None = None) -> np.ndarray:
    """Rest matrices R = Fp Dm (Z, 3, 3) of the initial positions (N, 3) under plastic Fp."""
    Dm = edge_matrices(vertices, tets)
    return Dm if Fp is None else Fp @ Dm


def shape_gradients(B: np.ndarray) -> np.ndarray:
    """The shape-function gradients G (Z, 4, 3) [1/m] of inverse rest matrices B (Z, 3, 3)."""
    return np.concatenate([-B.sum(axis=1, keepdims=True), B], axis=1)


def rest_data(R: np.ndarray) -> ElementRest:
    """Element rest data from rest matrices R (Z, 3, 3) (positively oriented)."""
    B = np.linalg.inv(R)
    W = nh.det3(R) / 6.0
    G = shape_gradients(B)
    GG = np.einsum("zac,zbc->zab", G, G)
    cross = np.cross(G[:, :, None, :], G[:, None, :, :]).reshape(len(G), 16, 3)
    return ElementRest(B=B, W=W, G=G, GG=GG, cross=cross)


def deformation_gradient(xe: np.ndarray, G: np.ndarray) -> np.ndarray:
    """F = x_e^T G (Z, 3, 3) from element positions (Z, 4, 3)."""
    return np.einsum("zar,zac->zrc", xe, G)


def elastic_energy(F: np.ndarray, rest: ElementRest, mu: float, lam: float) -> float:
    """Total elastic energy sum_e W_e Psi(F_e) [J]."""
    return float(rest.W @ nh.energy_density(F, mu, lam))


def element_forces(F: np.ndarray, rest: ElementRest, mu: float, lam: float) -> np.ndarray:
    """Energy gradients dE/dx_e (Z, 4, 3) [N] (the internal force f_int of SPEC)."""
    P = nh.first_piola(F, mu, lam)
    return rest.W[:, None, None] * np.einsum("zrc,zac->zar", P, rest.G)


def element_hessians(F: np.ndarray, rest: ElementRest, mu: float, lam: float,
                     project: bool = False) -> np.ndarray:
    """Element Hessians d^2E/dx_e^2 (Z, 12, 12) [N/m]: exact, or (``project``) with dP/dF
    projected to positive semi-definite, which makes each block positive semi-definite and
    leaves the blocks that already are unchanged (:mod:`physcomp.fem.eigensystem`).

    The exact form uses the structure of dP/dF = mu I + lam' cof (x) cof + lam' (J - alpha)
    d^2J/dF^2: the last term contracts to -[F (g_a x g_b)]_x per vertex pair (a, b).  The
    loops are compiled (physcomp.fem.kernels).
    """
    lam_s, alpha = nh.stable_params(mu, lam)
    out = np.empty((len(F), 12, 12))
    return hessian_blocks(np.ascontiguousarray(F, dtype=np.float64), rest.G, rest.W, rest.GG,
                          rest.cross, mu, lam_s, alpha, project, out)


def rest_matrix_gradient(F: np.ndarray, rest: ElementRest, adjoint_e: np.ndarray,
                         mu: float, lam: float) -> np.ndarray:
    """d/dR of sum_e a_e . f_e(x; R): the adjoint-weighted force derivative (Z, 3, 3).

    With Fe = F (this element's elastic deformation gradient), the variation dFe = a_e^T G,
    Q = (dP/dF) : dFe and the stress P:  d(a . f)/dR = W [(P : dFe) I - Fe^T Q - dFe^T P] B^T.
    adjoint_e (Z, 4, 3): the adjoint a at each element's vertices; mu, lam: Lame parameters
    [Pa]; result in the units of a . f per metre.
    """
    P = nh.first_piola(F, mu, lam)
    dFe = np.einsum("zar,zac->zrc", adjoint_e, rest.G)
    Q = nh.piola_differential(F, dFe, mu, lam)
    s = np.einsum("zij,zij->z", P, dFe)
    M = (s[:, None, None] * np.eye(3) - np.swapaxes(F, 1, 2) @ Q - np.swapaxes(dFe, 1, 2) @ P)
    return rest.W[:, None, None] * M @ np.swapaxes(rest.B, 1, 2)


def volume_gradient(rest: ElementRest) -> np.ndarray:
    """dW/dR = W R^-T (Z, 3, 3) [m^2]: how each rest volume changes with its rest matrix."""
    return rest.W[:, None, None] * np.swapaxes(rest.B, 1, 2)
