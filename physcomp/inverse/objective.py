"""The Fp objective: J(p) = w_match L_match + w_stand L_stand + w_reg ||L6 (p - I)||^2 and dJ/dp.

Every evaluation solves the static equilibrium under the plastic field p exactly (warm-started
from the last converged one: :class:`FpEquilibria`) and gets the gradient from one adjoint
solve (:mod:`physcomp.inverse.adjoint`).  An :class:`FpObjective` has fixed terms, decided
when it is built; the standing term is an exterior penalty that vanishes once the shape stands
with the safe margin (:func:`physcomp.inverse.losses.stand_loss`), so an optimizer's curvature
pairs and line-search reference always belong to one function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.elements import rest_data
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import StaticResult
from physcomp.inverse import losses
from physcomp.inverse import parameters as fp
from physcomp.inverse.adjoint import adjoint_solve, rest_matrix_sensitivity
from physcomp.inverse.settings import OptimizeSettings
from physcomp.mesh.tetmesh import edge_matrices
from physcomp.metrics.stand import standability


@dataclass(frozen=True, eq=False)
class FpState:
    """The static equilibrium under one plastic field."""

    p: np.ndarray
    """Fp parameters (Z, 6)."""
    problem: StaticProblem
    """The static problem with rest matrices R = Fp Dm."""
    result: StaticResult
    """Its static solve (``result.x`` (N, 3) [m] when converged)."""


class FpEquilibria:
    """Static equilibria of plastic fields on one mesh (X_init = ``base.mesh.vertices``).

    Each solve starts from the last converged equilibrium, and is capped at
    ``trial_newton_cap`` Newton iterations after the first; the last state is remembered, so
    asking again for the same p costs nothing.  Counts ``solves``, ``newton_iterations`` and
    ``failed`` evaluations (a solve that did not converge, or an unstable equilibrium).
    """

    def __init__(self, solver: NewtonSolver, base: StaticProblem, trial_newton_cap: int):
        self.solver = solver
        self.base = base
        self.trial_newton_cap = trial_newton_cap
        self.Dm = edge_matrices(base.mesh.vertices, base.mesh.tets)     # (Z, 3, 3) [m]
        self.x = base.mesh.vertices.copy()
        """The warm start of the next solve (N, 3) [m]."""
        self.solves = 0
        self.newton_iterations = 0
        self.failed = 0
        self._last: FpState | None = None

    def seed(self, p: np.ndarray, result: StaticResult) -> None:
        """Remember ``result`` as the equilibrium under p (Z, 6) (solved elsewhere, e.g. the
        baseline solve for Fp = I), so that asking for p costs nothing."""
        if result.converged:
            self.x = result.x
        problem = self.base.with_rest(rest_data(fp.to_matrix(p) @ self.Dm))
        self._last = FpState(p.copy(), problem, result)

    def at(self, p: np.ndarray) -> FpState:
        """The static equilibrium under p (Z, 6)."""
        if self._last is not None and np.array_equal(self._last.p, p):
            return self._last
        problem = self.base.with_rest(rest_data(fp.to_matrix(p) @ self.Dm))
        res = self.solver.solve(problem, self.x,
                                max_iter=self.trial_newton_cap if self.solves else None)
        self.solves += 1
        self.newton_iterations += res.iterations
        if res.converged:
            self.x = res.x
        self._last = FpState(p.copy(), problem, res)
        return self._last


def margin(problem: StaticProblem, x: np.ndarray, contact_tol: float) -> float:
    """The standability metric's margin [m] of x (N, 3) with the element masses of ``problem``
    (the state x is an equilibrium of): + when the centre of mass is over the support."""
    return standability(x, problem.mesh.tets, problem.element_masses, contact_tol)["stand_margin_m"]


def fp_terms(state: FpState, target: np.ndarray, stand: losses.StandTarget | None,
             L, settings: OptimizeSettings) -> dict:
    """The loss terms of a converged state, whether on in the objective or not: 'match' (task
    match or both), 'stand' (when a standing target is given) and 'reg' [m^2 or -]."""
    x = state.result.x
    terms = {}
    if settings.task in ("match", "both"):
        terms["match"] = losses.match_loss(x, target)[0]
    if stand is not None:
        terms["stand"] = losses.stand_loss(x, state.problem.mesh.tets, state.problem.element_masses,
                                           stand)[0]
    terms["reg"] = fp.smoothness(L, state.p - fp.identity_params(len(state.p)))[0]
    return terms


class FpObjective:
    """J(p) with its gradient (Z, 6), for the optimizers (``evaluate(p) -> (J, g)``).

    The matching term is on for the tasks match and both; the standing penalty when ``stand``
    (its target) is given.  A failed evaluation (the static solve does not converge,
    or its equilibrium is unstable) returns (inf, 0), so the optimizer shortens its step.
    """

    def __init__(self, equilibria: FpEquilibria, target: np.ndarray, settings: OptimizeSettings,
                 L, stand: losses.StandTarget | None):
        self.equilibria = equilibria
        self.target = target
        self.settings = settings
        self.L = L
        """Element-graph Laplacian (Z, Z) of the smoothness term."""
        self.stand = stand
        self._cache = None

    def __call__(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        if self._cache is not None and np.array_equal(self._cache[0], p):
            return self._cache[1], self._cache[2]
        state = self.equilibria.at(p)
        if not state.result.converged:
            self.equilibria.failed += 1
            return np.inf, np.zeros_like(p)
        J, dx, dm, reg_grad = self._losses(state)
        try:
            adjoint = adjoint_solve(self.equilibria.solver, state.problem, state.result.x, dx)
        except NotPositiveDefinite:   # an unstable equilibrium: reject this Fp
            self.equilibria.failed += 1
            return np.inf, np.zeros_like(p)
        dR = rest_matrix_sensitivity(state.problem, state.result.x, adjoint, dm)
        DmT = np.swapaxes(self.equilibria.Dm, 1, 2)
        g = fp.matrix_gradient_to_params(dR @ DmT) + self.settings.w_reg * reg_grad
        self._cache = (p.copy(), J, g)
        return J, g

    def _losses(self, state: FpState):
        """(J, dJ/dx (N, 3), dJ/dm (Z,) of the element masses or None, the smoothness
        gradient (Z, 6))."""
        s, x = self.settings, state.result.x
        J, dx, dm = 0.0, np.zeros_like(x), None
        if s.task in ("match", "both"):
            val, d, _ = losses.match_loss(x, self.target)
            J, dx = s.w_match * val, dx + s.w_match * d
        reg, reg_grad = fp.smoothness(self.L, state.p - fp.identity_params(len(state.p)))
        J = J + s.w_reg * reg
        if self.stand is not None:
            val, d, m = losses.stand_loss(x, state.problem.mesh.tets, state.problem.element_masses,
                                          self.stand)
            J, dx, dm = J + s.w_stand * val, dx + s.w_stand * d, s.w_stand * m
        return J, dx, dm, reg_grad
