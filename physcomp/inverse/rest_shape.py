"""Rest shapes: recovered from a plastic field, and refined over rest vertex positions.

An optimized Fp need not be compatible (the deformation gradient of any shape), so the rest
shape X solved from f_int(X; Fp) = 0 holds residual stress, and X taken stress-free (what is
fabricated) sags to a slightly different static shape.  The refinement closes that gap over
the rest positions themselves, where compatibility holds by construction.  With
K = d f_net/dx and N = d f_net/dX:

* inverse statics (:func:`inverse_rest_positions`): Newton on X for f_net(T; X) = 0, the
  target T itself an equilibrium, each step N dX = -f_net(T; X).  No forward solve until the
  end, and quadratic convergence (e547: 5 steps).  Its progress is measured by the gap
  |K^-1 f_net(T; X)|, the move a forward Newton step would make from T, because the force
  residual itself jumps by orders of magnitude on the way (e547: 0.9, 630, 32, 0.06 times
  gravity while the gap falls 9.6e-4, 9.8e-5, 3.4e-6, 8e-9 m).
* Gauss-Newton through the forward solve (:func:`refine_rest_positions`), the fallback:
  x(X + dX) ~ x(X) - K^-1 N dX, so the step that lands the static shape on T solves
  N dX = -K (T - x); every step re-solves the equilibrium.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import scipy.sparse.linalg as spla

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.energy import residual, stiffness
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import StaticResult
from physcomp.inverse.adjoint import rest_position_jacobian
from physcomp.inverse.settings import OptimizeSettings
from physcomp.mesh.tetmesh import signed_volumes


def rest_from_fp(solver: NewtonSolver, problem: StaticProblem, X_init: np.ndarray) -> StaticResult:
    """Solve f_int(X; Fp) = 0 without gravity, fixed vertices held at X_init (N, 3) [m].

    ``problem`` holds the rest data of Fp (R = Fp Dm); the result's ``x`` is X_rest.
    """
    return solver.solve(problem, X_init, with_gravity=False)


ITERATION_BUDGET = "iteration budget reached"
"""The message of a refinement that stopped on its iteration budget."""


@dataclass(frozen=True, eq=False)
class RefineResult:
    """Outcome of the rest-position refinement."""

    X: np.ndarray
    """Refined rest positions (N, 3) [m]."""
    x: np.ndarray
    """Their stress-free static equilibrium (N, 3) [m]."""
    converged: bool
    iterations: int
    """Accepted steps (the history has one row more: the start)."""
    history: list = field(default_factory=list)
    message: str = ""
    solved: bool = True
    """Whether ``x`` is a converged static solve of X (else it is where a failed or
    interrupted solve stopped, possibly the target itself: never a result)."""
    unstable: bool = False
    """Inverse statics found X with the target as its equilibrium, but not a stable one:
    the material is too soft to hold the target (no rest shape can, for a compatible one)."""

    @property
    def out_of_iterations(self) -> bool:
        """It stopped on its iteration budget, not for want of a step that helps."""
        return not self.converged and self.message.endswith(ITERATION_BUDGET)


def rms(a: np.ndarray, b: np.ndarray) -> float:
    """Root mean square vertex distance [m] of (N, 3) arrays."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _rest_step(problem: StaticProblem, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """dX (N, 3) solving N dX = rhs (free DOFs), N = d f_net/dX at positions x (sparse LU:
    N is not symmetric, but its pattern is, and its diagonal dominates: SuperLU's symmetric
    mode, half the fill of its default, with the default where that finds no pivot)."""
    N = problem.assemble(rest_position_jacobian(problem, x)).tocsc()
    try:
        lu = spla.splu(N, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.01,
                       options={"SymmetricMode": True})
    except RuntimeError:            # a zero pivot on the diagonal: pivot freely
        lu = spla.splu(N)
    return problem.scatter(lu.solve(rhs))


def _halved_step(X, dX, tets, v_start, settings: OptimizeSettings, trial):
    """The first of X + dX, X + dX/2, ... (``refine_max_halvings`` tries) that shrinks no rest
    tet below ``min_volume_ratio`` of ``v_start`` (Z,) and that ``trial(X_try, t)`` accepts
    (returns something other than None): (t, X_try, that result), or None."""
    t = 1.0
    for _ in range(settings.refine_max_halvings):
        X_try = X + t * dX
        if np.all(signed_volumes(X_try, tets) > settings.min_volume_ratio * v_start):
            out = trial(X_try, t)
            if out is not None:
                return t, X_try, out
        t *= 0.5
    return None


def _row(t0: float, **values) -> dict:
    return {**values, "wall_s": time.perf_counter() - t0}


def _gap(solver, problem, target, below, X_try, t=None):
    """(gap [m], f_net(T; X_try) free (n_free,), the problem of X_try) when the gap, the RMS of
    the forward Newton move K^-1 f_net from T (PSD-projected K where it is not positive
    definite), is below ``below``; None otherwise or where it cannot be had."""
    trial = problem.with_rest_positions(X_try)
    r = residual(trial, target)
    if not np.all(np.isfinite(r)):
        return None
    try:
        move = trial.scatter(solver.solve_tangent(trial, target, r, exact=False))
    except NotPositiveDefinite:
        return None
    g = rms(move, 0.0)
    return (g, r, trial) if g < below else None


@dataclass(eq=False)
class InverseSteps:
    """Where the Newton steps of inverse statics stopped (:func:`inverse_steps`)."""

    X: np.ndarray
    """Rest positions (N, 3) [m]."""
    gap_m: float
    """RMS of the forward Newton move K^-1 f_net from the target under X [m]."""
    problem: StaticProblem
    """The static problem of X (its f_net at the target is the gap's)."""
    history: list
    """One row per accepted step, after the start's."""
    message: str
    """Why the steps stopped where they did not reach ``refine_rms_tol``."""


def inverse_rest_positions(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray,
                           X: np.ndarray, settings: OptimizeSettings) -> RefineResult:
    """Rest positions (N, 3) whose stress-free equilibrium is ``target`` (N, 3), by Newton on
    f_net(T; X) = 0 from X, at most ``refine_max_iter`` steps.  A step is halved until it
    shrinks no rest tet below ``min_volume_ratio`` of its starting volume and lowers the gap
    (RMS of K^-1 f_net [m]).  When the gap is below ``refine_rms_tol`` the equilibrium is
    solved from T (tolerance ``refine_solve_tol``): the result's ``x`` and the last row's
    ``rms_m`` are that stable static shape, which a forward solve confirms rather than assumes.
    ``problem`` gives the mesh, material, attachment and loads (its rest data is not used).
    """
    steps = inverse_steps(solver, problem, target, X, settings)
    if steps is None:
        return RefineResult(X.copy(), target.copy(), False, 0, [], "the target has no finite forces",
                            solved=False)
    return confirm_steps(solver, steps, target, settings)


def inverse_steps(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray,
                  X: np.ndarray, settings: OptimizeSettings) -> InverseSteps | None:
    """The Newton steps of :func:`inverse_rest_positions` without the forward solve that
    confirms them; None where the target has no finite forces.  Where they reach the gap
    ``refine_rms_tol``, the exact Newton matrix at the target was factorized (or found not
    positive definite) last: ``solver.is_stable(steps.problem, target)`` then costs nothing
    more in the usual case."""
    t0 = time.perf_counter()
    tets = problem.mesh.tets
    v_start = signed_volumes(X, tets)
    start = _gap(solver, problem, target, np.inf, X)
    if start is None:
        return None
    (g, r, current), X = start, X.copy()
    history = [_row(t0, iteration=0, gap_m=g)]
    message = ITERATION_BUDGET
    for it in range(1, settings.refine_max_iter + 1):
        if g <= settings.refine_rms_tol:
            break
        dX = _rest_step(current, target, -r)
        step = _halved_step(X, dX, tets, v_start, settings, partial(_gap, solver, problem, target, g))
        if step is None:
            message = "no inverse step lowered the gap"
            break
        t, X, (g, r, current) = step
        history.append(_row(t0, iteration=it, gap_m=g, step=t))
    return InverseSteps(X, g, current, history, message)


def confirm_steps(solver: NewtonSolver, steps: InverseSteps, target: np.ndarray,
                  settings: OptimizeSettings) -> RefineResult:
    """:func:`inverse_rest_positions`' result from its steps: the static solve from the
    target under their rest positions, and whether it lands there."""
    current, g, history, message = steps.problem, steps.gap_m, steps.history, steps.message
    res = _confirm(solver, current, target, settings)
    err = rms(res.x, target) if res.converged else float("inf")
    history[-1].update(rms_m=err, newton_iterations=res.iterations)
    converged = res.converged and err <= settings.refine_rms_tol
    unstable = False
    if g <= settings.refine_rms_tol and not converged:
        unstable = res.converged or not solver.is_stable(current, target)
        message = (f"the target is an equilibrium, but not a stable one: the static solve from "
                   f"it ends {err:.3g} m RMS away" if res.converged else
                   "the target is an equilibrium, but not a stable one (the exact stiffness "
                   "there is not positive definite: too soft a material to hold it)"
                   if unstable else f"static solve failed: {res.message}")
    elif converged:
        message = "converged"
    return RefineResult(steps.X, res.x, converged, len(history) - 1, history, message,
                        solved=res.converged, unstable=unstable)


def _confirm(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray,
             settings: OptimizeSettings) -> StaticResult:
    """The static solve from the target that confirms it is a stable equilibrium: to
    ``refine_solve_tol`` in at most ``confirm_newton_cap`` iterations; a solve whose residual
    stalls at its round-off floor above that tolerance but below the solver's own counts as
    converged where the equilibrium is stable (its exact matrix factors)."""
    res = solver.solve(problem, target, tol=settings.refine_solve_tol,
                       max_iter=settings.confirm_newton_cap)
    if (not res.converged and res.rel_residual <= solver.settings.tol
            and solver.is_stable(problem, res.x)):
        res = dataclasses.replace(res, converged=True, message=f"converged to the round-off "
                                  f"floor (relative residual {res.rel_residual:.2g})")
    return res


def _closer(solver, problem, target, x, below, settings: OptimizeSettings, X_try, t):
    """(the problem of X_try, its equilibrium solved from x + t (T - x) to
    ``settings.refine_solve_tol`` in at most ``settings.trial_newton_cap`` Newton iterations)
    when that converges closer to the target T than ``below`` [m RMS]; else None.  The cap bounds the work of a step that jumps to another equilibrium
    (scorpion at E 5e4: uncapped trials of 200 iterations each took 194 s of 208)."""
    trial = problem.with_rest_positions(X_try)
    res = solver.solve(trial, x + t * (target - x), tol=settings.refine_solve_tol,
                       max_iter=settings.trial_newton_cap)
    return (trial, res) if res.converged and rms(res.x, target) < below else None


def refine_rest_positions(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray,
                          X: np.ndarray, x: np.ndarray | None,
                          settings: OptimizeSettings) -> RefineResult:
    """Gauss-Newton over the free rest positions so that the stress-free static shape of X
    matches ``target`` (N, 3); x: a start of its static solve (default the target).  At most
    ``refine_max_iter`` steps; a step that would shrink any rest tet below
    ``min_volume_ratio`` of its starting volume, or that does not lower the RMS error, is
    halved.  The static solves use the tight relative tolerance ``refine_solve_tol`` so that
    the equilibrium error stays below the RMS being measured.
    """
    t0 = time.perf_counter()
    tets, tol = problem.mesh.tets, settings.refine_solve_tol
    v_start = signed_volumes(X, tets)
    current = problem.with_rest_positions(X)
    res = solver.solve(current, target if x is None else x, tol=tol)
    X = X.copy()
    if not res.converged:
        return RefineResult(X, res.x, False, 0, [], f"static solve of the start failed: {res.message}",
                            solved=False)
    x, err = res.x, rms(res.x, target)
    history = [_row(t0, iteration=0, rms_m=err, newton_iterations=res.iterations)]
    message = ITERATION_BUDGET
    for it in range(1, settings.refine_max_iter + 1):
        if err <= settings.refine_rms_tol:
            break
        dX = _rest_step(current, x, -(stiffness(current, x) @ current.gather(target - x)))
        trial = partial(_closer, solver, problem, target, x, err, settings)
        step = _halved_step(X, dX, tets, v_start, settings, trial)
        if step is None:
            message = "no refinement step lowered the error"
            break
        t, X, (current, res) = step
        x, err = res.x, rms(res.x, target)
        history.append(_row(t0, iteration=it, rms_m=err, step=t, newton_iterations=res.iterations))
    if err <= settings.refine_rms_tol:
        message = "converged"
    return RefineResult(X, x, err <= settings.refine_rms_tol, len(history) - 1, history, message)


def tag_history(result: RefineResult, method: str) -> RefineResult:
    """The result with every history row marked with the refinement ``method``."""
    return dataclasses.replace(result, history=[{"method": method, **h} for h in result.history])
