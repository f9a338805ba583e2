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

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.energy import residual, stiffness
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import StaticResult
from physcomp.inverse.adjoint import rest_position_jacobian
from physcomp.mesh.tetmesh import signed_volumes


def rest_from_fp(solver: NewtonSolver, problem: StaticProblem, X_init: np.ndarray) -> StaticResult:
    """Solve f_int(X; Fp) = 0 without gravity, fixed vertices held at X_init (N, 3) [m].

    ``problem`` holds the rest data of Fp (R = Fp Dm); the result's ``x`` is X_rest.
    """
    return solver.solve(problem, X_init, with_gravity=False)


@dataclass
class RefineResult:
    """Outcome of the rest-position refinement."""

    X: np.ndarray
    """Refined rest positions (N, 3) [m]."""
    x: np.ndarray
    """Their stress-free static equilibrium (N, 3) [m]."""
    converged: bool
    iterations: int
    history: list = field(default_factory=list)
    message: str = ""


def rms(a: np.ndarray, b: np.ndarray) -> float:
    """Root mean square vertex distance [m] of (N, 3) arrays."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _rest_step(problem: StaticProblem, x: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """dX (N, 3) solving N dX = rhs (free DOFs), N = d f_net/dX at positions x (sparse LU:
    N is not symmetric)."""
    N = problem.assemble(rest_position_jacobian(problem, x)).tocsc()
    return problem.scatter(spla.splu(N).solve(rhs))


def _halved_step(X, dX, tets, v_start, min_volume_ratio, trial):
    """The first of X + dX, X + dX/2, ... (8 tries) that shrinks no rest tet below
    ``min_volume_ratio`` of ``v_start`` and that ``trial(X_try, alpha)`` accepts (returns
    something other than None): (alpha, X_try, that result), or None."""
    alpha = 1.0
    for _ in range(8):
        X_try = X + alpha * dX
        if np.all(signed_volumes(X_try, tets) > min_volume_ratio * v_start):
            out = trial(X_try, alpha)
            if out is not None:
                return alpha, X_try, out
        alpha *= 0.5
    return None


def inverse_rest_positions(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray, X: np.ndarray, *,
                           max_iter: int = 20, rms_tol: float = 1e-9, min_volume_ratio: float = 1e-3,
                           solve_tol: float = 1e-9, max_seconds: float | None = None,
                           on_iteration=None) -> RefineResult:
    """Rest positions (N, 3) whose stress-free equilibrium is ``target`` (N, 3), by Newton on
    f_net(T; X) = 0 from X.  A step is halved (at most 8 times) until it shrinks no rest tet
    below ``min_volume_ratio`` of its starting volume and lowers the gap (RMS of
    K^-1 f_net [m]).  When the gap is below ``rms_tol`` the equilibrium is solved from T
    (tolerance ``solve_tol``): the result's ``x`` and the last row's ``rms_m`` are that
    stable static shape, which a forward solve confirms rather than assumes.
    """
    t0 = time.perf_counter()
    tets = problem.mesh.tets
    v_start = signed_volumes(X, tets)
    X = X.copy()

    def gap(X_try):
        """(RMS of the forward Newton move from T [m], f_net(T; X_try) free, the problem of
        X_try) or None."""
        trial = problem.with_rest_positions(X_try)
        r = residual(trial, target)
        if not np.all(np.isfinite(r)):
            return None
        try:
            move = trial.scatter(solver.solve_tangent(trial, target, r, exact=False))
        except NotPositiveDefinite:
            return None
        return rms(move, 0.0), r, trial

    start = gap(X)
    if start is None:
        return RefineResult(X, target.copy(), False, 0, [], "the target has no finite forces")
    g, r, problem = start
    history = [{"iteration": 0, "gap_m": g, "wall_s": time.perf_counter() - t0}]
    message = "iteration budget reached"
    it = 0
    for it in range(1, max_iter + 1):
        if g <= rms_tol:
            it -= 1
            break
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            message = "time budget reached"
            it -= 1
            break
        dX = _rest_step(problem, target, -r)

        def lower_gap(X_try, alpha):
            trial = gap(X_try)
            return trial if trial is not None and trial[0] < g else None

        step = _halved_step(X, dX, tets, v_start, min_volume_ratio, lower_gap)
        if step is None:
            message = "no inverse step lowered the gap"
            it -= 1
            break
        alpha, X, (g, r, problem) = step
        history.append({"iteration": it, "gap_m": g, "step": alpha, "wall_s": time.perf_counter() - t0})
        if on_iteration is not None:
            on_iteration(history[-1])
    res = solver.solve(problem, target, tol=solve_tol)
    err = rms(res.x, target) if res.converged else float("inf")
    history[-1].update(rms_m=err, newton_iterations=res.iterations)
    converged = res.converged and err <= rms_tol
    if g <= rms_tol:
        message = ("converged" if converged else
                   f"the target is an equilibrium, but not a stable one: the static solve from "
                   f"it ends {err:.3g} m RMS away" if res.converged else
                   f"static solve failed: {res.message}")
    return RefineResult(X, res.x, converged, it, history, message)


def refine_rest_positions(solver: NewtonSolver, problem: StaticProblem, target: np.ndarray, X: np.ndarray,
                          x: np.ndarray | None = None, *, max_iter: int = 10, rms_tol: float = 1e-9,
                          min_volume_ratio: float = 1e-3, solve_tol: float = 1e-9,
                          max_seconds: float | None = None, on_iteration=None) -> RefineResult:
    """Gauss-Newton over the free rest positions so that the stress-free static shape of X
    matches ``target`` (N, 3).  ``problem`` is rebuilt onto X (its pattern and symbolic
    factorization are reused).  Steps that would shrink any rest tet below ``min_volume_ratio``
    of its starting volume, or that do not lower the RMS error, are halved (at most 8 times).
    The static solves use the tight relative tolerance ``solve_tol`` so that the equilibrium
    error stays below the RMS being measured.
    """
    t0 = time.perf_counter()
    tets = problem.mesh.tets
    v_start = signed_volumes(X, tets)
    X = X.copy()

    def equilibrium(X_try, x_start):
        trial = problem.with_rest_positions(X_try)
        return trial, solver.solve(trial, x_start, tol=solve_tol)

    problem, res = equilibrium(X, target if x is None else x)
    history = []
    if not res.converged:
        return RefineResult(X, res.x, False, 0, history, f"static solve of the start failed: {res.message}")
    x = res.x
    err = rms(x, target)
    history.append({"iteration": 0, "rms_m": err, "newton_iterations": res.iterations,
                    "wall_s": time.perf_counter() - t0})
    message = "iteration budget reached"
    it = 0
    for it in range(1, max_iter + 1):
        if err <= rms_tol:
            message = "converged"
            it -= 1
            break
        if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
            message = "time budget reached"
            it -= 1
            break
        rhs = problem.gather(target - x)
        dX = _rest_step(problem, x, -(stiffness(problem, x) @ rhs))

        def lower_error(X_try, alpha):
            trial, res_try = equilibrium(X_try, x + alpha * (target - x))
            return (trial, res_try) if res_try.converged and rms(res_try.x, target) < err else None

        step = _halved_step(X, dX, tets, v_start, min_volume_ratio, lower_error)
        if step is None:
            message = "no refinement step lowered the error"
            it -= 1
            break
        alpha, X, (problem, res_try) = step
        x, err = res_try.x, rms(res_try.x, target)
        history.append({"iteration": it, "rms_m": err, "step": alpha,
                        "newton_iterations": res_try.iterations, "wall_s": time.perf_counter() - t0})
        if on_iteration is not None:
            on_iteration(history[-1])
    else:
        if err <= rms_tol:
            message = "converged"
    return RefineResult(X, x, err <= rms_tol, it, history, message)

