"""The optimize stage as one function: goal shape, rest shape, verification, status.

Method ``inverse`` (the default):

* match: the goal is the target T; its rest shape by inverse statics
  (:func:`physcomp.inverse.realize.realize`, the Fp optimization only where that does not
  converge).
* both: the goal is T where T stands with the safe margin by both verdicts, else the nearest
  standing deformation T' of T (:func:`physcomp.inverse.standing.nearest_standing`, or the
  baseline's own static shape where that stands and is nearer); candidates are realized in
  order of least change until one's verified static shape stands.  A carved candidate
  ('carve', 'carve+lean', ...: physcomp.inverse.carve) is realized on its carved body
  (:meth:`Stage.carved`), and the result's mesh is that body.
* stand: the same search from the baseline's static shape (sag allowed); the baseline itself
  where it stands.

Where no candidate stands, the best matching result is returned and the status says why; a
result that would be worse than the baseline (farther from the target and no better at
standing) is dropped for the baseline.  Method ``fp`` is the paper's: the Fp optimization with
the standing penalty (:mod:`physcomp.inverse.fp_stage`), then the refinement.

``optimize_status`` (summary): converged (the verified static shape is the goal and, for the
standing tasks, stands with the safe margin), thin (it stands by both verdicts, but below the
safe margin, and no lever within the allowed change does better), stalled (the rest-shape
search stopped without reaching its goal: no step made progress), budget (it ran out of
iterations or time), dropped (its result was worse than the baseline, which is returned
instead), cannot_stand (a standing task, and no shape within the allowed change stands: the
best matching result is returned).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.linsolve import blas_threads
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.inverse import levers, paper
from physcomp.inverse.carve import Carving
from physcomp.inverse.outcome import Baseline, Outcome
from physcomp.inverse.realize import Realized, Stage, realize, rest_verdicts
from physcomp.inverse.rest_shape import rms
from physcomp.inverse.scene_rule import SceneRule
from physcomp.inverse.settings import OptimizeSettings
from physcomp.inverse.standing import (Candidate, StandContext, StandingChoice, StandingVerdicts,
                                       nearest_standing, within)
from physcomp.inverse.summary import summarize
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.change import hausdorff


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """Everything the optimize stage produced (arrays in metres, SI)."""

    X_rest: np.ndarray
    """Final rest shape (N, 3): to fabricate or simulate stress-free."""
    x_static: np.ndarray
    """Its verified stress-free static equilibrium (N, 3): what the user gets."""
    goal: np.ndarray
    """The shape the rest shape was made for (N, 3): the target, or its standing deformation."""
    p: np.ndarray | None = None
    """Fp parameters (Z, 6) where the Fp stage ran."""
    x_fp: np.ndarray | None = None
    """Static equilibrium under that Fp (N, 3)."""
    history: list = field(default_factory=list)
    """Fp iteration rows."""
    refine_history: list = field(default_factory=list)
    """Rest-position refinement rows (with their method)."""
    summary: dict = field(default_factory=dict)
    mesh: TetMesh | None = None
    """The rest shape's connectivity and initial vertices: the input mesh, or the carved
    body (physcomp.inverse.carve), whose vertices X_rest, x_static and goal give."""
    carving: Carving | None = None
    """The carving of the result (None: not carved)."""


def optimize_rest_shape(mesh: TetMesh, material: Material, scene: Scene,
                        settings: OptimizeSettings = OptimizeSettings(),
                        solver: SolverSettings = SolverSettings(), *,
                        target: np.ndarray | None = None, baseline: StaticResult | None = None,
                        progress: Callable[[dict], None] | None = None) -> OptimizeResult:
    """The rest shape of ``mesh`` (its vertices X_init) whose static equilibrium under the
    ``scene`` (built on the rest shape, as the evaluation builds it) is the goal of the
    task: the target (default: the mesh itself, the reconstruction as depicted), or the shape
    nearest to it that stands (module docstring).  ``baseline``: the static solve of X_init
    under that scene where it is already known (the material rule made it); ``progress`` is
    called with every Fp history row.
    """
    with blas_threads(solver.blas_threads):
        T = mesh.vertices if target is None else np.asarray(target, dtype=np.float64)
        t0 = time.perf_counter()
        stage = Stage(mesh, material, scene, settings, solver,
                      SceneRule(mesh, material, scene, solver, t0 + settings.max_seconds), T, t0)
        base = Baseline(stage, baseline)
        if settings.method == "fp":
            out = paper.optimize(stage, base, progress)
        elif settings.task == "match":
            out = match(stage, base, progress)
        else:
            out = stand(stage, base, progress)
        out = never_worse(stage, base, out)
        if settings.solve_baseline:
            base.get()
        r = out.final
        fp = r.fp
        return OptimizeResult(X_rest=r.X, x_static=r.x, goal=r.goal,
                              p=fp.state.p if fp else None, x_fp=fp.state.result.x if fp else None,
                              history=fp.history if fp else [], refine_history=r.history,
                              summary=summarize(stage, base.result, out),
                              mesh=out.where(stage).mesh,
                              carving=out.chosen.deformation.carving if out.chosen else None)


def never_worse(stage: Stage, base: Baseline, out: Outcome) -> Outcome:
    """``out``, or the baseline ('dropped') where the result lands farther from the target
    than the baseline does (resting: where each comes to rest on the floor from its rest
    shape, as the evaluate stage solves them) and stands no better (rank: stands with the
    safe margin, stands, topples)."""
    r, where = out.final, out.where(stage)
    ours = rms(r.x, where.target)
    if r.method == "baseline" or ours <= stage.settings.verify_rms_tol * stage.size:
        return out
    baseline = rms(base.landing(), stage.target)
    if ours <= baseline:
        return out
    safe = stage.settings.stand.safe_margin * stage.size
    rank = lambda v: int(v.stands(0.0)) + int(v.stands(safe))  # noqa: E731
    if rank(rest_verdicts(where, r.X, r.x)) > rank(base.verdicts()):
        return out
    kept = dataclasses.replace(base.realized(), fp=r.fp)      # what the Fp stage did, if it ran
    return Outcome(kept, "dropped", f"{out.reason}; that result lands farther from the target "
                   f"than the baseline ({ours:.3g} m RMS against {baseline:.3g} m) and stands no "
                   "better: the baseline is returned", None,
                   out.search, out.attempts)


def match(stage: Stage, base: Baseline, progress) -> Outcome:
    """The rest shape for the target (:func:`never_worse` then drops it for the baseline
    where it ends farther from the target)."""
    r = realize(stage, stage.target, progress, fp=base.holds)
    if r.converged:
        return Outcome(r, "converged", "the verified static shape is the goal")
    return Outcome(r, "budget" if r.out_of_budget else "stalled", f"the verified static shape is "
                   f"{rms(r.x, r.goal):.3g} m RMS from the goal: {r.message}")


def stand(stage: Stage, base: Baseline, progress) -> Outcome:
    """Tasks both and stand: the nearest standing goal, realized (module docstring)."""
    S = stage.target if stage.settings.task == "both" else base.get().x
    with stage.timed("levers"):
        ctx = StandContext(stage.mesh, S, stage.material, stage.scene, stage.settings.stand,
                           stage.solver, stage.target)
        search = nearest_standing(ctx)
        feasible = list(search.feasible)
        if stage.settings.task == "both" and search.tried[0] not in feasible:
            feasible = _with_baseline(ctx, base, feasible)
    attempts, thin, safe = [], None, stage.settings.stand.safe_margin * stage.size
    for cand in feasible:
        if stage.out_of_time():
            attempts.append("time budget reached before the next candidate")
            break
        where = stage.carved(cand.deformation.carving.mesh) if cand.deformation.carving \
            else stage
        try:
            r = _realize_candidate(where, base, cand, progress)
        except NotConvergedError as err:     # the next candidate may still be realized
            attempts.append(f"{cand.deformation.lever}: its rest shape was not found ({err})")
            continue
        v = rest_verdicts(where, r.X, r.x)
        how = "stands as it is" if cand.deformation.lever == "none" else \
            f"made to stand by the lever {cand.deformation.lever}"
        carved = where if where is not stage else None
        if r.converged and v.stands(safe):
            off = _landing_off(where, v)
            status, how = ("off_goal", f"{how}, but {off}") if off else ("converged", how)
            return Outcome(r, status, f"{how}: margin {v.margin:.3g} m, rigid-body test stands",
                           cand, search, attempts, carved)
        if r.converged and v.stands(0.0) and thin is None:   # 'converged' only at the safe margin
            thin = Outcome(r, "thin", f"{how} below the safe margin {safe:.3g} m: margin "
                           f"{v.margin:.3g} m, rigid-body test stands", cand, search, attempts,
                           carved)
        attempts.append(f"{cand.deformation.lever}: " + (
            f"its rest shape was not found ({r.message})" if not r.converged else
            f"its verified static shape does not stand (margin {v.margin:.3g} m, rigid-body "
            f"test {'stands' if v.dynamic else 'topples'})"))
    if thin is not None:
        return thin
    return _cannot_stand(stage, base, search, attempts, progress)


def _landing_off(stage: Stage, v: StandingVerdicts) -> str:
    """Resting: why the resting equilibrium the verdicts come from lands off the target
    (farther than the allowed change: symmetric Hausdorff distance of the boundaries), or
    "".  The rest shape is made in the holding model, whose floor vertices the resting solve
    may release (they pull) and the body then tilts (the bunny of the shared meshes at 5e4:
    3.1 degrees)."""
    if v.x is None:
        return ""
    allowed = stage.settings.stand.max_change * stage.size
    off = hausdorff(stage.target, v.x, stage.mesh.boundary_faces())
    return (f"its resting equilibrium lands {off:.3g} m from the target (more than the allowed "
            f"{allowed:.3g} m)" if off > allowed else "")


def _with_baseline(ctx: StandContext, base: Baseline, feasible: list) -> list:
    """The candidates with the baseline's own static shape among them, where it stands with
    the safe margin within the allowed change, in order of change."""
    x = base.get().x
    v = base.verdicts()
    dist = float(np.sqrt(((x - ctx.S) ** 2).sum(axis=1)).max())
    cand = Candidate(levers.Deformation("baseline", x, True), v, rms(x, ctx.S), dist)
    if not (v.stands(ctx.safe) and within(ctx, cand)):
        return feasible
    return sorted(feasible + [cand], key=lambda c: c.change_rms_m)


def _realize_candidate(stage: Stage, base: Baseline, cand: Candidate, progress) -> Realized:
    """X for the candidate's shape: the baseline itself for the baseline's own static shape
    (or task stand's unchanged one), else inverse statics (in ``stage``: a carved body's for
    the carved candidates, which keep the target, so start from their goal)."""
    lever = cand.deformation.lever
    if cand.deformation.carving is not None:
        return realize(stage, cand.deformation.shape, progress)
    if stage.settings.task == "stand":
        if lever == "none":
            return base.realized()
        # The lever changed the baseline's static shape: start from X_init changed alike, so
        # that the rest shape found is the one nearest X_init.
        start = stage.mesh.vertices + (cand.deformation.shape - base.get().x)
        return realize(stage, cand.deformation.shape, progress, start, base.holds)
    if lever == "baseline":
        return base.realized()
    return realize(stage, cand.deformation.shape, progress, fp=base.holds)


def _cannot_stand(stage: Stage, base: Baseline, search: StandingChoice, attempts: list,
                  progress) -> Outcome:
    """No candidate stands: the best matching result (task both: the target's rest shape;
    task stand: the baseline), 'thin' where it stands below the safe margin, the baseline
    where the matching result topples and the baseline stands."""
    why = search.reason or "; ".join(attempts)
    if stage.settings.task == "stand":
        v = base.verdicts()
        status = "thin" if v.stands(0.0) else "cannot_stand"
        return Outcome(base.realized(), status, _stand_line(v, why), None, search, attempts)
    m = match(stage, base, progress)
    if m.status != "converged":
        return Outcome(m.final, m.status, m.reason + "; " + why, None, search, attempts)
    v = rest_verdicts(stage, m.final.X, m.final.x)
    if v.stands(0.0):
        return Outcome(m.final, "thin", _stand_line(v, why), None, search, attempts)
    b = base.verdicts()
    if b.stands(0.0):
        return Outcome(base.realized(), "dropped", f"the target cannot stand ({why}); the "
                       f"baseline stands (margin {b.margin:.3g} m) and is returned", None,
                       search, attempts)
    return Outcome(m.final, "cannot_stand", _stand_line(v, why), None, search, attempts)


def _stand_line(v: StandingVerdicts, why: str) -> str:
    state = ("stands below the safe margin" if v.stands(0.0) else "cannot stand")
    return (f"{state}: margin {v.margin:.3g} m, rigid-body test "
            f"{'stands' if v.dynamic else 'topples'}; {why}")
