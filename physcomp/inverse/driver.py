"""The optimize stage as one function: Fp optimization, rest shape, refinement, verification.

1. Optimize the plastic field Fp (6 parameters per tet) so that the static equilibrium under
   gravity matches the target and/or stands: J = w_match L_match + w_stand L_stand
   + w_reg ||L6 Fp||^2, with the equilibrium solved exactly (warm-started) at every evaluation
   and the gradient by one adjoint solve (:mod:`physcomp.inverse.objective`).  The standing
   term is on until the shape stands with the safe margin; when it switches, the objective and
   the optimizer are built anew (:func:`_fp_stage`).
2. Recover the rest shape X from Fp (f_int(X; Fp) = 0 without gravity: :func:`_recover_rest`).
3. Refine (match task, or both once standing): rest positions whose stress-free equilibrium
   is the target (:mod:`physcomp.inverse.rest_shape`), kept or dropped by the rules of
   :func:`_choose_rest`.
4. Verify: the stress-free static shape of the final X, solved cold, is what the user gets.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.contact import GroundContact
from physcomp.fem.linsolve import blas_threads
from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import CONTACT_TOL, GRAVITY
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.inverse import losses
from physcomp.inverse import parameters as fp
from physcomp.inverse.objective import FpEquilibria, FpObjective, FpState, fp_terms, margin
from physcomp.inverse.optimizers import make_optimizer
from physcomp.inverse.rest_shape import (RefineResult, inverse_rest_positions,
                                         refine_rest_positions, rest_from_fp, rms, tag_history)
from physcomp.inverse.settings import OptimizeSettings
from physcomp.mesh.tetmesh import TetMesh, signed_volumes


@dataclass(frozen=True, eq=False)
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


@dataclass(frozen=True, eq=False)
class _Inputs:
    """What every step of the stage reads: the problem of X_init, its solver, the target."""

    problem: StaticProblem
    solver: NewtonSolver
    target: np.ndarray
    settings: OptimizeSettings
    contact_tol: float
    """Ground-contact tolerance of the support polygon [m]."""
    t0: float


@dataclass(frozen=True, eq=False)
class _FpOutcome:
    state: FpState
    """The equilibrium under the last accepted Fp."""
    history: list
    stop: str
    seconds: float
    stand: losses.StandTarget | None
    """The standing target (tasks stand and both)."""
    standing_on: bool
    """Whether the standing term is on at the final state (it does not stand safely)."""


@dataclass(frozen=True, eq=False)
class _FpRest:
    result: StaticResult
    """The solve of f_int(X; Fp) = 0; ``result.x`` is the Fp rest shape (N, 3) [m]."""
    valid: bool
    """It converged and inverts no tet."""
    x_static: np.ndarray | None
    """Its stress-free static equilibrium under gravity, or None where it has none."""


@dataclass(frozen=True, eq=False)
class _Choice:
    X: np.ndarray
    x: np.ndarray
    history: list
    message: str


def optimize_rest_shape(mesh: TetMesh, material: Material, fixed: np.ndarray,
                        settings: OptimizeSettings = OptimizeSettings(),
                        solver: SolverSettings = SolverSettings(), *,
                        target: np.ndarray | None = None, gravity=GRAVITY,
                        ground: GroundContact | None = None, contact_tol: float = CONTACT_TOL,
                        progress: Callable[[dict], None] | None = None) -> OptimizeResult:
    """Find the rest shape whose static equilibrium matches ``target`` (default: the mesh
    itself, the reconstruction as depicted) and/or stands.  mesh.vertices is X_init; fixed
    (N,) bool; gravity (3,) [m/s^2], ground contact and ``contact_tol`` [m] (the support
    polygon's, SPEC metric 3) as in the scene (physcomp.fem.scene.Scene); ``progress`` is
    called with every Fp history row.
    """
    with blas_threads(solver.blas_threads):
        problem = StaticProblem.create(mesh, material, fixed, gravity=gravity, ground=ground)
        run = _Inputs(problem, NewtonSolver.for_problem(problem, solver),
                      mesh.vertices if target is None else np.asarray(target, dtype=np.float64),
                      settings, contact_tol, time.perf_counter())
        equilibria = FpEquilibria(run.solver, problem, settings.trial_newton_cap)
        fps = _fp_stage(run, equilibria, progress)
        fp_rest = _recover_rest(run, fps.state)
        choice = _choose_rest(run, fps, fp_rest)
        verify, x_static = _verify(run, choice)
        summary = _summary(run, equilibria, fps, fp_rest, choice, verify, x_static)
        return OptimizeResult(p=fps.state.p, x_fp=fps.state.result.x, X_fp_rest=fp_rest.result.x,
                              X_rest=choice.X, x_static=x_static, history=fps.history,
                              refine_history=choice.history, summary=summary)


def _fp_stage(run: _Inputs, equilibria: FpEquilibria, progress) -> _FpOutcome:
    """The Fp loop: optimizer steps until a stopping rule; the standing term starts on and is
    switched after every step by the margin the step reached."""
    s = run.settings
    state, stand = _initial_state(run, equilibria)
    L = fp.element_laplacian(run.problem.mesh.tets)
    project = lambda q: fp.eigenvalue_floor(q, s.eig_floor)[0]  # noqa: E731
    standing_on = stand is not None
    objective = FpObjective(equilibria, run.target, s, L, stand if standing_on else None)
    J, g = objective(state.p)
    if not np.isfinite(J):
        raise NotConvergedError("the static equilibrium of the initial shape is not stable "
                                "(its stiffness matrix is not positive definite)")
    history = [_record(run, equilibria, 0, J, g, state, stand, L, 0.0)]
    if progress:
        progress(history[-1])
    opt = make_optimizer(s, objective, project, state.p)
    stop = "iteration budget reached"
    for it in range(1, s.max_iter + 1):
        if s.task == "stand" and not standing_on:
            stop = "stands with the safe margin"
            break
        step = next(opt, None)
        if step is None:
            stop = "line search found no decrease"
            break
        previous, state = state, equilibria.at(step.p)
        moved = float(np.sqrt(((state.result.x - previous.result.x) ** 2).sum(axis=1)).max())
        history.append(_record(run, equilibria, it, step.J, step.g, state, stand, L, moved))
        if progress:
            progress(history[-1])
        if stand is not None and _needs_standing(run, state, stand) != standing_on:
            # The terms change: a new objective, and an optimizer without the old one's memory.
            standing_on = not standing_on
            objective = FpObjective(equilibria, run.target, s, L, stand if standing_on else None)
            opt = make_optimizer(s, objective, project, state.p)
        if moved <= s.move_tol:
            stop = f"no vertex moved more than {s.move_tol:g} m"
            break
        if time.perf_counter() - run.t0 > s.max_seconds:
            stop = "time budget reached"
            break
    standing_on = stand is not None and _needs_standing(run, state, stand)
    return _FpOutcome(state, history, stop, time.perf_counter() - run.t0, stand, standing_on)


def _initial_state(run: _Inputs, equilibria: FpEquilibria):
    """The equilibrium of the initial shape (Fp = I) and the standing target (tasks stand
    and both: the support polygon's centroid of that equilibrium)."""
    s = run.settings
    state = equilibria.at(fp.identity_params(run.problem.mesh.n_tets))
    if not state.result.converged:
        raise NotConvergedError(f"the initial static solve did not converge ({state.result.message}); "
                                "the material may be too soft to hold the shape's own weight")
    stand = None
    if s.task in ("stand", "both"):
        stand = losses.stand_target(state.result.x, run.contact_tol, s.stand_safety)
    return state, stand


def _needs_standing(run: _Inputs, state: FpState, stand: losses.StandTarget) -> bool:
    """Whether the standing term is on at this state: its margin is below the safe one."""
    return margin(state.problem, state.result.x, run.contact_tol) < stand.safe_margin


def _recover_rest(run: _Inputs, state: FpState) -> _FpRest:
    """The rest shape of the final Fp (no gravity, from X_init) and, where it is valid, its
    stress-free static equilibrium under gravity (warm-started from the Fp equilibrium)."""
    rest = rest_from_fp(run.solver, state.problem, run.problem.mesh.vertices)
    valid = bool(rest.converged and signed_volumes(rest.x, run.problem.mesh.tets).min() > 0)
    x_static = None
    if valid:
        free = run.solver.solve(run.problem.with_rest_positions(rest.x), state.result.x)
        x_static = free.x if free.converged else None
    return _FpRest(rest, valid, x_static)


def _choose_rest(run: _Inputs, fps: _FpOutcome, fp_rest: _FpRest) -> _Choice:
    """The final rest shape: the refined one, unless a rule keeps the Fp stage's."""
    s = run.settings
    if not (s.refine and (s.task == "match" or (s.task == "both" and not fps.standing_on))):
        if fp_rest.x_static is None:
            raise NotConvergedError("the rest shape of the optimized Fp could not be solved without "
                                    f"inverting a tet, or not taken stress-free ({fp_rest.result.message}); "
                                    "lower the step or enable refinement")
        return _Choice(fp_rest.result.x, fp_rest.x_static, [], "not refined")
    ref = _refine(run, *_refinement_start(run, fp_rest))
    if not ref.history:
        raise NotConvergedError(f"rest-shape refinement failed: {ref.message}")
    refined = _Choice(ref.X, ref.x, ref.history, ref.message)
    if fp_rest.x_static is None:
        return refined
    dropped = _Choice(fp_rest.result.x, fp_rest.x_static, ref.history, "")
    if rms(ref.x, run.target) > rms(fp_rest.x_static, run.target):
        # The target is out of reach (e.g. too soft a material): keep the closer shape.
        return _dropped(dropped, f"refinement dropped: {ref.message}, and it did not get closer")
    if s.task == "both":
        ref_margin = margin(run.problem.with_rest_positions(ref.X), ref.x, run.contact_tol)
        fp_margin = margin(run.problem.with_rest_positions(fp_rest.result.x), fp_rest.x_static,
                           run.contact_tol)
        if ref_margin <= 0 < fp_margin:
            # Matching the target exactly would topple what the Fp stage made stand (the
            # target itself does not stand): standing comes first.
            return _dropped(dropped, f"refinement dropped: {ref.message}, but its static shape "
                                     f"does not stand (margin {ref_margin:.3g} m)")
    return refined


def _dropped(choice: _Choice, message: str) -> _Choice:
    return _Choice(choice.X, choice.x, choice.history, message)


def _refinement_start(run: _Inputs, fp_rest: _FpRest) -> tuple[np.ndarray, np.ndarray]:
    """(rest shape, its static shape) the refinement starts from: the Fp rest shape, or the
    initial shape itself where the Fp rest shape cannot be solved (or inverts a tet)."""
    if fp_rest.x_static is not None:
        return fp_rest.result.x, fp_rest.x_static
    return run.problem.mesh.vertices, run.target


def _refine(run: _Inputs, X: np.ndarray, x: np.ndarray) -> RefineResult:
    """Refine the rest positions from X (static shape x): inverse statics, then Gauss-Newton
    from its end where it did not converge; the history rows carry their method."""
    s, rows = run.settings, []
    if s.refine_method == "inverse":
        inv = tag_history(inverse_rest_positions(run.solver, run.problem, run.target, X, s), "inverse")
        if inv.converged:
            return inv
        rows = inv.history
        if inv.history and inv.history[-1]["rms_m"] < rms(x, run.target):
            X, x = inv.X, inv.x        # Gauss-Newton goes on from it only if it got closer
    gn = tag_history(refine_rest_positions(run.solver, run.problem, run.target, X, x, s),
                     "gauss-newton")
    message = f"inverse statics: {inv.message}; gauss-newton: {gn.message}" if rows else gn.message
    return RefineResult(gn.X, gn.x, gn.converged, gn.iterations, rows + gn.history, message)


def _verify(run: _Inputs, choice: _Choice) -> tuple[StaticResult | None, np.ndarray]:
    """(the cold stress-free static solve of the chosen rest shape, or None when not asked;
    the static shape the user gets)."""
    if not run.settings.verify_cold:
        return None, choice.x
    verify = run.solver.solve(run.problem.with_rest_positions(choice.X), choice.X)
    if not verify.converged:
        raise NotConvergedError(f"the stress-free static solve of the optimized rest shape did not "
                                f"converge ({verify.message})")
    return verify, verify.x


def _summary(run: _Inputs, equilibria: FpEquilibria, fps: _FpOutcome, fp_rest: _FpRest,
             choice: _Choice, verify: StaticResult | None, x_static: np.ndarray) -> dict:
    """The stage's figures, JSON-safe (lengths in m, times in s)."""
    mesh, target = run.problem.mesh, run.target
    x_fp = fps.state.result.x
    final = run.problem.with_rest_positions(choice.X)
    return {
        "stop_reason": fps.stop,
        "fp_iterations": len(fps.history) - 1,
        "equilibrium_solves": equilibria.solves,
        "newton_iterations": equilibria.newton_iterations,
        "failed_solves": equilibria.failed,
        "fp_seconds": fps.seconds,
        "rest_solve_converged": bool(fp_rest.result.converged),
        "fp_rest_valid": fp_rest.valid,
        "fp_equilibrium_rms_m": rms(x_fp, target),
        "fp_equilibrium_max_m": _max_distance(x_fp, target),
        "initial_rms_m": fps.history[0]["rms_m"],
        "refine": choice.message,
        "refine_iterations": sum(h["iteration"] > 0 for h in choice.history),
        "final_rms_m": rms(x_static, target),
        "final_max_m": _max_distance(x_static, target),
        "fp_rest_stress_free_rms_m": (rms(fp_rest.x_static, target)
                                      if fp_rest.x_static is not None else None),
        "min_rest_volume_ratio": float((signed_volumes(choice.X, mesh.tets) / mesh.volumes()).min()),
        "stand_margin_m": (margin(final, x_static, run.contact_tol)
                           if fps.stand is not None else None),
        "verified_cold": verify is not None,
        "verify_newton_iterations": verify.iterations if verify is not None else None,
        "wall_s": time.perf_counter() - run.t0,
    }


def _max_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest vertex distance [m] of (N, 3) arrays."""
    return float(np.sqrt(((a - b) ** 2).sum(axis=1)).max())


def _record(run: _Inputs, equilibria: FpEquilibria, it: int, J: float, g: np.ndarray,
            state: FpState, stand: losses.StandTarget | None, L, moved: float) -> dict:
    """One row of the Fp history: loss and terms, gradient norm, distance to the target,
    the largest vertex move of the step [m], solves and time so far."""
    x = state.result.x
    terms = fp_terms(state, run.target, stand, L, run.settings)
    row = {"iteration": it, "loss": float(J),
           "match": terms.get("match"), "stand": terms.get("stand"), "reg": terms.get("reg"),
           "grad_norm": float(np.linalg.norm(g)),
           "rms_m": rms(x, run.target),
           "max_move_m": moved,
           "equilibrium_solves": equilibria.solves,
           "newton_iterations": equilibria.newton_iterations,
           "wall_s": time.perf_counter() - run.t0}
    if stand is not None:
        row["stand_margin_m"] = margin(state.problem, x, run.contact_tol)
    return row
