"""Static equilibrium under gravity: Newton-Raphson with a line search on the total potential.

Solves f_int(x; R) = f_ext for the free vertices of a :class:`~physcomp.fem.problem.StaticProblem`
by minimizing its total potential Pi (:mod:`physcomp.fem.energy`).  Each iteration factorizes
the Newton matrix K(x) (exact Hessian, PSD-projected where it is not positive definite:
:mod:`physcomp.fem.factorization`), solves K d = -r for the direction, and steps along it under
the watchdog line search (:mod:`physcomp.fem.linesearch`), on the rotation-aware path of the
step where that is the better one.  Converged when |r_free| < tol * |f_gravity| (norm over
all DOFs).  The iteration works on the displacements u = x - X from the problem's reference
positions, so that a stiff material's displacement of 1e-12 of the object's size keeps its
digits.  Every solve must end on a stable equilibrium (SPEC section 4), a start already in
equilibrium included: where its last step came from a factorization of the exact Newton
matrix (positive definite, next to the end point) that holds; otherwise the exact matrix at
the end point is factorized.  An equilibrium that is not stable is a failed solve
(``unstable``); one reached by watchdog steps is solved again with the monotone search,
which descends to a minimum.

:class:`NewtonSolver` owns the iteration and the factorization state of one free-DOF pattern,
so the problems derived from one another by ``with_rest`` (a plastic Fp, refined rest
shapes) are solved with one symbolic analysis; :func:`solve_static` is the one-call form.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.assembly import FreeDofPattern
from physcomp.fem.contact import GroundContact
from physcomp.fem.energy import (deformation_gradients, displacement_potential,
                                 displacement_residual)
from physcomp.fem.factorization import StiffnessFactorization
from physcomp.fem.linesearch import Iterate, LineSearch, Watchdog
from physcomp.fem.linsolve import blas_threads
from physcomp.fem.material import Material
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import GRAVITY
from physcomp.fem.static import SolverSettings, StaticResult, max_green_strain
from physcomp.fem.steps import chord_steps, failure, newton_direction
from physcomp.mesh.tetmesh import TetMesh


@dataclass
class _Progress:
    """What one Newton run has done so far (for its StaticResult)."""

    t0: float
    history: list = field(default_factory=list)
    """Relative residual |r| / |f_gravity| of every iterate."""
    iterations: int = 0
    projected: int = 0
    last_exact: bool = False
    """Whether the latest Newton step came from the exact (positive definite) matrix."""
    chord: int = 0
    """Chord steps taken (the factorization reused)."""


#: The message of a solve stopped by its solver's deadline.
TIME_BUDGET = "time budget reached"


class NewtonSolver:
    """Static solves of the problems on one free-DOF pattern (``problem.pattern``)."""

    def __init__(self, pattern: FreeDofPattern, settings: SolverSettings = SolverSettings(),
                 deadline: float | None = None):
        self.settings = settings
        self.deadline = deadline
        """``time.perf_counter()`` value past which every solve stops unconverged with "time
        budget reached" (None: no limit); the budget of a whole stage, not of one solve."""
        self.factorization = StiffnessFactorization(pattern, settings.linear_solver,
                                                    settings.psd_shift)

    @classmethod
    def for_problem(cls, problem: StaticProblem, settings: SolverSettings = SolverSettings(),
                    deadline: float | None = None):
        return cls(problem.pattern, settings, deadline)

    def solve(self, problem: StaticProblem, x0: np.ndarray | None = None, *,
              with_gravity: bool = True, tol: float | None = None,
              max_iter: int | None = None) -> StaticResult:
        """Static equilibrium of ``problem`` from x0 (N, 3) (default: the mesh vertices).

        Fixed vertices stay where x0 has them.  ``with_gravity=False`` solves f_int = 0 (the
        rest shape of a plastic Fp); its tolerance is then relative to the gravity force all
        the same, so both solves stop at the same force accuracy.  ``tol``, ``max_iter``
        default to the settings'.  A solve that does not converge returns converged=False
        with a message; it never raises for it.
        """
        with blas_threads(self.settings.blas_threads):
            res, unstable = self._run(problem, x0, with_gravity, tol, max_iter, self.settings.watchdog)
            if not unstable:
                return res
            # Watchdog steps can end on a saddle of the potential (an equilibrium that does
            # not hold): solve again with the monotone search, which descends to a minimum.
            again, _ = self._run(problem, x0, with_gravity, tol, max_iter, 0)
            return dataclasses.replace(
                again, iterations=res.iterations + again.iterations,
                wall_s=res.wall_s + again.wall_s,
                timings={k: v + again.timings[k] for k, v in res.timings.items()},
                message=f"{again.message} (monotone search: the watchdog run ended on an "
                        "unstable equilibrium)")

    def solve_tangent(self, problem: StaticProblem, x: np.ndarray, rhs: np.ndarray, *,
                      exact: bool = True) -> np.ndarray:
        """u (n_free,) with K(x) u = rhs (n_free,), K the free-DOF Newton matrix of ``problem``
        at x (N, 3).  exact: raise NotPositiveDefinite where K is not positive definite
        (adjoints); else the PSD-projected matrix stands in for it."""
        self.factorization.factorize(problem, x, allow_projection=not exact)
        return self.factorization.solve(rhs)

    def is_stable(self, problem: StaticProblem, x: np.ndarray) -> bool:
        """Whether the exact Newton matrix at x is positive definite (a stable equilibrium)."""
        try:
            self.factorization.factorize(problem, x, allow_projection=False)
        except NotPositiveDefinite:
            return False
        return True

    def _run(self, problem, x0, with_gravity, tol, max_iter, watchdog) -> tuple[StaticResult, bool]:
        """One Newton run; returns the result and whether it ended on an unstable equilibrium
        (only tested after watchdog steps)."""
        s = self.settings
        tol = s.tol if tol is None else tol
        max_iter = s.max_iter if max_iter is None else max_iter
        log = _Progress(time.perf_counter())
        self.factorization.reset_timings()
        u = (np.zeros_like(problem.reference) if x0 is None
             else np.asarray(x0, dtype=np.float64) - problem.reference)
        r = displacement_residual(problem, u, with_gravity)
        log.history.append(np.linalg.norm(r) / problem.gravity_norm)
        if problem.unheld or not np.all(np.isfinite(r)):
            return _result(self.factorization, problem, u, False, log,
                           problem.unheld or "non-finite forces at the start"), False
        cur = Iterate(u, displacement_potential(problem, u, with_gravity), r)
        if s.model != "nonlinear" and log.history[-1] > tol:
            linear = _linear_solution(self.factorization, problem, cur, log, with_gravity, s)
            if linear is not None:
                return linear, False
        cur, message, nonmonotone = self._iterate(problem, cur, log, with_gravity, tol,
                                                  max_iter, watchdog)
        converged = log.history[-1] <= tol and np.isfinite(log.history[-1])
        unstable = converged and not self._ends_stable(problem, cur.u, log)
        if unstable:
            converged, message = False, "unstable equilibrium (saddle of the potential)"
        elif converged:
            message = f"converged in {log.iterations} iterations"
        res = _result(self.factorization, problem, cur.u, converged, log, message)
        res = dataclasses.replace(res, unstable=unstable)
        return (res if converged else failure(problem, res, s.soft_strain)), unstable and nonmonotone

    def _ends_stable(self, problem: StaticProblem, u: np.ndarray, log: _Progress) -> bool:
        """Whether the converged u is a stable equilibrium: yes where the last step came from
        the exact matrix factorized as positive definite one Newton step away (a saddle's
        negative curvature would have made it indefinite too), else the exact matrix decides."""
        return log.last_exact or self.is_stable(problem, problem.reference + u)

    def _iterate(self, problem, cur, log, with_gravity, tol, max_iter,
                 watchdog) -> tuple[Iterate, str, bool]:
        """Newton steps from ``cur`` while the residual is above tol: (the last iterate, why
        the iteration stopped early or '', whether any watchdog step was taken)."""
        search = LineSearch(partial(displacement_potential, problem, with_gravity=with_gravity),
                            self.settings)
        watch = Watchdog(watchdog)
        while log.history[-1] > tol:
            if log.iterations >= max_iter:
                return cur, f"no convergence in {max_iter} iterations", watch.used
            if self.deadline is not None and time.perf_counter() > self.deadline:
                return cur, TIME_BUDGET, watch.used
            try:
                log.last_exact = self.factorization.factorize_displacement(problem, cur.u)
            except NotPositiveDefinite as exc:
                return cur, str(exc), watch.used
            log.projected += not log.last_exact
            log.iterations += 1
            d = newton_direction(self.factorization, problem, cur, self.settings)
            d, pi_first = search.first_trial(cur, d)
            origin, point = watch.step(cur, d, search, pi_first)
            if point is None:
                return origin, "line search failed to decrease the potential", watch.used
            cur = Iterate(point[0], point[1], displacement_residual(problem, point[0], with_gravity))
            log.history.append(np.linalg.norm(cur.r) / problem.gravity_norm)
            if not np.isfinite(log.history[-1]):
                return cur, "the solve produced non-finite forces", watch.used
            if log.last_exact and log.history[-1] <= self.settings.chord_start * log.history[-2]:
                cur, taken = chord_steps(self.factorization, problem, cur, log.history,
                                         with_gravity, tol, search, self.settings)
                log.chord += taken
        return cur, "", watch.used


