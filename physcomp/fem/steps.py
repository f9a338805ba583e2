"""The steps of a Newton iteration (:mod:`physcomp.fem.newton`): the Newton direction with its
local rotations, the chord steps that reuse a factorization, and the account of a solve that
did not converge.

All work on the displacements u (N, 3) [m] of a :class:`~physcomp.fem.problem.StaticProblem`
from its reference positions, with the factorization of the current Newton matrix in a
:class:`~physcomp.fem.factorization.StiffnessFactorization`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from physcomp.fem import compiled
from physcomp.fem.energy import deformation_gradients, displacement_residual
from physcomp.fem.factorization import StiffnessFactorization
from physcomp.fem.linesearch import Direction, Iterate, LineSearch
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings, StaticResult, max_green_strain


def newton_direction(factorization: StiffnessFactorization, problem: StaticProblem,
                     cur: Iterate, settings: SolverSettings) -> Direction:
    """The Newton direction from the current factorization, its first trial length (capped at
    ``max_step_ratio`` of the mesh size), the slope r . d and (``rotation_aware``) its local
    rotations; steepest descent where the direction is not one of descent (numerically
    indefinite)."""
    d = -factorization.solve(cur.r)
    slope = float(cur.r @ d)
    if slope >= 0:
        d, slope = -cur.r, -float(cur.r @ cur.r)
    step = problem.scatter(d)
    longest = float(np.sqrt((step ** 2).sum(axis=1)).max())
    t = min(1.0, settings.max_step_ratio * problem.size / longest) if longest > 0 else 1.0
    omega = None
    if settings.rotation_aware and longest > 0:
        omega = compiled.vertex_rotations(problem.reference + cur.u, step, problem.mesh.tets,
                                          settings.rotation_smoothing)
    return Direction(step, t, slope, omega)


def chord_steps(factorization: StiffnessFactorization, problem: StaticProblem, cur: Iterate,
                history: list, with_gravity: bool, tol: float, search: LineSearch,
                settings: SolverSettings) -> tuple[Iterate, int]:
    """Chord steps from cur: Newton steps with the matrix already factorized (a triangular
    solve, a residual and an energy each, no new factorization), taken while each one
    decreases the potential (Armijo) and cuts the residual by ``chord_contraction`` or more.

    Called after an exact Newton step that cut the residual by ``chord_start`` (the quadratic
    range, where the matrix of the step before still models the next ones); the last step
    that decreases the potential is kept even where it contracts less.  Appends each relative
    residual to ``history``; returns the last iterate and the number of steps."""
    taken = 0
    while history[-1] > tol:
        d = -factorization.solve(cur.r)
        slope = float(cur.r @ d)
        if not slope < 0:
            break
        u = cur.u + problem.scatter(d)
        pi = search.potential(u)
        tiny = abs(slope) < settings.tiny_slope * max(abs(cur.pi), 1e-300)
        if not (np.isfinite(pi) and (pi <= cur.pi + settings.armijo * slope or tiny)):
            break
        cur = Iterate(u, pi, displacement_residual(problem, u, with_gravity))
        history.append(np.linalg.norm(cur.r) / problem.gravity_norm)
        taken += 1
        if not history[-1] <= settings.chord_contraction * history[-2]:
            break
    return cur, taken


def failure(problem: StaticProblem, res: StaticResult, soft_strain: float) -> StaticResult:
    """A result that did not converge, with the largest strain of its last iterate and, where
    that is above ``soft_strain``, the hint that the material may be too soft."""
    F = deformation_gradients(problem, res.x)
    strain = max_green_strain(F) if np.all(np.isfinite(F)) else float("inf")
    if strain > soft_strain:
        message = (f"{res.message}; largest strain {strain:.2g}: the material may be too soft "
                   "to hold its own weight")
    else:
        message = f"{res.message}; largest strain {strain:.2g}"
    return dataclasses.replace(res, max_strain=strain, message=message)
