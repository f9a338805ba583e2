"""The optimize stage as one function: Fp optimization, rest shape, refinement, verification.

1. Optimize the plastic field Fp (6 parameters per tet) so that the static equilibrium under
   gravity matches the target and/or stands: J = w_match L_match + w_stand L_stand
   + w_reg ||L6 Fp||^2, with the equilibrium solved exactly (warm-started) at every evaluation
   and the gradient by one adjoint solve.
2. Recover the rest shape X from Fp (f_int(X; Fp) = 0 without gravity).
3. Refine (match task): Gauss-Newton over the rest positions so that X taken stress-free lands
   on the target (:mod:`physcomp.inverse.rest_shape`).
4. Verify: the stress-free static shape of the final X is what the user gets (``x_final``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np

from physcomp.fem.contact import GroundContact
from physcomp.fem.elements import rest_data
from physcomp.errors import NotConvergedError, NotPositiveDefinite
from physcomp.fem.linsolve import blas_threads
from physcomp.fem.material import Material
from physcomp.metrics.standability import stand_margin, support_polygon
from physcomp.inverse import losses
from physcomp.inverse import parameters as fp
from physcomp.inverse.adjoint import adjoint_solve, rest_matrix_sensitivity
from physcomp.inverse.optimizers import OPTIMIZERS
from physcomp.inverse.rest_shape import (inverse_rest_positions, refine_rest_positions,
                                         rest_from_fp, rms)
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings
from physcomp.mesh.tetmesh import TetMesh, edge_matrices, signed_volumes


@dataclass(frozen=True)
class OptimizeSettings:
    """Rest-shape optimization settings (SPEC section 3; reference values noted)."""

    task: Literal["match", "stand", "both"] = "both"
    """match: static shape = target; stand: centre of mass over the support; both: weighted sum."""
    optimizer: Literal["lbfgs", "adam", "gd"] = "lbfgs"
    """Fp optimizer: L-BFGS (fewest equilibrium solves), Adam, or plain gradient steps (reference)."""
    max_iter: int = 100
    """Fp iteration budget (reference: 2000 for matching, 1000 for standing)."""
    max_seconds: float = 600.0
    """Wall-time budget of the Fp stage [s]."""
    gd_step: float = 0.2
    """Gradient-descent step on Fp (the reference's value)."""
    adam_lr: float = 1.0e-3
    """Adam learning rate [Fp units per step]."""
    lbfgs_memory: int = 10
    """L-BFGS history length."""
    first_step: float = 3.0e-2
    """Largest Fp entry change of the first L-BFGS step [-]."""
    max_step: float = 0.05
    """Largest Fp entry change of any L-BFGS step [-] (a trust bound: a quasi-Newton step
    that moves the rest shape far costs a long Newton solve and is usually rejected)."""
    trial_newton_cap: int = 40
    """Newton iterations allowed to the static solve of a proposed Fp; a proposal that needs
    more counts as failed and the step is shortened."""
    w_match: float = 1.0
    """Weight of the matching loss 1/2 ||x - X_target||^2 [1/m^2 scaling of J]."""
    w_stand: float = 1000.0
    """Weight of the standing loss (reference: 1000)."""
    w_reg: float = 1.0e-3
    """Weight of the Fp smoothness ||L6 Fp||^2 (reference: 1e-3)."""
    eig_floor: float = 1.0e-5
    """Lower bound of the Fp eigenvalues after every update (reference: 1e-5)."""
    move_tol: float = 1.0e-7
    """Stop when no static vertex moves more than this between iterations [m] (reference)."""
    stand_safety: float = 0.5
    """The standing term is active until the margin reaches this fraction of the support
    polygon centroid's margin [-]."""
    contact_tol: float = 1.0e-3
    """Ground-contact tolerance defining the support polygon [m] (SPEC metric 3)."""
    refine: bool = True
    """Refine the rest positions after the Fp stage (match task, or both once standing)."""
    refine_method: Literal["inverse", "gauss-newton"] = "inverse"
    """Refinement: Newton on the rest positions with the target as the equilibrium (inverse
    statics; Gauss-Newton takes over from its result when it does not converge), or only
    Gauss-Newton steps through forward solves (physcomp.inverse.rest_shape)."""
    refine_max_iter: int = 10
    """Refinement iteration budget (of each method)."""
    refine_rms_tol: float = 1.0e-9
    """Refinement stops when the stress-free static shape is this close to the target (RMS) [m]."""
    min_volume_ratio: float = 1.0e-3
    """Refinement never shrinks a rest tet below this fraction of its volume [-]."""
    refine_solve_tol: float = 1.0e-9
    """Relative residual tolerance of the refinement's static solves (tighter than the
    solver's, so the equilibrium error stays below the RMS being driven down) [-]."""
    verify_cold: bool = True
    """Judge the result by a cold static solve of the final rest shape taken stress-free
    (started from the rest shape itself, as `physcomp simulate rest.vtu` does) rather than
    by the warm-started equilibrium of the last iteration."""


@dataclass
class OptimizeResult:
    """Everything the optimize stage produced (arrays in metres, SI)."""

    p: np.ndarray
    """Optimized Fp parameters (Z, 6)."""
    x_fp: np.ndarray
    """Static equilibrium under the optimized Fp (N, 3)."""
    X_fp_rest: np.ndarray
    """Rest shape solved from Fp (N, 3) (holds residual stress)."""
    X_rest: np.ndarray
    """Final rest shape (N, 3): refined, to fabricate or simulate stress-free."""
    x_static: np.ndarray
    """Stress-free static equilibrium of X_rest (N, 3): what the user gets."""
    history: list = field(default_factory=list)
    refine_history: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


class FpObjective:
    """J(p) with its gradient, warm-starting every static solve from the previous one."""

    def __init__(self, solver: NewtonSolver, problem: StaticProblem, X_init: np.ndarray,
                 target: np.ndarray, settings: OptimizeSettings):
        self.solver = solver
        self.base = problem
        self.problem = problem
        self.settings = settings
        self.tets = problem.mesh.tets
        self.Dm = edge_matrices(X_init, self.tets)
        self.DmT = np.swapaxes(self.Dm, 1, 2)
        self.L = fp.element_laplacian(self.tets)
        self.target = target
        self.x = X_init.copy()
        self.solves = 0
        self.newton_iterations = 0
        self.failed_solves = 0
        self.stand: losses.StandTarget | None = None
        self.stand_active = settings.task in ("stand", "both")
        self.terms: dict = {}
        self.last = None
        self._cache = None

    def solve(self, p: np.ndarray):
        self.problem = self.base.with_rest(rest_data(fp.to_matrix(p) @ self.Dm))
        res = self.solver.solve(self.problem, self.x, max_iter=self.settings.trial_newton_cap
                                if self.solves else None)
        self.last = res
        self.solves += 1
        self.newton_iterations += res.iterations
        return res

    def __call__(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        if self._cache is not None and np.array_equal(self._cache[0], p):
            return self._cache[1], self._cache[2]
        s = self.settings
        res = self.solve(p)
        if not res.converged:
            self.failed_solves += 1
            return np.inf, np.zeros_like(p)
        x = res.x
        self.x = x
        terms, dx, dm = {}, np.zeros_like(x), np.zeros(len(x))
        if s.task in ("match", "both"):
            val, d, _ = losses.match_loss(x, self.target)
            terms["match"] = val
            dx += s.w_match * d
        if s.task in ("stand", "both"):
            if self.stand is None:
                self.stand = losses.stand_target(x, s.contact_tol, s.stand_safety)
            val, d, m = losses.stand_loss(x, self.problem.masses, self.stand)
            terms["stand"] = val
            if self.stand_active:
                dx += s.w_stand * d
                dm += s.w_stand * m
        reg, reg_grad = fp.smoothness(self.L, p - fp.identity_params(len(p)))
        terms["reg"] = reg
        J = (s.w_match * terms.get("match", 0.0) + s.w_reg * reg
             + (s.w_stand * terms["stand"] if self.stand_active and "stand" in terms else 0.0))
        try:
            adjoint = adjoint_solve(self.solver, self.problem, x, dx)
        except NotPositiveDefinite:  # an unstable equilibrium (K not positive definite): reject this Fp
            self.failed_solves += 1
            return np.inf, np.zeros_like(p)
        dR = rest_matrix_sensitivity(self.problem, x, adjoint, dm if np.any(dm) else None)
        g = fp.matrix_gradient_to_params(dR @ self.DmT) + s.w_reg * reg_grad
        self.terms = terms
        self._cache = (p.copy(), J, g)
        return J, g

    def stand_margin(self, x: np.ndarray) -> float:
        """Signed margin [m] of the centre of mass of x over its support polygon."""
        com = losses.center_of_mass(x, self.problem.masses)
        return stand_margin(com[:2], support_polygon(x, self.settings.contact_tol))


def optimize_rest_shape(mesh: TetMesh, material: Material, fixed: np.ndarray,
                        settings: OptimizeSettings = OptimizeSettings(),
                        solver: SolverSettings = SolverSettings(), *,
                        target: np.ndarray | None = None, gravity=(0.0, 0.0, -9.8),
                        ground: GroundContact | None = None,
                        progress: Callable[[dict], None] | None = None) -> OptimizeResult:
    """Find the rest shape whose static equilibrium matches ``target`` (default: the mesh
    itself, the reconstruction as depicted) and/or stands.  mesh.vertices is X_init.
    """
    with blas_threads(solver.blas_threads):
        return _optimize(mesh, material, fixed, settings, solver, target, gravity, ground, progress)


def _optimize(mesh, material, fixed, settings, solver, target, gravity, ground, progress):
    t0 = time.perf_counter()
    X_init = mesh.vertices
    target = X_init if target is None else np.asarray(target, dtype=np.float64)
    problem = StaticProblem.create(mesh, material, fixed, gravity=gravity, ground=ground)
    newton = NewtonSolver.for_problem(problem, solver)
    objective = FpObjective(newton, problem, X_init, target, settings)
    Z = mesh.n_tets
    project = lambda q: fp.eigenvalue_floor(q, settings.eig_floor)[0]  # noqa: E731
    p = fp.identity_params(Z)
    opt = _make_optimizer(settings, objective, project, p)
    history = []
    x_prev = None
    stop = "iteration budget reached"
    J0, g0 = objective(p)
    if not np.isfinite(J0):
        if objective.last.converged:
            raise NotConvergedError("the static equilibrium of the initial shape is not stable "
                                    "(its stiffness matrix is not positive definite)")
        raise NotConvergedError(f"the initial static solve did not converge ({objective.last.message}); "
                                "the material may be too soft to hold the shape's own weight")
    x_prev = objective.x.copy()
    history.append(_record(0, J0, g0, objective, x_prev, t0, 0.0))
    if progress:
        progress(history[-1])
    for it in range(1, settings.max_iter + 1):
        if settings.task == "stand" and not objective.stand_active:
            stop = "stands with the safe margin"
            break
        step = next(opt, None)
        if step is None:
            stop = "line search found no decrease"
            break
        p = step.p
        moved = float(np.sqrt(((objective.x - x_prev) ** 2).sum(axis=1)).max())
        x_prev = objective.x.copy()
        history.append(_record(it, step.J, step.g, objective, x_prev, t0, moved))
        if progress:
            progress(history[-1])
        _update_stand_activity(objective)
        if moved <= settings.move_tol:
            stop = f"no vertex moved more than {settings.move_tol:g} m"
            break
        if time.perf_counter() - t0 > settings.max_seconds:
            stop = "time budget reached"
            break
    fp_seconds = time.perf_counter() - t0
    x_fp = objective.x.copy()
    # Rest shape of Fp (no gravity), then its stress-free equilibrium.
    rest = rest_from_fp(newton, problem.with_rest(rest_data(fp.to_matrix(p) @ objective.Dm)), X_init)
    X_fp_rest = rest.x
    fp_rest_valid = bool(rest.converged and signed_volumes(X_fp_rest, mesh.tets).min() > 0)
    x_fp_rest_static = None      # the Fp rest shape taken stress-free, under gravity
    if fp_rest_valid:
        free = newton.solve(problem.with_rest_positions(X_fp_rest), x_fp)
        x_fp_rest_static = free.x if free.converged else None
    refine_history: list = []
    _update_stand_activity(objective)
    do_refine = settings.refine and (settings.task == "match"
                                     or (settings.task == "both" and not objective.stand_active))
    if do_refine:
        # An Fp whose rest shape cannot be solved (or inverts a tet) is dropped: the
        # refinement then starts from the initial shape itself.
        start, x_start = ((X_fp_rest, x_fp_rest_static) if x_fp_rest_static is not None
                          else (X_init, target))
        ref = _refine(newton, problem, target, start, x_start, settings)
        if not ref.history:
            raise NotConvergedError(f"rest-shape refinement failed: {ref.message}")
        X_rest, x_static, refine_history = ref.X, ref.x, ref.history
        refine_message = ref.message
        if x_fp_rest_static is not None and rms(ref.x, target) > rms(x_fp_rest_static, target):
            # The target is out of reach (e.g. too soft a material): keep the closer shape.
            X_rest, x_static = X_fp_rest, x_fp_rest_static
            refine_message = f"refinement dropped: {ref.message}, and it did not get closer"
        elif settings.task == "both" and x_fp_rest_static is not None:
            refined_margin = objective.stand_margin(ref.x)
            if refined_margin <= 0 < objective.stand_margin(x_fp_rest_static):
                # Matching the target exactly would topple what the Fp stage made stand (the
                # target itself does not stand): standing comes first.
                X_rest, x_static = X_fp_rest, x_fp_rest_static
                refine_message = (f"refinement dropped: {ref.message}, but its static shape "
                                  f"does not stand (margin {refined_margin:.3g} m)")
    else:
        if x_fp_rest_static is None:
            raise NotConvergedError("the rest shape of the optimized Fp could not be solved without "
                                    f"inverting a tet, or not taken stress-free ({rest.message}); "
                                    "lower the step or enable refinement")
        X_rest, x_static = X_fp_rest, x_fp_rest_static
        refine_message = "not refined"
    objective.problem = problem.with_rest_positions(X_rest)
    verify = None
    if settings.verify_cold:
        verify = newton.solve(objective.problem, X_rest)
        if not verify.converged:
            raise NotConvergedError(f"the stress-free static solve of the optimized rest shape did not "
                                    f"converge ({verify.message})")
        x_static = verify.x
    margin = objective.stand_margin(x_static) if objective.stand is not None else None
    summary = {
        "stop_reason": stop,
        "fp_iterations": len(history) - 1,
        "equilibrium_solves": objective.solves,
        "newton_iterations": objective.newton_iterations,
        "failed_solves": objective.failed_solves,
        "fp_seconds": fp_seconds,
        "rest_solve_converged": bool(rest.converged),
        "fp_rest_valid": fp_rest_valid,
        "fp_equilibrium_rms_m": rms(x_fp, target),
        "fp_equilibrium_max_m": float(np.sqrt(((x_fp - target) ** 2).sum(axis=1)).max()),
        "initial_rms_m": history[0]["rms_m"],
        "refine": refine_message,
        "refine_iterations": sum(h["iteration"] > 0 for h in refine_history),
        "final_rms_m": rms(x_static, target),
        "final_max_m": float(np.sqrt(((x_static - target) ** 2).sum(axis=1)).max()),
        "fp_rest_stress_free_rms_m": rms(x_fp_rest_static, target) if x_fp_rest_static is not None else None,
        "min_rest_volume_ratio": float((signed_volumes(X_rest, mesh.tets) / mesh.volumes()).min()),
        "stand_margin_m": margin,
        "verified_cold": verify is not None,
        "verify_newton_iterations": verify.iterations if verify is not None else None,
        "wall_s": time.perf_counter() - t0,
    }
    return OptimizeResult(p=p, x_fp=x_fp, X_fp_rest=X_fp_rest, X_rest=X_rest, x_static=x_static,
                          history=history, refine_history=refine_history, summary=summary)


def _refine(newton, problem, target, X, x, settings):
    """Refine the rest positions from X (static shape x): inverse statics, then Gauss-Newton
    from its end where it did not converge; the history rows carry their method."""
    kw = dict(max_iter=settings.refine_max_iter, rms_tol=settings.refine_rms_tol,
              min_volume_ratio=settings.min_volume_ratio, solve_tol=settings.refine_solve_tol)
    rows = []
    if settings.refine_method == "inverse":
        inv = inverse_rest_positions(newton, problem, target, X, **kw)
        rows = [{"method": "inverse", **h} for h in inv.history]
        if inv.converged:
            inv.history = rows
            return inv
        if inv.history and inv.history[-1]["rms_m"] < rms(x, target):
            X, x = inv.X, inv.x        # Gauss-Newton goes on from it only if it got closer
    gn = refine_rest_positions(newton, problem, target, X, x, **kw)
    gn.history = rows + [{"method": "gauss-newton", **h} for h in gn.history]
    if rows:
        gn.message = f"inverse statics: {inv.message}; gauss-newton: {gn.message}"
    return gn


def _make_optimizer(settings, objective, project, p):
    name = settings.optimizer
    if name == "gd":
        return OPTIMIZERS[name](objective, project, p, settings.gd_step)
    if name == "adam":
        return OPTIMIZERS[name](objective, project, p, settings.adam_lr)
    return OPTIMIZERS[name](objective, project, p, settings.first_step, settings.lbfgs_memory,
                            max_step=settings.max_step)


def _update_stand_activity(objective: FpObjective) -> None:
    if objective.stand is None:
        return
    margin = objective.stand_margin(objective.x)
    objective.stand_active = margin < objective.stand.safe_margin


def _record(it, J, g, objective, x, t0, moved) -> dict:
    row = {"iteration": it, "loss": float(J),
           "match": objective.terms.get("match"),
           "stand": objective.terms.get("stand"),
           "reg": objective.terms.get("reg"),
           "grad_norm": float(np.linalg.norm(g)),
           "rms_m": rms(x, objective.target),
           "max_move_m": moved,
           "equilibrium_solves": objective.solves,
           "newton_iterations": objective.newton_iterations,
           "wall_s": time.perf_counter() - t0}
    if objective.stand is not None:
        row["stand_margin_m"] = objective.stand_margin(x)
    return row

