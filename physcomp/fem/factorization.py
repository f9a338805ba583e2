"""Factorizing the Newton matrix of a static problem, with the PSD fallback.

The exact Hessian K(x) is positive definite at almost every iterate, which keeps Newton's
quadratic convergence.  Where it does not factor as positive definite, the element Hessians
are projected to positive semi-definite (each 12x12 block's negative eigenvalues clamped to
0, SPEC section 3); where even that leaves a singular matrix (a floppy part, a mechanism) a
small diagonal shift regularizes it.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.assembly import FreeDofPattern
from physcomp.fem.elements import project_psd
from physcomp.fem.energy import element_hessians, stiffness
from physcomp.fem.linsolve import SymmetricSolver
from physcomp.fem.problem import StaticProblem


class StiffnessFactorization:
    """The factorization state for the problems on one free-DOF pattern: the sparse solver
    (whose symbolic analysis is made once and reused), the last numeric factor, and the
    seconds spent in ``timings['assembly']`` and ``timings['factorization']``.

    backend: 'auto', 'cholmod' or 'scipy' (:func:`physcomp.fem.linsolve.resolve_backend`);
    psd_shift: the regularizing diagonal shift relative to the largest diagonal entry [-].
    """

    def __init__(self, pattern: FreeDofPattern, backend: str, psd_shift: float):
        self.pattern = pattern
        self.psd_shift = psd_shift
        self._solver = SymmetricSolver(backend)
        self.timings = {"assembly": 0.0, "factorization": 0.0}

    @property
    def backend(self) -> str:
        """The sparse solver in use: 'cholmod' or 'scipy'."""
        return self._solver.backend

    def reset_timings(self) -> None:
        self.timings = {"assembly": 0.0, "factorization": 0.0}

    def factorize(self, problem: StaticProblem, x: np.ndarray, allow_projection: bool = True) -> bool:
        """Factorize the Newton matrix of ``problem`` at x (N, 3); True if it is the exact one.

        Falls back to the PSD-projected matrix (then shifted) where the exact one is not
        positive definite; raises NotPositiveDefinite if even that fails to factor, or at
        once with ``allow_projection=False``.
        """
        if problem.pattern is not self.pattern:
            raise ValueError("the problem is on another free-DOF pattern than this factorization")
        with self._timed("assembly"):
            Ke = element_hessians(problem, x)
            A = stiffness(problem, x, Ke)
        try:
            self._factor(A)
            return True
        except NotPositiveDefinite:
            if not allow_projection:
                raise
        Kp = project_psd(Ke)
        with self._timed("assembly"):
            A = stiffness(problem, x, Kp)
        try:
            self._factor(A)
            return False
        except NotPositiveDefinite:
            pass
        with self._timed("assembly"):
            A = stiffness(problem, x, Kp, shift=self.psd_shift * float(np.abs(A.diagonal()).max()))
        try:
            self._factor(A)
        except NotPositiveDefinite:
            raise NotPositiveDefinite("stiffness matrix could not be factorized") from None
        return False

    def solve(self, b: np.ndarray) -> np.ndarray:
        """u (n_free,) with A u = b for the last factorized matrix A."""
        return self._solver.solve(b)

    def _factor(self, A) -> None:
        with self._timed("factorization"):
            self._solver.factorize(A)

    @contextlib.contextmanager
    def _timed(self, part: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[part] += time.perf_counter() - t0
