"""The total potential of a static problem at a state, and its derivatives.

Pi = sum_e W_e Psi(F_e) - f_ext . u + E_contact(x): the elastic energy of the stable
Neo-Hookean material (:mod:`physcomp.fem.neohookean`), the work of gravity on the lumped
masses over the displacement u = x - X from the problem's reference positions X (the
potential is defined up to a constant; measuring gravity's work from X keeps it, like the
elastic part, of the order of the deformation) and the ground-contact penalty
(:mod:`physcomp.fem.contact`).  ``with_gravity=False`` drops the gravity term (the rest shape
of a plastic field solves f_int = 0).  Derivatives are over the free DOFs of the problem's
pattern.

The functions of positions x (N, 3) [m] are the public form; the Newton iteration calls the
``displacement_*`` forms on u (N, 3) [m] directly, which keep their relative precision for
displacements far below the rounding of the positions (stiff materials, small objects).
Energy, forces and the Newton matrix run the compiled kernels (:mod:`physcomp.fem.kernels`,
checked against the numpy formulas of :mod:`physcomp.fem.elements` by tests/fem/test_kernels.py).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from physcomp.fem import compiled
from physcomp.fem.elements import deformation_gradient
from physcomp.fem.elements import element_hessians as _element_hessians
from physcomp.fem.problem import StaticProblem


def deformation_gradients(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    """F (Z, 3, 3) of the elements at positions x (N, 3) against the problem's rest data."""
    return deformation_gradient(x[problem.mesh.tets], problem.rest.G)


def displacement_potential(problem: StaticProblem, u: np.ndarray, with_gravity: bool = True) -> float:
    """Total potential Pi [J] at displacements u (N, 3) [m] from the reference positions."""
    rest = problem.rest
    e = compiled.elastic_energy(u, problem.mesh.tets, rest.G, rest.W, problem.strain_offset,
                                problem.mu, problem.lam_s)
    if problem.ground is not None:
        e += problem.ground.energy(problem.reference, u)   # keeps a tiny u's digits
    return e - float(np.sum(problem.f_ext * u)) if with_gravity else e


def displacement_residual(problem: StaticProblem, u: np.ndarray, with_gravity: bool = True) -> np.ndarray:
    """Free-DOF net force f_int - f_ext (n_free,) [N] at displacements u (N, 3): dPi/du."""
    rest = problem.rest
    fe = compiled.element_forces(u, problem.mesh.tets, rest.G, rest.W, problem.strain_offset,
                                 problem.mu, problem.lam_s, np.empty((problem.mesh.n_tets, 4, 3)))
    r = problem.pattern.vector(fe)
    if problem.ground is not None:
        r += problem.gather(problem.ground.gradient(problem.reference, u))
    return r - problem.f_ext_free if with_gravity else r


def potential(problem: StaticProblem, x: np.ndarray, with_gravity: bool = True) -> float:
    """Total potential Pi(x) [J] at positions x (N, 3): elastic, minus gravity's work from
    the reference positions, plus contact penalty."""
    return displacement_potential(problem, x - problem.reference, with_gravity)


def residual(problem: StaticProblem, x: np.ndarray, with_gravity: bool = True) -> np.ndarray:
    """Free-DOF net force f_int - f_ext (n_free,) [N] (contact forces included): dPi/dx."""
    return displacement_residual(problem, x - problem.reference, with_gravity)


def element_hessians(problem: StaticProblem, x: np.ndarray, project: bool = False) -> np.ndarray:
    """Elastic element Hessians (Z, 12, 12) [N/m] at x: exact, or with dP/dF projected to
    positive semi-definite (``project``)."""
    return _element_hessians(deformation_gradients(problem, x), problem.rest, problem.mu,
                             problem.lam, project)


def newton_matrix(problem: StaticProblem, u: np.ndarray, *, project: bool = False,
                  lower: bool = False, shift: float = 0.0) -> sp.csc_matrix:
    """The free-DOF Newton matrix d^2 Pi/du^2 (n_free, n_free) [N/m] at displacements u (N, 3):
    element Hessians (exact or ``project``-ed) assembled in one compiled pass, the contact
    terms and a diagonal ``shift`` [N/m]; the full matrix, or (``lower``) its lower triangle,
    as CSC."""
    rest, pattern = problem.rest, problem.pattern
    slots, nnz = pattern.slots(lower)
    data = compiled.assemble(u, problem.mesh.tets, rest.G, rest.W, rest.GG, rest.cross,
                             problem.strain_offset, problem.mu, problem.lam_s, problem.alpha,
                             project, slots, nnz)
    return pattern.wrap(data, _diagonal(problem, problem.reference + u, shift), lower)


def stiffness(problem: StaticProblem, x: np.ndarray, Ke: np.ndarray | None = None,
              shift: float = 0.0) -> sp.csr_matrix:
    """The free-DOF Newton matrix d^2 Pi/dx^2 at x (n_free, n_free) [N/m]: element blocks
    ``Ke`` (default the exact Hessians at x), the contact terms and an optional diagonal
    ``shift`` [N/m]."""
    if Ke is None:
        A = newton_matrix(problem, x - problem.reference, shift=shift)
        return sp.csr_matrix((A.data, A.indices, A.indptr), shape=A.shape)    # symmetric
    return problem.assemble(Ke, _diagonal(problem, x, shift))


def _diagonal(problem: StaticProblem, x: np.ndarray, shift: float) -> np.ndarray | None:
    """The diagonal terms (n_free,) [N/m] of contact and shift at x, or None."""
    if problem.ground is None and not shift:
        return None
    d = np.full(problem.pattern.n_free, float(shift))
    if problem.ground is not None:
        d += problem.gather(problem.ground.hessian_diagonal(x))
    return d
