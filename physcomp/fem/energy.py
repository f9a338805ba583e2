"""The total potential of a static problem at a state x (N, 3) [m], and its derivatives.

Pi(x) = sum_e W_e Psi(F_e) - f_ext . x + E_contact(x): the elastic energy of the stable
Neo-Hookean material (:mod:`physcomp.fem.neohookean`), the work of gravity on the lumped
masses and the ground-contact penalty (:mod:`physcomp.fem.contact`).  ``with_gravity=False``
drops the gravity term (the rest shape of a plastic field solves f_int = 0).  Derivatives are
over the free DOFs of the problem's pattern.  Energy and forces run the compiled kernels
(:mod:`physcomp.fem.kernels`, checked against the numpy formulas of
:mod:`physcomp.fem.elements` by tests/test_fem.py).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from physcomp.fem import kernels
from physcomp.fem.elements import deformation_gradient
from physcomp.fem.elements import element_hessians as _element_hessians
from physcomp.fem.problem import StaticProblem


def deformation_gradients(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    """F (Z, 3, 3) of the elements at positions x (N, 3) against the problem's rest data."""
    return deformation_gradient(x[problem.mesh.tets], problem.rest.G)


def potential(problem: StaticProblem, x: np.ndarray, with_gravity: bool = True) -> float:
    """Total potential Pi(x) [J]: elastic, minus gravity's work, plus contact penalty."""
    rest = problem.rest
    e = kernels.elastic_energy(x, problem.mesh.tets, rest.G, rest.W, problem.mu, problem.lam_s,
                               problem.alpha)
    if problem.ground is not None:
        e += problem.ground.energy(x)
    return e - float(np.sum(problem.f_ext * x)) if with_gravity else e


def residual(problem: StaticProblem, x: np.ndarray, with_gravity: bool = True) -> np.ndarray:
    """Free-DOF net force f_int - f_ext (n_free,) [N] (contact forces included): dPi/dx."""
    rest = problem.rest
    fe = kernels.element_forces(x, problem.mesh.tets, rest.G, rest.W, problem.mu, problem.lam_s,
                                problem.alpha, np.empty((problem.mesh.n_tets, 4, 3)))
    r = problem.pattern.vector(fe)
    if problem.ground is not None:
        r += problem.gather(problem.ground.gradient(x))
    return r - problem.f_ext_free if with_gravity else r


def element_hessians(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    """Exact elastic element Hessians (Z, 12, 12) [N/m] at x."""
    return _element_hessians(deformation_gradients(problem, x), problem.rest, problem.mu,
                             problem.lam)


def stiffness(problem: StaticProblem, x: np.ndarray, Ke: np.ndarray | None = None,
              shift: float = 0.0) -> sp.csr_matrix:
    """The free-DOF Newton matrix d^2 Pi/dx^2 at x (n_free, n_free) [N/m]: element blocks
    ``Ke`` (default the exact Hessians at x), the contact terms and an optional diagonal
    ``shift`` [N/m]."""
    d = None
    if problem.ground is not None or shift:
        d = np.full(problem.pattern.n_free, shift)
        if problem.ground is not None:
            d += problem.gather(problem.ground.hessian_diagonal(x))
    return problem.assemble(element_hessians(problem, x) if Ke is None else Ke, d)
