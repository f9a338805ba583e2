"""Rest shapes: recovered from a plastic field, and refined over rest vertex positions.

An optimized Fp need not be compatible (the deformation gradient of any shape), so the rest
shape X solved from f_int(X; Fp) = 0 holds residual stress, and X taken stress-free (what is
fabricated) sags to a slightly different static shape.  The refinement closes that gap by
optimizing the rest positions themselves, where compatibility holds by construction, with
Gauss-Newton steps through the linearized equilibrium:

    x(X + dX) ~ x(X) - K^-1 N dX,   K = d f_net/dx,  N = d f_net/dX,

so the step that lands the static shape on the target T solves  N dX = -K (T - x).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from physcomp.elements import rest_data, rest_matrices
from physcomp.optimize.adjoint import rest_position_jacobian
from physcomp.static import StaticProblem, StaticResult
from physcomp.tetmesh import signed_volumes


def rest_from_fp(problem: StaticProblem, X_init: np.ndarray) -> StaticResult:
    """Solve f_int(X; Fp) = 0 without gravity, fixed vertices held at X_init (N, 3) [m].

    ``problem`` must hold the rest data of Fp (R = Fp Dm); the result's ``x`` is X_rest.
    """
    return problem.solve(X_init, with_gravity=False)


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


def refine_rest_positions(problem: StaticProblem, target: np.ndarray, X: np.ndarray,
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
    free = problem.pattern.free_dofs
    v_start = signed_volumes(X, tets)
    X = X.copy()

    def equilibrium(X_try, x_start):
        problem.set_rest(rest_data(rest_matrices(X_try, tets)))
        return problem.solve(x_start, tol=solve_tol)

    res = equilibrium(X, target if x is None else x)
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
        rhs = (target - x).reshape(-1)[free]
        K_rhs = -(problem.stiffness(x) @ rhs)
        N = problem.pattern.matrix(rest_position_jacobian(problem, x)).tocsc()
        dX = problem.pattern.scatter(spla.splu(N).solve(K_rhs))
        alpha = 1.0
        for _ in range(8):
            X_try = X + alpha * dX
            if np.all(signed_volumes(X_try, tets) > min_volume_ratio * v_start):
                res_try = equilibrium(X_try, x + alpha * (target - x))
                if res_try.converged and rms(res_try.x, target) < err:
                    break
            alpha *= 0.5
        else:
            problem.set_rest(rest_data(rest_matrices(X, tets)))
            message = "no refinement step lowered the error"
            it -= 1
            break
        X, x, err = X_try, res_try.x, rms(res_try.x, target)
        history.append({"iteration": it, "rms_m": err, "step": alpha,
                        "newton_iterations": res_try.iterations, "wall_s": time.perf_counter() - t0})
        if on_iteration is not None:
            on_iteration(history[-1])
    else:
        if err <= rms_tol:
            message = "converged"
    return RefineResult(X, x, err <= rms_tol, it, history, message)

