"""Settings of the optimize stage (SPEC section 3): :class:`OptimizeSettings`, with the standing
search's :class:`StandSettings` as its section ``stand``; and of the material rule
(:mod:`physcomp.inverse.material_rule`): :class:`MaterialRuleSettings`.  Light on purpose (no
solver import): the command line builds its help texts from them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from physcomp.errors import InvalidValue
from physcomp.metrics.settings import RigidSettings
from physcomp.settings import check_ranges


DEFAULT_CANDIDATES = (5.0e4, 5.0e5)
"""Candidate Young's moduli [Pa] (SPEC section 2, the paper's two values)."""

MAX_SAG = 0.15
"""Largest RMS displacement of the baseline static shape, as a fraction of the size [-],
for a candidate not to count as collapsing.  The reference's own matching example (e547, at
its E 5e5) sags 13 %; on the shared meshes at 5 cm every candidate rejected sags 40-82 %
(a collapse), every one taken at most 8.3 %, so no verdict there depends on the bound
between 10 and 40 %."""


@dataclass(frozen=True)
class CarveSettings:
    """The carving lever (physcomp.inverse.carve); lengths as fractions of the size."""

    enabled: bool = True
    """Try carving before the deformation levers (and combined with them)."""
    min_wall: float = 0.03
    """Minimum wall thickness between the void and the outer surface, as a fraction of the
    size [-] (1.5 mm at 5 cm, a common minimum for FDM and resin prints)."""
    cell: float = 0.02
    """Interior tet size of the refill, as a fraction of the size [-] (1 mm at 5 cm): the
    resolution of the void."""
    aim: float = 1.25
    """The carving aims at this multiple of the safe margin [-] (the rest shape's masses
    differ slightly from the target's)."""
    directions: int = 32
    """Directions scanned around the circle (besides the support edges' inward normals),
    and again across the best one's neighbourhood in each refinement round."""
    rounds: int = 2
    """Refinement rounds of the direction (each narrower by directions / 2)."""
    time_limit_s: float = 300.0
    """Wall-time limit of the refill's gmsh child process [s]."""
    memory_limit_gb: float = 8.0
    """Address-space limit of that child [GiB] (0: none)."""

    def __post_init__(self):
        check_ranges(self, {"min_wall": "positive", "cell": "positive", "aim": ">= 0",
                            "directions": "int >= 1", "rounds": "int >= 0", "time_limit_s": "positive",
                            "memory_limit_gb": ">= 0"})


@dataclass(frozen=True)
class StandSettings:
    """The nearest standing shape (tasks both and stand: physcomp.inverse.standing). Lengths
    relative to the shape's size (the longest side of its bounding box, size_m)."""

    safe_margin: float = 0.02
    """Safe margin of the centre of mass inside the support polygon, as a fraction of the
    size [-] (1 mm at 5 cm): a verdict that mesh noise cannot flip."""
    max_change: float = 0.05
    """Allowed change of the shape to make it stand: the largest vertex distance from the
    target (which bounds the symmetric Hausdorff distance of the surfaces), as a fraction of
    the size [-] (2.5 mm at 5 cm); beyond it the shape 'cannot stand'."""
    max_removed_volume: float = 0.05
    """Allowed change of the volume to make it stand: the volume a lever removes (the
    squash's flattened band), as a fraction of the shape's volume [-]."""
    levers: tuple[str, ...] = ("feet", "squash", "lean", "squash+lean")
    """Lever families tried when the target does not stand (physcomp.inverse.levers): lower
    the feet, squash-flatten the sole, lean by a uniform horizontal body force; a band lever
    followed by the lean ('squash+lean', 'feet+lean') is tried only where no single lever
    stands within the allowed change."""
    heights: tuple[float, ...] = (0.02, 0.04, 0.06, 0.08, 0.1)
    """Band heights h of the feet and squash levers, as fractions of the size [-], tried from
    the smallest up."""
    feet_zone: float = 3.0
    """Feet: vertices above zmin + feet_zone h stay where they are; the zone below is solved
    elastically [-]."""
    squash_zone: float = 2.0
    """Squash: vertices above zmin + squash_zone h stay where they are [-]."""
    squash_gaps: tuple[float, ...] = (0.1, 0.5)
    """Squash: thickness of the flattened band, as a fraction of the support tolerance
    (scene.contact_tol) [-], the next tried where a tet inverts; below 1 every vertex of the
    band touches the ground, and the thinner the flatter the sole the rigid-body test rests
    on (a sole sloping by the band's thickness over its width tips a 5 cm shape over)."""
    lean_aim: float = 1.25
    """Lean: the centre of mass is moved to this multiple of the safe margin inside [-] (the
    rest shape's masses differ slightly from the candidate's)."""
    lean_tol: float = 0.1
    """Lean: stop when the centre of mass is this fraction of the safe margin from the aim [-]."""
    lean_max_iter: int = 8
    """Lean: iterations (static solves) of the root finding on the acceleration."""
    carve: CarveSettings = field(default_factory=CarveSettings)
    """The carving lever, tried first (physcomp.inverse.carve): voids inside, the outer
    surface untouched; where it does not reach the safe margin, the levers above are tried
    on the carved body ('carve+lean', ...), and, where none of those stands either, on the
    solid."""
    rigid: RigidSettings = field(default_factory=RigidSettings)
    """The rigid-body standing test of the candidates: the evaluation's (a run's settings with
    another than evaluate.rigid are refused, physcomp.profiles.PipelineSettings), so that the
    optimized shape is judged as the evaluation will judge it."""

    def __post_init__(self):
        if not (self.safe_margin >= 0 and self.max_change >= 0 and self.max_removed_volume >= 0):
            raise InvalidValue("stand: safe_margin, max_change and max_removed_volume must be >= 0")
        known = {"feet", "squash", "lean", "feet+lean", "squash+lean"}
        unknown = set(self.levers) - known
        if unknown:
            raise InvalidValue(f"stand: unknown lever(s) {', '.join(sorted(unknown))} "
                             f"(known: {', '.join(sorted(known))})")
        if not all(h > 0 for h in self.heights):
            raise InvalidValue("stand: heights must be > 0")
        if not self.squash_gaps or not all(0 < g for g in self.squash_gaps):
            raise InvalidValue("stand: squash_gaps must be > 0 (at least one)")


@dataclass(frozen=True)
class OptimizeSettings:
    """Rest-shape optimization settings (SPEC section 3; reference values noted)."""

    task: Literal["match", "stand", "both"] = "both"
    """match: the rest shape whose static shape is the target; both: the same for the shape
    nearest the target that stands with the safe margin (the target itself where it does);
    stand: the rest shape nearest the target whose static shape stands, sag allowed."""
    method: Literal["inverse", "fp"] = "inverse"
    """inverse: the goal shape (the target, or its nearest standing deformation) and inverse
    statics for its rest shape, the Fp optimization only where that does not converge; fp:
    the paper's Fp optimization with the standing penalty, then the refinement."""
    optimizer: Literal["lbfgs", "adam", "gd"] = "lbfgs"
    """Fp optimizer: L-BFGS (fewest equilibrium solves), Adam, or plain gradient steps (reference)."""
    max_iter: int = 30
    """Fp iteration budget (reference: 2000 for matching, 1000 for standing; L-BFGS needs
    far fewer)."""
    fp_max_sag: float = MAX_SAG
    """The Fp fallback (method inverse) runs only where the baseline's RMS sag is at most
    this fraction of the size [-]: at a material that collapses under the shape's own weight
    (no candidate E holds) its forward solves take 100-150 Newton iterations each and its
    rest shapes came no nearer the goal than 46 % of the size (shared manifest, resting, E
    5e5: chair 224 s, human 91 s, bean_flower 67 s of Fp for no result)."""
    max_seconds: float = 600.0
    """Wall-time budget of the whole stage for one shape [s]: the standing candidates and the
    Fp iterations stop when it is spent (optimize_status 'budget')."""
    lbfgs_restarts: int = 2
    """Restarts of an optimizer whose line search found no decrease (from the last iterate,
    ten times shorter steps each) before the Fp stage stops as stalled."""
    solve_baseline: bool = False
    """Solve the baseline (the initial shape taken as the rest shape) for the summary's
    'before' figures also where the task does not need it (matching that converges without
    the Fp stage); the evaluate stage solves it anyway, so by default the optimize stage
    saves that forward solve."""
    scene_rounds: int = 3
    """Inverse statics is solved again (at most this many times in all) while the scene built
    on its rest shape (attachment band, ground contact: as the evaluate stage builds it) is not
    the one it was solved with."""
    verify_rms_tol: float = 1.0e-5
    """The verified static shape counts as the goal when it lies within this fraction of the
    size (RMS) of it [-] (5e-7 m at 5 cm): the scene built on the rest shape may hold a vertex
    at the attachment band's edge where the rest shape has it, a few micrometres off the goal."""
    landing_rounds: int = 4
    """Resting: rounds that move the chosen design's rest shape by minus the error of where it
    comes to rest on the floor (its resting equilibrium, solved as the evaluate stage solves
    it), kept while that error (RMS from the goal) falls [-] (0: the design as the holding
    model makes it).  Each round is one or two resting solves (physcomp.inverse.realize)."""
    stand: StandSettings = field(default_factory=StandSettings)
    """The nearest standing shape: safe margin, allowed change, levers (tasks both, stand)."""
    gd_step: float = 0.2
    """Gradient-descent step on Fp (the reference's value)."""
    adam_lr: float = 1.0e-3
    """Adam learning rate [Fp units per step]."""
    adam_beta1: float = 0.9
    """Adam's decay rate of the gradient's running mean [-] (Kingma and Ba 2015)."""
    adam_beta2: float = 0.999
    """Adam's decay rate of the squared gradient's running mean [-]."""
    adam_eps: float = 1.0e-12
    """Adam's guard against division by zero [units of the gradient]."""
    failed_step_halvings: int = 8
    """Gradient descent and Adam: how many times a step whose static solve fails is halved
    before the optimizer gives up."""
    lbfgs_memory: int = 10
    """L-BFGS history length."""
    lbfgs_armijo: float = 1.0e-4
    """Sufficient-decrease constant of the L-BFGS backtracking line search [-]."""
    lbfgs_max_backtracks: int = 12
    """Step halvings of one L-BFGS line search before the memory is reset (or, from steepest
    descent, the optimizer gives up)."""
    lbfgs_curvature_tol: float = 1.0e-12
    """A step's curvature pair (s, y) is kept only when s.y > this * |s| |y| [-] (keeps the
    inverse-Hessian model positive definite)."""
    first_step: float = 3.0e-2
    """Largest Fp entry change of the first L-BFGS step [-]."""
    max_step: float = 0.05
    """Largest Fp entry change of any L-BFGS step [-] (a trust bound: a quasi-Newton step
    that moves the rest shape far costs a long Newton solve and is usually rejected)."""
    trial_newton_cap: int = 40
    """Newton iterations allowed to the static solve of a proposed Fp or of a proposed
    Gauss-Newton rest shape; a proposal that needs more counts as failed and the step is
    shortened."""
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
    refine: bool = True
    """Refine the rest positions after the Fp stage (method fp: match task, or both once
    standing); method inverse always solves for the rest positions."""
    refine_method: Literal["inverse", "gauss-newton"] = "inverse"
    """Refinement: Newton on the rest positions with the target as the equilibrium (inverse
    statics; Gauss-Newton takes over from its result when it does not converge), or only
    Gauss-Newton steps through forward solves (physcomp.inverse.rest_shape)."""
    refine_max_iter: int = 10
    """Refinement iteration budget (of each method)."""
    refine_max_halvings: int = 8
    """Halvings of a refinement step (from the full step) before the refinement gives up."""
    refine_rms_tol: float = 1.0e-9
    """Refinement stops when the stress-free static shape is this close to the target (RMS) [m]."""
    min_volume_ratio: float = 1.0e-3
    """Refinement never shrinks a rest tet below this fraction of its volume [-]."""
    refine_solve_tol: float = 1.0e-9
    """Relative residual tolerance of the refinement's static solves (tighter than the
    solver's, so the equilibrium error stays below the RMS being driven down) [-]."""
    confirm_newton_cap: int = 10
    """Newton iterations of the static solve from the target that confirms the equilibrium
    inverse statics found (from there it needs 1-3)."""
    verify_cold: bool = True
    """Judge the result by a cold static solve of the final rest shape taken stress-free
    (started from the rest shape itself, as `physcomp simulate rest.vtu` does) rather than
    by the warm-started equilibrium of the last iteration."""

    def __post_init__(self):
        check_ranges(self, {
            "max_iter": "int >= 0", "fp_max_sag": "positive or inf", "max_seconds": "positive or inf", "lbfgs_restarts": "int >= 0",
            "scene_rounds": "int >= 1", "landing_rounds": "int >= 0",
            "verify_rms_tol": "positive", "gd_step": "positive",
            "adam_lr": "positive", "adam_beta1": "[0, 1)", "adam_beta2": "[0, 1)",
            "adam_eps": "positive", "failed_step_halvings": "int >= 0",
            "lbfgs_memory": "int >= 1", "lbfgs_armijo": "(0, 1)",
            "lbfgs_max_backtracks": "int >= 1", "lbfgs_curvature_tol": ">= 0",
            "first_step": "positive", "max_step": "positive", "trial_newton_cap": "int >= 1",
            "w_match": ">= 0", "w_stand": ">= 0", "w_reg": ">= 0", "eig_floor": "(0, 1)",
            "move_tol": ">= 0", "refine_max_iter": "int >= 0", "refine_max_halvings": "int >= 0",
            "refine_rms_tol": ">= 0", "min_volume_ratio": "(0, 1)", "refine_solve_tol": "positive",
            "confirm_newton_cap": "int >= 1"})


@dataclass(frozen=True)
class MaterialRuleSettings:
    """How the rule judges a candidate (the candidates themselves come with the material)."""

    max_sag: float = MAX_SAG
    """Largest RMS displacement of the baseline static shape, as a fraction of the size [-],
    at which a candidate E still holds (:data:`MAX_SAG`)."""

    hold_target: bool = True
    """Also reject a candidate, while a stiffer one remains, at which the shape is an unstable
    equilibrium of the rest shape inverse statics finds for it (physcomp.inverse.material_rule's
    docstring)."""

    def __post_init__(self):
        if not 0 < self.max_sag < float("inf"):
            raise InvalidValue(f"max_sag must be a positive number, got {self.max_sag}")
