"""Implicit differentiation of the static equilibrium (paper appendix C).

At an equilibrium x of f_net(x; R) = f_int(x; R) - f_ext(R) = 0, a loss L(x, m) changes with
the element rest matrices R as

    dL/dR = -lambda^T d f_net/dR + dL/dm dm/dR,      K lambda = dL/dx,   K = d f_net/dx,

with lambda zero on fixed DOFs.  f_ext = m g depends on R through the lumped vertex masses
(rho W / 4 from each element, W = det R / 6), and a loss may depend on the element masses
m_e = rho W_e.  The result (Z, 3, 3) chains to the plastic
field (R = Fp Dm) or to rest vertex positions (R = edge matrix of X).
"""

from __future__ import annotations

import numpy as np

from physcomp.fem.elements import rest_matrix_gradient, volume_gradient
from physcomp.fem.energy import deformation_gradients
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem


def adjoint_solve(solver: NewtonSolver, problem: StaticProblem, x: np.ndarray,
                  dL_dx: np.ndarray) -> np.ndarray:
    """lambda (N, 3), zero on fixed vertices, with K(x) lambda = dL/dx (N, 3) over the free DOFs.

    Factorizes the exact stiffness at x (a stable equilibrium has it positive definite);
    raises NotPositiveDefinite where it is not (the equilibrium is unstable).
    """
    return problem.scatter(solver.solve_tangent(problem, x, problem.gather(dL_dx), exact=True))


def rest_matrix_sensitivity(problem: StaticProblem, x: np.ndarray, adjoint: np.ndarray,
                            dL_dm: np.ndarray | None = None) -> np.ndarray:
    """dL/dR (Z, 3, 3) from the adjoint lambda (N, 3) and the loss's partial derivative dL/dm
    (Z,) in the element masses (None: the loss does not depend on them)."""
    tets = problem.mesh.tets
    rest = problem.rest
    F = deformation_gradients(problem, x)
    grad = -rest_matrix_gradient(F, rest, adjoint[tets], problem.mu, problem.lam)
    per_vertex = adjoint @ problem.gravity                 # lambda . g per vertex
    weight = problem.material.rho / 4.0 * per_vertex[tets].sum(axis=1)    # d(lambda . f_ext)/dW
    if dL_dm is not None:
        weight = weight + problem.material.rho * dL_dm
    return grad + weight[:, None, None] * volume_gradient(rest)


def rest_position_gradient(dL_dR: np.ndarray, tets: np.ndarray, n_vertices: int) -> np.ndarray:
    """dL/dX (N, 3) of rest positions from dL/dR (Z, 3, 3), with R the edge matrix of X."""
    cols = np.swapaxes(dL_dR, 1, 2)                          # (Z, 3 edges, 3 coords)
    per_vertex = np.concatenate([-cols.sum(axis=1, keepdims=True), cols], axis=1)
    out = np.zeros((n_vertices, 3))
    np.add.at(out, tets, per_vertex)
    return out


def rest_position_jacobian(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    """Element blocks (Z, 12, 12) of d f_net / dX: how each element's net force (rows: vertex a,
    coordinate r) changes with its rest vertex positions (columns), at positions x."""
    tets = problem.mesh.tets
    rest = problem.rest
    F = deformation_gradients(problem, x)
    Z = len(tets)
    blocks = np.empty((Z, 12, 12))
    dW = volume_gradient(rest)
    g_weight = problem.material.rho / 4.0 * problem.gravity    # d f_ext,r / dW per vertex
    for k in range(12):
        unit = np.zeros((Z, 4, 3))
        unit[:, k // 3, k % 3] = 1.0
        dR = rest_matrix_gradient(F, rest, unit, problem.mu, problem.lam)
        dR = dR - g_weight[k % 3] * dW
        cols = np.swapaxes(dR, 1, 2)
        blocks[:, k, :] = np.concatenate([-cols.sum(axis=1, keepdims=True), cols], axis=1).reshape(Z, 12)
    return blocks

