"""Factorizing the Newton matrix of a static problem, with the PSD fallback.

The exact Hessian K(x) is positive definite at almost every iterate, which keeps Newton's
quadratic convergence.  Where it does not factor as positive definite, the element Hessians
are projected to positive semi-definite (each element's dP/dF with its negative eigenvalues
clamped to 0, from its analytic eigensystem: :mod:`physcomp.fem.eigensystem`; SPEC section
3); where even that leaves a singular matrix (a floppy part, a mechanism) a small diagonal
shift regularizes it.

The matrix is assembled in one compiled pass straight into the storage the sparse solver reads
(the lower triangle in CSC for CHOLMOD), and the factorization of the last state is kept: asked
again for the same problem and displacement (the stability test at the end of a solve, then
the adjoint solve at that equilibrium), it is reused rather than recomputed.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from physcomp.errors import InvalidValue, NotPositiveDefinite
from physcomp.fem.assembly import FreeDofPattern
from physcomp.fem.energy import newton_matrix
from physcomp.fem.linsolve import SymmetricSolver
from physcomp.fem.problem import StaticProblem


class StiffnessFactorization:
    """The factorization state for the problems on one free-DOF pattern: the sparse solver
    (whose symbolic analysis is made once and reused), the last numeric factor and the state
    it belongs to, and the seconds spent in ``timings['assembly']`` and
    ``timings['factorization']``.

    backend: 'auto', 'cholmod' or 'scipy' (:func:`physcomp.fem.linsolve.resolve_backend`);
    psd_shift: the regularizing diagonal shift relative to the largest diagonal entry [-].
    """

    def __init__(self, pattern: FreeDofPattern, backend: str, psd_shift: float):
        self.pattern = pattern
        self.psd_shift = psd_shift
        self._solver = SymmetricSolver(backend)
        self._state: tuple[StaticProblem, np.ndarray, str] | None = None
        self.timings = {"assembly": 0.0, "factorization": 0.0}

    @property
    def backend(self) -> str:
        """The sparse solver in use: 'cholmod' or 'scipy'."""
        return self._solver.backend

    def reset_timings(self) -> None:
        self.timings = {"assembly": 0.0, "factorization": 0.0}

    def factorize(self, problem: StaticProblem, x: np.ndarray, allow_projection: bool = True) -> bool:
        """Factorize the Newton matrix of ``problem`` at positions x (N, 3); True if it is the
        exact one (:meth:`factorize_displacement`)."""
        return self._factorize(problem, x, x - problem.reference, allow_projection)

    def factorize_displacement(self, problem: StaticProblem, u: np.ndarray,
                               allow_projection: bool = True) -> bool:
        """Factorize the Newton matrix of ``problem`` at displacements u (N, 3); True if it is
        the exact one.

        Falls back to the PSD-projected matrix (then shifted) where the exact one is not
        positive definite; raises NotPositiveDefinite if even that fails to factor, or at
        once with ``allow_projection=False``.  The same problem at the same positions
        X + u reuses what is known of them: their factorization, or that their exact matrix
        is not positive definite.
        """
        # the key is the positions, as a caller holds them (StaticResult.x = X + u)
        return self._factorize(problem, problem.reference + u, u, allow_projection)

    def _factorize(self, problem, x, u, allow_projection) -> bool:
        if problem.pattern is not self.pattern:
            raise InvalidValue("the problem is on another free-DOF pattern than this factorization")
        kind = self._known(problem, x)
        if kind == "exact":
            return True
        if kind == "projected" and allow_projection:
            return False
        x = np.array(x, copy=True)         # a key the caller cannot change
        if kind is None:
            self._state = None
            try:
                self._factor(problem, u, project=False)
                self._state = (problem, x, "exact")
                return True
            except NotPositiveDefinite:
                self._state = (problem, x, "indefinite")
        if not allow_projection:
            raise NotPositiveDefinite("stiffness matrix is not positive definite")
        self._factor_projected(problem, u)
        self._state = (problem, x, "projected")
        return False

    def solve(self, b: np.ndarray) -> np.ndarray:
        """u (n_free,) with A u = b for the last factorized matrix A."""
        return self._solver.solve(b)

    def _known(self, problem: StaticProblem, x: np.ndarray) -> str | None:
        """What is known of this very state: 'exact' or 'projected' (that matrix is the one
        factorized), 'indefinite' (the exact matrix is not positive definite, nothing is
        factorized), None (another state)."""
        if self._state is None:
            return None
        p, v, kind = self._state
        return kind if p is problem and np.array_equal(v, x) else None

    def _factor_projected(self, problem: StaticProblem, u: np.ndarray) -> None:
        A = self._factor(problem, u, project=True, fallible=True)
        if A is None:
            return
        shift = self.psd_shift * float(np.abs(A.diagonal()).max())
        if self._factor(problem, u, project=True, shift=shift, fallible=True) is not None:
            raise NotPositiveDefinite("stiffness matrix could not be factorized")

    def _factor(self, problem, u, project: bool, shift: float = 0.0, fallible: bool = False):
        """Assemble and factorize; with ``fallible``, return the matrix when it is not
        positive definite (None when it factored) instead of raising."""
        t0 = time.perf_counter()
        A = newton_matrix(problem, u, project=project, lower=self._solver.lower, shift=shift)
        self.timings["assembly"] += time.perf_counter() - t0
        with self._timed("factorization"):
            try:
                self._solver.factorize(A)
            except NotPositiveDefinite:
                if not fallible:
                    raise
                return A
        return None

    @contextlib.contextmanager
    def _timed(self, part: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[part] += time.perf_counter() - t0
