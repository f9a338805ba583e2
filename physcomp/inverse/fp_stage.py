"""The paper's method: L-BFGS (or Adam, gradient descent) on the plastic field Fp.

J(p) = w_match L_match + w_stand L_stand + w_reg ||L6 (p - I)||^2 with the equilibrium solved
exactly (warm-started) at every evaluation and the gradient from one adjoint solve
(:mod:`physcomp.inverse.objective`).  The standing term is an exterior penalty of the margin
constraint (:func:`physcomp.inverse.losses.stand_loss`): it is zero once the centre of mass
is safely inside, so no term is ever switched on or off and the optimizer keeps one function
(a switched term chattered: every flip restarted L-BFGS).  A line search that finds no
decrease restarts the optimizer from the last iterate with ten times shorter first and largest
steps, ``lbfgs_restarts`` times, before the stage gives up as stalled.  The rest shape of the
final Fp is solved without gravity (:func:`fp_rest`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import StaticResult
from physcomp.inverse import losses
from physcomp.inverse import parameters as fp
from physcomp.inverse.objective import FpEquilibria, FpObjective, FpState, fp_terms, margin
from physcomp.inverse.optimizers import Step, make_optimizer
from physcomp.inverse.rest_shape import rest_from_fp, rms
from physcomp.inverse.settings import OptimizeSettings
from physcomp.mesh.tetmesh import signed_volumes


@dataclass(frozen=True, eq=False)
class FpOutcome:
    """The end of the Fp stage."""

    state: FpState
    """The equilibrium under the last accepted Fp."""
    history: list
    stop: str
    """Why it stopped (one line)."""
    status: str
    """'converged' (a stopping rule of its own), 'stalled' (no decrease after the restarts)
    or 'budget' (iterations or time)."""
    restarts: int
    equilibria: FpEquilibria
    seconds: float


@dataclass(frozen=True, eq=False)
class FpRest:
    result: StaticResult
    """The solve of f_int(X; Fp) = 0; ``result.x`` is the Fp rest shape (N, 3) [m]."""
    valid: bool
    """It converged and inverts no tet."""


@dataclass(frozen=True, eq=False)
class FpTask:
    """What the Fp stage optimizes: the problem of X_init (its vertices, Fp = I), its solver,
    the target (N, 3) [m], the standing penalty (None: off), the settings and the deadline."""

    solver: NewtonSolver
    problem: StaticProblem
    target: np.ndarray
    stand: losses.StandTarget | None
    settings: OptimizeSettings
    deadline: float
    """time.perf_counter() value after which the stage stops [s]."""
    contact_tol: float


def fp_optimize(task: FpTask, initial: StaticResult | None = None,
                progress: Callable[[dict], None] | None = None) -> FpOutcome:
    """The Fp loop until a stopping rule (module docstring); ``initial`` is the equilibrium
    of Fp = I when it is already known (the baseline solve)."""
    s, t0 = task.settings, time.perf_counter()
    equilibria = FpEquilibria(task.solver, task.problem, s.trial_newton_cap)
    p0 = fp.identity_params(task.problem.mesh.n_tets)
    if initial is not None:
        equilibria.seed(p0, initial)
    state = equilibria.at(p0)
    if not state.result.converged:
        raise NotConvergedError(f"the initial static solve did not converge "
                                f"({state.result.message})")
    L = fp.element_laplacian(task.problem.mesh.tets)
    objective = FpObjective(equilibria, task.target, s, L, task.stand)
    J, g = objective(state.p)
    if not np.isfinite(J):
        raise NotConvergedError("the static equilibrium of the initial shape is not stable "
                                "(its stiffness matrix is not positive definite)")
    history = [_record(task, equilibria, 0, Step(state.p, J, g, 1), state, L, 0.0, t0)]
    if progress:
        progress(history[-1])
    stepper = _Stepper(task, objective, state.p)
    stop, status = "iteration budget reached", "budget"
    for it in range(1, s.max_iter + 1):
        if s.task == "stand" and task.stand is not None and _stands(task, state):
            stop, status = "stands with the safe margin", "converged"
            break
        step = stepper.next(state.p)
        if step is None:
            stop, status = f"line search found no decrease ({stepper.restarts} restarts)", "stalled"
            break
        previous, state = state, equilibria.at(step.p)
        moved = float(np.sqrt(((state.result.x - previous.result.x) ** 2).sum(axis=1)).max())
        history.append(_record(task, equilibria, it, step, state, L, moved, t0))
        if progress:
            progress(history[-1])
        if moved <= s.move_tol:
            stop, status = f"no vertex moved more than {s.move_tol:g} m", "converged"
            break
        if time.perf_counter() > task.deadline:
            stop = "time budget reached"
            break
    return FpOutcome(state, history, stop, status, stepper.restarts, equilibria,
                     time.perf_counter() - t0)


class _Stepper:
    """The optimizer's steps; when it ends (its line search found no decrease) it is built
    anew from the last iterate with ten times shorter steps, ``lbfgs_restarts`` times."""

    def __init__(self, task: FpTask, objective: FpObjective, p: np.ndarray):
        self.task, self.objective, self.settings = task, objective, task.settings
        self.restarts = 0
        self.opt = make_optimizer(self.settings, objective, self._project, p)

    def _project(self, q: np.ndarray) -> np.ndarray:
        return fp.eigenvalue_floor(q, self.settings.eig_floor)[0]

    def next(self, p: np.ndarray):
        step = next(self.opt, None)
        while step is None and self.restarts < self.settings.lbfgs_restarts:
            self.restarts += 1
            s = self.settings
            self.settings = dataclasses.replace(s, first_step=0.1 * s.first_step,
                                                max_step=0.1 * s.max_step, gd_step=0.1 * s.gd_step,
                                                adam_lr=0.1 * s.adam_lr)
            self.opt = make_optimizer(self.settings, self.objective, self._project, p)
            step = next(self.opt, None)
        return step


def _stands(task: FpTask, state: FpState) -> bool:
    return margin(state.problem, state.result.x, task.contact_tol) >= task.stand.safe_margin


def fp_rest(task: FpTask, state: FpState) -> FpRest:
    """The rest shape of the final Fp: f_int(X; Fp) = 0 without gravity, from X_init."""
    rest = rest_from_fp(task.solver, state.problem, task.problem.mesh.vertices)
    valid = bool(rest.converged and signed_volumes(rest.x, task.problem.mesh.tets).min() > 0)
    return FpRest(rest, valid)


def _record(task: FpTask, equilibria: FpEquilibria, it: int, step: Step, state: FpState, L,
            moved: float, t0: float) -> dict:
    """One row of the Fp history: loss and terms, gradient norm, distance to the target,
    the largest vertex move of the step [m], solves and time so far."""
    x = state.result.x
    terms = fp_terms(state, task.target, task.stand, L, task.settings)
    row = {"iteration": it, "loss": float(step.J),
           "match": terms.get("match"), "stand": terms.get("stand"), "reg": terms.get("reg"),
           "grad_norm": float(np.linalg.norm(step.g)),
           "rms_m": rms(x, task.target),
           "max_move_m": moved,
           "equilibrium_solves": equilibria.solves,
           "newton_iterations": equilibria.newton_iterations,
           "wall_s": time.perf_counter() - t0}
    if task.stand is not None:
        row["stand_margin_m"] = margin(state.problem, x, task.contact_tol)
    return row
