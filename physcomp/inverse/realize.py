"""From a goal shape G (N, 3) to the rest shape whose stress-free static equilibrium is G.

1. Inverse statics (:func:`physcomp.inverse.rest_shape.inverse_rest_positions`) from X = G,
   under the scene built on the rest shape as the evaluate stage builds it
   (:class:`~physcomp.inverse.scene_rule.SceneRule`); where the scene built on the result is
   not the one it was solved with (the attachment band gained or lost a vertex), solved again
   with that one, at most ``scene_rounds`` times.  Converges in 2-5 Newton steps where it does.
2. Where it does not (its confirmed static shape farther than ``verify_rms_tol`` of the size
   from G: :func:`_within_verification`): Gauss-Newton steps through forward solves from its
   end, and then the paper's Fp optimization towards G (:mod:`physcomp.inverse.fp_stage`)
   followed by the same refinement from the Fp rest shape, within the stage's iteration and
   time budgets; the closest of these is kept.
3. Verification: the rest shape simulated stress-free from itself (cold), under the scene
   built on it, as ``physcomp simulate rest.vtu`` and the evaluate stage do.
4. Resting: the holding model's active set over the goal's floor vertices (:func:`realize`),
   its designs judged by where they come to rest on the floor, solved as the evaluate stage
   solves them (:func:`rest_verdicts`), and the one kept moved against where it lands
   (:func:`_settled`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from physcomp.errors import NotConvergedError
from physcomp.fem.material import Material
from physcomp.fem.resting import element_masses, pull_force, reactions
from physcomp.fem.scene import MIN_FLOOR, Scene, floor_vertices
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.inverse.fp_stage import FpOutcome, FpTask, fp_optimize, fp_rest
from physcomp.inverse.rest_shape import (RefineResult, inverse_rest_positions,
                                         refine_rest_positions, rms, tag_history)
from physcomp.inverse.scene_rule import SceneRule
from physcomp.inverse.settings import OptimizeSettings
from physcomp.inverse.standing import StandingVerdicts, resting_verdict, standing_verdicts
from physcomp.mesh.tetmesh import TetMesh, signed_volumes
from physcomp.metrics.stand import tet_masses


@dataclass(frozen=True, eq=False)
class Stage:
    """The inputs every step of the optimize stage reads, and its stopwatch."""

    mesh: TetMesh
    """The initial rest shape X_init (its vertices) and the connectivity."""
    material: Material
    scene: Scene
    settings: OptimizeSettings
    solver: SolverSettings
    rule: SceneRule
    target: np.ndarray
    """The target T (N, 3) [m]."""
    t0: float
    timings: dict = field(default_factory=dict)
    """Wall seconds spent per part ('baseline', 'levers', 'inverse', 'fp', 'verify')."""
    cpu_timings: dict = field(default_factory=dict)
    """CPU seconds (this process) per part."""
    memo: dict = field(default_factory=dict, repr=False)
    """:func:`realize`'s and :func:`rest_verdicts`' results in this stage, by their inputs
    (the arrays' digests): the lever search, its fallbacks and the summary ask for the same
    goals' rest shapes and the same rest shapes' verdicts."""

    @property
    def size(self) -> float:
        """Longest side of the target's bounding box [m]."""
        return float(np.ptp(self.target, axis=0).max())

    @property
    def deadline(self) -> float:
        return self.t0 + self.settings.max_seconds

    def out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline

    def carved(self, mesh: TetMesh) -> "Stage":
        """The stage of a carved body (physcomp.inverse.carve): its mesh, its scene rule, the
        target on its vertices; the same settings, clock and timings."""
        rule = SceneRule(mesh, self.material, self.scene, self.solver, self.deadline)
        return Stage(mesh, self.material, self.scene, self.settings, self.solver, rule,
                     mesh.vertices, self.t0, self.timings, self.cpu_timings)

    @contextmanager
    def timed(self, part: str):
        """Add the wall and CPU time of the block to ``part``."""
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.timings[part] = self.timings.get(part, 0.0) + time.perf_counter() - wall
            self.cpu_timings[part] = self.cpu_timings.get(part, 0.0) + time.process_time() - cpu


@dataclass(frozen=True, eq=False)
class Realized:
    """A rest shape for a goal, verified."""

    goal: np.ndarray
    """G (N, 3) [m]."""
    X: np.ndarray
    """The rest shape (N, 3) [m]."""
    x: np.ndarray
    """Its verified static shape (N, 3) [m]; resting, of a design that does not land on G
    from its rest shape, where it lands (:func:`_settled`)."""
    converged: bool
    """Its verified static shape in the scene it was made in (resting: the holding model)
    lies within ``verify_rms_tol`` of the size of G (RMS): a rest shape for G was found."""
    method: str
    """What found X: 'inverse statics', 'gauss-newton', 'fp', or 'baseline' (X = X_init)."""
    message: str
    """How the rest-shape search ended (one line)."""
    verify: StaticResult | None = None
    """The cold verification solve (None: not verified cold)."""
    history: list = field(default_factory=list)
    """The refinement's rows (with their method)."""
    fp: FpOutcome | None = None
    """The Fp stage, where it ran."""
    scene_rounds: int = 0
    inverse_iterations: int = 0
    out_of_budget: bool = False
    """It stopped short on an iteration or time budget (not for want of a step that helps)."""


def realize(stage: Stage, goal: np.ndarray, progress: Callable[[dict], None] | None = None,
            start: np.ndarray | None = None, fp: Callable[[], bool] = lambda: True) -> Realized:
    """The rest shape whose stress-free static equilibrium is ``goal`` (module docstring),
    inverse statics started from ``start`` (N, 3) (default: the goal itself).  A static shape
    can have more than one stress-free rest shape where the sag is large (wheat_spike at E
    5e4 sags 8 % of its size): the start picks the one near it.  ``fp()``: whether the Fp
    fallback may run where inverse statics does not converge (asked only then).

    Resting: the goal's floor vertices are held (physcomp.fem.scene.floor_vertices), and
    their reactions at the goal checked: where some pull (the goal would need the floor to
    pull it down), they are let go and the goal is realized again on the others, so that the
    rest shape's own resting equilibrium, which the evaluation finds, has the goal's
    contacts.  Where no rest shape is found on fewer vertices (or fewer than three would be
    left), its message says why (:func:`_fewer`).  Of the designs of these rounds, the one
    whose resting equilibrium on the floor (the evaluation's model, from its rest shape)
    lands closest to the goal is returned (:func:`_closest_landing`): a design on fewer
    vertices can land farther than one whose floor pulls (its rest shape dips below the
    floor where it was let go, and the floor pushes it there).  Realized once per stage and
    input (:attr:`Stage.memo`)."""
    key = ("realize", _digest(goal), None if start is None else _digest(start), fp)
    if key not in stage.memo:
        stage.memo[key] = _realize(stage, goal, progress, start, fp)
    return stage.memo[key]


def _realize(stage: Stage, goal: np.ndarray, progress, start: np.ndarray | None,
             fp: Callable[[], bool]) -> Realized:
    if stage.scene.glued:
        return _realize_held(stage, goal, progress, start, None, fp)
    floor = floor_vertices(goal, stage.scene)
    pull = pull_force(element_masses(goal, stage.mesh.tets, stage.material.rho), stage.scene)
    designs: list[tuple[int, Realized]] = []     # (floor vertices held, design) per round
    for _ in range(stage.scene.active_set_rounds):
        r = _realize_held(stage, goal, progress, start, floor, fp)
        if not r.converged:       # on fewer floor vertices no rest shape
            if not designs:
                return r
            n, last = designs[-1]
            designs[-1] = n, dataclasses.replace(
                last, message=f"{last.message}; {_fewer(r, goal, floor, held_floor)}")
            break
        held_floor = floor
        pulling = floor & (_floor_reactions(stage, r.X, goal, floor) < -pull)
        if not pulling.any():
            designs.append((int(floor.sum()), r))
            break
        designs.append((int(floor.sum()), dataclasses.replace(r, message=(
            f"{r.message}; the floor pulls {int(pulling.sum())} of its {int(floor.sum())} "
            "floor vertices down"))))
        if (floor & ~pulling).sum() < MIN_FLOOR:
            break
        floor = floor & ~pulling
    return _closest_landing(stage, goal, designs)


def _closest_landing(stage: Stage, goal: np.ndarray,
                     designs: list[tuple[int, Realized]]) -> Realized:
    """Of the designs (floor vertices held, design) of the rounds of :func:`realize`, the
    one whose resting equilibrium on the floor, solved from its rest shape as the evaluation
    solves it (physcomp.fem.resting.rest_on_floor), lands closest to the goal (N, 3) [m]
    (RMS), settled (:func:`_settled`); its message says where each lands.  The last round's
    design comes first: where it lands on the goal (within ``verify_rms_tol`` of the size) it
    is kept as it is and the others are not solved (the shared armadillo: 7 rounds, the last
    lands 4.5e-7 m off)."""
    last = designs[-1][1]
    if _landing(stage, last.X, goal) <= stage.settings.verify_rms_tol * stage.size:
        return last
    if len(designs) == 1:
        return _settled(stage, goal, last)
    gaps = [_landing(stage, r.X, goal) for _, r in designs]
    k = int(np.argmin(gaps))
    n, r = designs[k]
    landed = ", ".join(f"{g:.3g} m held on {m}" for (m, _), g in zip(designs, gaps))
    return _settled(stage, goal, dataclasses.replace(r, message=(
        f"{r.message}; resting on the floor the designs land {landed} (RMS from the goal): "
        f"the one held on {n} kept")))


def _settled(stage: Stage, goal: np.ndarray, r: Realized) -> Realized:
    """The design r moved against where it comes to rest: X <- X - (x_rest(X) - G), where
    x_rest is its resting equilibrium (:func:`_landing_shape`), for at most
    ``landing_rounds`` rounds while the landing's RMS distance from the goal G (N, 3) falls.
    The holding model makes the goal an equilibrium with its floor vertices held; resting,
    the floor lets go of those it would pull, and the body lands off (tilted: the shared
    bunny at 5e4, 3.1 degrees).  The step is first taken with the goal's floor vertices kept
    at the goal's height: a vertex that lifts off because the floor would have to pull it
    cannot be brought down by lowering it in the rest shape (it would become the lowest point
    and lift the body instead: without this the carved bent column and the embedded leaning
    figure stall 18 and 14 um up); where that does not lower the error, the whole step (which
    also turns the sole: the bunny's tilt).  Steps that shrink a tet below
    ``min_volume_ratio`` are not taken.  The design returned has its resting equilibrium as
    its x: where it lands is what the never-worse check and the summary compare with the
    baseline's."""
    s, tol = stage.settings, stage.settings.verify_rms_tol * stage.size
    X, x = r.X, _landing_shape(stage, r.X)
    if x is None:
        return r
    floor = floor_vertices(goal, stage.scene)
    volumes = signed_volumes(X, stage.mesh.tets)
    first = gap = rms(x, goal)
    rounds = 0
    while rounds < s.landing_rounds and gap > tol and not stage.out_of_time():
        whole = X - (x - goal)
        kept = whole.copy()
        kept[floor, 2] = goal[floor, 2]
        step = None
        for Xn in (kept, whole):
            if np.any(signed_volumes(Xn, stage.mesh.tets) <= s.min_volume_ratio * volumes):
                continue
            xn = _landing_shape(stage, Xn)
            if xn is not None and rms(xn, goal) < gap:
                step = Xn, xn
                break
        if step is None:
            break
        (X, x), rounds = step, rounds + 1
        gap = rms(x, goal)
    if rounds == 0:
        return dataclasses.replace(r, x=x)
    return dataclasses.replace(r, X=X, x=x, message=(
        f"{r.message}; moved against its landing {rounds} time(s): it lands {first:.3g} -> "
        f"{gap:.3g} m RMS from the goal"))


def _landing(stage: Stage, X: np.ndarray, goal: np.ndarray) -> float:
    """RMS distance [m] from the goal (N, 3) of the resting equilibrium of the rest shape X
    (N, 3), the one its verdicts are of (inf where it has none)."""
    x = _landing_shape(stage, X)
    return rms(x, goal) if x is not None else float("inf")


def _landing_shape(stage: Stage, X: np.ndarray) -> np.ndarray | None:
    """The resting equilibrium (N, 3) [m] of the rest shape X (N, 3) (None: it has none)."""
    return rest_verdicts(stage, X, None).x


def rest_verdicts(stage: Stage, X: np.ndarray, x: np.ndarray | None) -> StandingVerdicts:
    """Both standing verdicts of the rest shape X (N, 3) [m]: resting, those of the evaluate
    stage (its own resting equilibrium from X, :func:`~physcomp.inverse.standing.resting_verdict`);
    glued, of its static shape x (N, 3) (support band, masses of X).  Solved once per stage
    and input (:attr:`Stage.memo`)."""
    key = ("verdicts", _digest(X), _digest(x) if stage.scene.glued else None)
    if key not in stage.memo:
        stage.memo[key] = _rest_verdicts(stage, X, x)
    return stage.memo[key]


def _digest(a: np.ndarray) -> bytes:
    return hashlib.blake2b(np.ascontiguousarray(a, dtype=np.float64).tobytes(),
                           digest_size=16).digest()


def _rest_verdicts(stage: Stage, X: np.ndarray, x: np.ndarray | None) -> StandingVerdicts:
    if not stage.scene.glued:
        return resting_verdict(stage.mesh.with_vertices(X), stage.material, stage.scene,
                               stage.solver, stage.settings.stand, stage.target)
    masses = tet_masses(X, stage.mesh.tets, stage.material.rho)
    return standing_verdicts(x, stage.mesh.tets, masses, stage.settings.stand,
                             stage.scene.contact_tol, stage.scene.gravity)


def _fewer(r: Realized, goal: np.ndarray, floor: np.ndarray, before: np.ndarray) -> str:
    """Why the goal (N, 3) [m] realized on the floor vertices ``floor`` (N,) bool, those of
    ``before`` that push, is no design: its rest shape dips below the floor at vertices let go
    (the body tipping about the vertices held must have them sunk to bring them down to the
    floor; put on a table it rests on them instead), or its static shape lands off the goal."""
    let_go = before & ~floor
    dip = goal[floor, 2].min() - r.X[let_go, 2]
    head = f"realized on the {int(floor.sum())} that push"
    if np.any(dip > 0):
        return (f"{head}, its rest shape dips {float(dip.max()):.3g} m below the floor at "
                f"{int((dip > 0).sum())} of the {int(let_go.sum())} let go")
    return f"{head}, its static shape lands {rms(r.x, goal):.3g} m RMS from the goal"


def _realize_held(stage: Stage, goal: np.ndarray, progress, start: np.ndarray | None,
                  floor: np.ndarray | None, fp: Callable[[], bool]) -> Realized:
    """:func:`realize` with the floor vertices ``floor`` (N,) bool held (None: the scene's
    own attachment)."""
    with stage.rule.holding_floor(floor):
        with stage.timed("inverse"):
            ref, method, rounds = refine(stage, goal, goal.copy() if start is None else start)
        inverse_its = sum(h.get("method") == "inverse" and h["iteration"] > 0
                          for h in ref.history)
        fp_out = None
        if (not ref.converged and stage.settings.max_iter > 0 and not stage.out_of_time()
                and fp()):
            fp_ref, fp_out = _fp_fallback(stage, goal, progress)
            if fp_ref is not None and _closer(fp_ref, ref, goal):
                ref, method = fp_ref, "fp"
        if not ref.history:
            raise NotConvergedError(f"no rest shape was found for the goal shape: {ref.message}")
        return _verified(stage, goal, ref, method, fp_out, rounds, inverse_its)


def _floor_reactions(stage: Stage, X: np.ndarray, goal: np.ndarray,
                     floor: np.ndarray) -> np.ndarray:
    """Normal reactions (N,) [N] of the held floor vertices at the goal (N, 3) [m] under the
    rest shape X (N, 3): +z pushes up (physcomp.fem.resting.reactions)."""
    with stage.rule.holding_floor(floor):
        problem = stage.rule.problem(X)
    return np.where(floor, reactions(problem, goal)[:, 2], 0.0)


def _closer(a: RefineResult, b: RefineResult, goal: np.ndarray) -> bool:
    """Whether a's static shape is closer to the goal than b's (one without a history has
    none: a refinement that failed at its start reports the goal itself as its x)."""
    return bool(a.history) and (not b.history or rms(a.x, goal) < rms(b.x, goal))


def refine(stage: Stage, goal: np.ndarray, X: np.ndarray) -> tuple[RefineResult, str, int]:
    """The rest positions for ``goal`` from X (N, 3): inverse statics with the scene built on
    the rest shape, Gauss-Newton from its end where it does not converge (``refine_method``
    gauss-newton: Gauss-Newton alone).  Returns (result, the method that ended it, rounds)."""
    if stage.settings.refine_method == "gauss-newton":
        problem = stage.rule.problem(X)
        return _gauss_newton(stage, problem, goal, np.where(problem.fixed[:, None], goal, X)), \
            "gauss-newton", 1
    ref, problem, rounds = inverse_with_scene(stage, goal, X)
    ref = _within_verification(stage, ref, goal)
    if ref.converged:
        return ref, "inverse statics", rounds
    gn = _gauss_newton(stage, problem, goal, ref.X, ref.x if _confirmed(ref) else None)
    return RefineResult(gn.X, gn.x, gn.converged, gn.iterations, ref.history + gn.history,
                        f"inverse statics: {ref.message}; gauss-newton: {gn.message}",
                        solved=gn.solved), \
        "gauss-newton", rounds


def _within_verification(stage: Stage, ref: RefineResult, goal: np.ndarray) -> RefineResult:
    """``ref``, counted as converged where inverse statics stopped short of its own aim
    (``refine_rms_tol``, 1e-9 m) with a confirmed static shape already within
    ``verify_rms_tol`` of the size of the goal (N, 3), what the verification asks: no
    Gauss-Newton or Fp fallback is run for the last nanometres (the shared scorpion: a scene
    round ends 8e-9 m off, and those fallbacks took 80 of its 123 s)."""
    if ref.converged or ref.unstable or not _confirmed(ref):
        return ref
    gap = rms(ref.x, goal)
    if gap > stage.settings.verify_rms_tol * stage.size:
        return ref
    return dataclasses.replace(ref, converged=True, message=(
        f"within the verification tolerance at {gap:.3g} m RMS ({ref.message})"))


def _confirmed(ref: RefineResult) -> bool:
    """Whether inverse statics ended with a converged static solve (its x is usable)."""
    return bool(ref.history) and ref.history[-1].get("rms_m", np.inf) < np.inf


def inverse_with_scene(stage: Stage, goal: np.ndarray, X: np.ndarray):
    """Inverse statics for ``goal`` from X (N, 3), with the scene built on the rest shape,
    solved again while that scene changes: (RefineResult, the problem of its last round,
    rounds).  The vertices the scene on X holds start on the goal (held vertices do not
    move); one it holds only from a later round on stays where that round's X has it."""
    s, rows = stage.settings, []
    problem = stage.rule.problem(X)
    X = np.where(problem.fixed[:, None], goal, X)
    for rounds in range(1, s.scene_rounds + 1):
        # After the first round a vertex that the scene on X newly holds stays where X has it
        # (moved onto the goal it could leave the band again: a band edge between X and G),
        # so the equilibrium sought has it there too.
        problem = stage.rule.problem(X)
        held = np.where(problem.fixed[:, None], X, goal)
        ref = tag_history(inverse_rest_positions(stage.rule.solver(problem), problem, held, X, s),
                          "inverse")
        rows += ref.history
        if not ref.converged or stage.rule.agrees(problem, ref.X, s.refine_rms_tol):
            break
        X = ref.X
    return dataclasses.replace(ref, history=rows), problem, rounds


def _gauss_newton(stage: Stage, problem, goal: np.ndarray, X: np.ndarray,
                  x: np.ndarray | None = None) -> RefineResult:
    """Gauss-Newton through forward solves from X (static shape x, default: solved from the
    goal)."""
    return tag_history(refine_rest_positions(stage.rule.solver(problem), problem, goal, X, x,
                                             stage.settings), "gauss-newton")


def _fp_fallback(stage: Stage, goal: np.ndarray, progress) -> tuple[RefineResult | None, FpOutcome]:
    """The Fp stage towards the goal from X_init, then inverse statics (and Gauss-Newton)
    from its rest shape: (that refinement, or None where the Fp rest shape is not valid;
    the Fp outcome)."""
    with stage.timed("fp"):
        problem = stage.rule.problem(stage.mesh.vertices)
        task = FpTask(stage.rule.solver(problem), problem, goal, None,
                      dataclasses.replace(stage.settings, task="match"), stage.deadline,
                      stage.scene.contact_tol)
        out = fp_optimize(task, progress=progress)
        rest = fp_rest(task, out.state)
    if not rest.valid:
        return None, out
    with stage.timed("inverse"):
        ref, _, _ = refine(stage, goal, rest.result.x)
    return ref, out


def _verified(stage: Stage, goal, ref: RefineResult, method: str, fp, rounds: int,
              inverse_its: int) -> Realized:
    x, verify = verify_rest(stage, ref.X, ref.x if ref.solved else None)
    converged = rms(x, goal) <= stage.settings.verify_rms_tol * stage.size
    budget = stage.out_of_time() or (fp.status == "budget" if fp is not None
                                     else ref.out_of_iterations)
    return Realized(goal, ref.X, x, converged, method, ref.message, verify, ref.history, fp,
                    rounds, inverse_its, budget)


def verify_rest(stage: Stage, X: np.ndarray,
                warm: np.ndarray | None) -> tuple[np.ndarray, StaticResult | None]:
    """(the static shape of X taken stress-free, the cold solve or None): the cold solve from
    X under the scene built on X (``verify_cold``, or no converged ``warm``), else ``warm``,
    the refinement's own converged static shape."""
    if not stage.settings.verify_cold and warm is not None:
        return warm, None
    with stage.timed("verify"):
        problem = stage.rule.problem(X)
        res = stage.rule.solver(problem, budgeted=False).solve(problem, X)
    if not res.converged:
        raise NotConvergedError(f"the stress-free static solve of the optimized rest shape did not "
                                f"converge ({res.message})")
    return res.x, res