def _linear_solution(factorization: StiffnessFactorization, problem: StaticProblem, cur: Iterate,
                     log: _Progress, with_gravity: bool,
                     settings: SolverSettings) -> StaticResult | None:
    """Linear elasticity about cur (one factorization): the full first Newton step.

    Returned for model 'linear', and for 'auto' when its largest strain stays below the
    limit; None means 'auto' falls back to Newton.
    """
    try:
        factorization.factorize_displacement(problem, cur.u, allow_projection=False)
    except NotPositiveDefinite:
        return None
    u_lin = cur.u + problem.scatter(-factorization.solve(cur.r))
    strain = max_green_strain(deformation_gradients(problem, problem.reference + u_lin))
    if settings.model == "auto" and strain > settings.linear_strain_limit:
        return None
    res = np.linalg.norm(displacement_residual(problem, u_lin, with_gravity)) / problem.gravity_norm
    return dataclasses.replace(
        _result(factorization, problem, u_lin, True, log,
                f"linear elasticity (largest strain {strain:.1e})"),
        iterations=1, rel_residual=float(res), residual_history=np.array(log.history + [res]),
        model="linear", max_strain=strain)


def _result(factorization: StiffnessFactorization, problem: StaticProblem, u: np.ndarray,
            converged: bool, log: _Progress, message: str) -> StaticResult:
    """The StaticResult of displacement u (N, 3) [m] after the run ``log``."""
    return StaticResult(x=problem.reference + u, converged=bool(converged),
                        iterations=log.iterations,
                        rel_residual=float(log.history[-1]),
                        residual_history=np.array(log.history),
                        linear_solver=factorization.backend,
                        projected_iterations=log.projected, chord_steps=log.chord,
                        wall_s=time.perf_counter() - log.t0, message=message,
                        timings=dict(factorization.timings))


def solve_static(mesh: TetMesh, material: Material, fixed: np.ndarray,
                 settings: SolverSettings = SolverSettings(), *, Fp: np.ndarray | None = None,
                 x0: np.ndarray | None = None, gravity=GRAVITY,
                 ground: GroundContact | None = None) -> StaticResult:
    """Static equilibrium of ``mesh`` (its vertices are the rest shape, or X_init under Fp).

    fixed (N,) bool; Fp (Z, 3, 3) symmetric positive definite or None; x0 (N, 3) warm start;
    ground: penalty ground contact (physcomp.fem.contact) or None.
    A non-converged solve returns converged=False with a message; it never raises for it.
    """
    problem = StaticProblem.create(mesh, material, fixed, gravity=gravity, Fp=Fp, ground=ground)
    return NewtonSolver.for_problem(problem, settings).solve(problem, x0)
