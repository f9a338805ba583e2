"""The nearest shape that stands: a lever (:mod:`physcomp.inverse.levers`) chosen by least change.

A shape S' stands when both verdicts of the evaluate stage say so: the geometric one (the
support-polygon margin of :mod:`physcomp.metrics.stand`, at least the safe margin) and
the dynamic one (MuJoCo, :mod:`physcomp.metrics.rigid`).  At 5 cm the two disagree on shapes
whose lowest hull facet is tilted or whose feet float 1-3 mm above the support band, so every
candidate is judged by both.  The masses are those of S' itself (rho times its tet volumes):
the rest shape found for S' by inverse statics differs from it only by the sag strain.

:func:`nearest_standing` tries, in order: S itself (lever 'none'); the carving of the target
(lever 'carve', :mod:`physcomp.inverse.carve`: voids inside, the outer surface untouched, no
change) and, where it does not stand, the lever families on the carved body ('carve+lean',
...) and on the solid: for each lever family of the settings, its heights from the smallest
up until one stands ('feet', 'squash'); the lean, root-found so that the centre of mass
reaches the safe margin.  It takes the candidate with the least change (RMS of S' - S; of
S' - T for the carved ones) within the allowed change (its largest vertex distance and
removed volume), a carved one on a tie; the rows of every candidate tried are kept for the
summary.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import GRAVITY, Scene, fixed_mask
from physcomp.fem.simulation import simulate
from physcomp.fem.static import SolverSettings
from physcomp.inverse import levers
from physcomp.inverse.carve import carve
from physcomp.inverse.rest_shape import rms
from physcomp.inverse.settings import StandSettings
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.change import removed_volume_fraction
from physcomp.metrics.rigid import dynamic_standability
from physcomp.metrics.stand import center_of_mass, standability, tet_masses


@dataclass(frozen=True)
class StandingVerdicts:
    """Both standing verdicts of one static shape."""

    margin: float
    """Support-polygon margin [m], + inside."""
    dynamic: bool
    """MuJoCo's verdict: the final tilt stays below the toppling angle."""
    tilt_deg: float
    """MuJoCo's final tilt [deg]."""
    x: np.ndarray | None = None
    """Resting: the static shape the verdicts are of, the resting equilibrium (N, 3) [m]
    (None: glued, or no equilibrium found)."""

    def stands(self, safe: float) -> bool:
        """Stands by both verdicts, the geometric one with at least ``safe`` [m] to spare."""
        return self.margin >= safe and self.margin > 0 and self.dynamic


def standing_verdicts(x: np.ndarray, tets: np.ndarray, masses: np.ndarray,
                      settings: StandSettings, contact_tol: float,
                      gravity=GRAVITY) -> StandingVerdicts:
    """Both verdicts of the static shape x (N, 3) [m] with element masses (Z,) [kg]."""
    margin = standability(x, tets, masses, contact_tol)["stand_margin_m"]
    dyn = dynamic_standability(x, tets, masses, settings.rigid, gravity)
    return StandingVerdicts(float(margin), bool(dyn["standable_dynamic"]),
                            float(dyn["dynamic_tilt_deg"]))


def resting_verdict(rest: TetMesh, material: Material, scene: Scene, solver: SolverSettings,
                    settings: StandSettings, depicted: np.ndarray | None = None
                    ) -> StandingVerdicts:
    """Both verdicts of a rest shape as the evaluate stage gives them: its resting
    equilibrium (physcomp.fem.simulation.simulate; the margin where it stands, else at most
    -0.0, -inf where no equilibrium was found) and the rigid-body test of that static shape;
    ``depicted`` (N, 3) [m]: the target pose its tilt is measured from (default the rest
    shape)."""
    sim = simulate(rest, material, scene, solver, depicted=depicted)
    r = sim.resting
    if not sim.converged or r is None:
        return StandingVerdicts(float("-inf"), False, float("nan"))
    margin = r.margin_m if r.standable else min(float(np.nan_to_num(r.margin_m, nan=-np.inf)), -0.0)
    masses = tet_masses(rest.vertices, rest.tets, material.rho)
    dyn = dynamic_standability(sim.x, rest.tets, masses, settings.rigid, scene.gravity, sim.up())
    return StandingVerdicts(float(margin), bool(dyn["standable_dynamic"]),
                            float(dyn["dynamic_tilt_deg"]), sim.x)


@dataclass(frozen=True, eq=False)
class StandContext:
    """What the lever search reads: the shape S to deform (the target, or the baseline's
    static shape for the task 'stand'), its mesh, material and scene."""

    mesh: TetMesh
    S: np.ndarray
    """The shape to deform (N, 3) [m]."""
    material: Material
    scene: Scene
    """The scene: its attachment is what the lean holds, its contact_tol the support's."""
    settings: StandSettings
    solver: SolverSettings
    target: np.ndarray | None = None
    """The shape a carving keeps (N, 3) [m]: the target (None: S)."""

    @property
    def size(self) -> float:
        """Longest side of the bounding box of S [m] (size_m of a normalized shape)."""
        return float(np.ptp(self.S, axis=0).max())

    @property
    def safe(self) -> float:
        """The safe margin [m]."""
        return self.settings.safe_margin * self.size

    def base(self, shape: np.ndarray) -> np.ndarray:
        """(N,) bool: the vertices a lean of ``shape`` (N, 3) holds: the scene's attachment
        on it and its contact band."""
        z = shape[:, 2]
        return fixed_mask(self.mesh.with_vertices(shape), self.scene) | (
            z <= z.min() + self.scene.contact_tol)

    def verdicts(self, shape: np.ndarray) -> StandingVerdicts:
        """Both verdicts of ``shape`` (N, 3) as a static shape, masses of its own volumes."""
        masses = tet_masses(shape, self.mesh.tets, self.material.rho)
        return standing_verdicts(shape, self.mesh.tets, masses, self.settings,
                                 self.scene.contact_tol, self.scene.gravity)


@dataclass(frozen=True, eq=False)
class Candidate:
    """A lever's deformation with its verdicts and its change from S."""

    deformation: levers.Deformation
    verdict: StandingVerdicts | None
    """None when the deformation failed."""
    change_rms_m: float
    change_max_m: float
    removed_volume_fraction: float = 0.0
    """Volume removed from S, as a fraction of S's volume [-] (negative: added)."""

    def stands(self, safe: float) -> bool:
        return self.verdict is not None and self.verdict.stands(safe)

    def row(self) -> dict:
        """JSON-safe summary row."""
        d, v = self.deformation, self.verdict
        return {"lever": d.lever, "height_m": d.height_m, "accel_m_s2": d.accel, "ok": d.ok,
                "message": d.message, "change_rms_m": self.change_rms_m,
                "change_max_m": self.change_max_m,
                "removed_volume_fraction": self.removed_volume_fraction,
                "margin_m": v.margin if v else None,
                "standable_dynamic": v.dynamic if v else None,
                "carved_volume_fraction": d.carving.removed_volume_fraction if d.carving
                else None}


@dataclass(frozen=True, eq=False)
class StandingChoice:
    """The outcome of the lever search."""

    feasible: list = field(default_factory=list)
    """Candidates that stand with the safe margin within the allowed change, least change first."""
    tried: list = field(default_factory=list)
    """Every candidate tried, in order."""
    reason: str = ""
    """Why none is feasible ('' when one is)."""


def judge(ctx: StandContext, d: levers.Deformation) -> Candidate:
    """The verdicts of a deformation and its change from S."""
    dist = np.sqrt(((d.shape - ctx.S) ** 2).sum(axis=1))
    return Candidate(d, ctx.verdicts(d.shape) if d.ok else None, rms(d.shape, ctx.S),
                     float(dist.max()), removed_volume_fraction(ctx.S, d.shape, ctx.mesh.tets))


def within(ctx: StandContext, c: Candidate) -> bool:
    """Whether a candidate's change is allowed: its largest vertex distance and its removed
    volume within the settings' bounds."""
    s = ctx.settings
    return (c.change_max_m <= s.max_change * ctx.size
            and c.removed_volume_fraction <= s.max_removed_volume)


def nearest_standing(ctx: StandContext) -> StandingChoice:
    """The lever search (module docstring): the carving, then, where it does not stand, the
    single levers and, where none of them stands within the allowed change, the
    combinations ('squash+lean'), on the carved body and on the solid."""
    safe, allowed = ctx.safe, ctx.settings.max_change * ctx.size
    none = judge(ctx, levers.Deformation("none", ctx.S.copy(), True))
    if none.stands(safe):
        return StandingChoice([none], [none])
    fits = lambda c: c.stands(safe) and within(ctx, c)  # noqa: E731
    tried = [none] + carved(ctx, fits)
    if not any(c.deformation.lever == "carve" and fits(c) for c in tried):
        # The solid's levers too: on the refilled mesh a band lever can need more change.
        tried += lever_families(ctx, fits)
    feasible = sorted(filter(fits, tried), key=lambda c: c.change_rms_m)
    return StandingChoice(feasible, tried, "" if feasible else _why_not(tried, safe, allowed))


def lever_families(ctx: StandContext, fits) -> list:
    """The candidates of the settings' lever families on ctx's mesh: the single ones, then,
    where none ``fits``, the combinations."""
    out = []
    for family in (f for f in ctx.settings.levers if "+" not in f):
        out += _family(ctx, family)
    if not any(fits(c) for c in out):
        for family in (f for f in ctx.settings.levers if "+" in f):
            out += _family(ctx, family)
    return out


def carved(ctx: StandContext, fits) -> list:
    """The carving (physcomp.inverse.carve) of the target with its candidate 'carve', and,
    where that does not ``fit``, the lever families on the carved body ('carve+lean', ...):
    their changes are from the target.  Where the centre of mass already lies at the aim
    inside the support (a shape the rigid-body test topples), there is nothing to carve.
    [] where carving is off; one failed candidate saying why where there is no carving."""
    s = ctx.settings.carve
    if not s.enabled:
        return []
    T = ctx.S if ctx.target is None else ctx.target
    if ctx.scene.fixed_vertices is not None:
        body, why = None, "the scene fixes vertices by index, which a carving renumbers"
    else:
        body, why = carve(ctx.mesh.tets, T, ctx.material.rho, ctx.scene.contact_tol, ctx.safe,
                          ctx.size, s)
    if body is None:
        return [Candidate(levers.Deformation("carve", T.copy(), False, why), None, 0.0, 0.0)]
    sub = dataclasses.replace(ctx, mesh=body.mesh, S=body.mesh.vertices, target=None)
    tag = lambda c: dataclasses.replace(c, deformation=dataclasses.replace(  # noqa: E731
        c.deformation, carving=body, lever="carve" + (
            "" if c.deformation.lever == "none" else "+" + c.deformation.lever)))
    first = tag(judge(sub, levers.Deformation("none", sub.S.copy(), True)))
    if fits(first):
        return [first]
    return [first] + [tag(c) for c in lever_families(sub, fits)]


def _family(ctx: StandContext, family: str) -> list:
    """The candidates of one lever family: the lean, or a band lever (optionally followed by
    the lean) over the heights from the smallest up to the first that stands."""
    if family == "lean":
        return [judge(ctx, lean_to_margin(ctx, ctx.S))]
    band, _, then = family.partition("+")
    out = []
    for rel in ctx.settings.heights:
        d = _banded(ctx, band, rel * ctx.size)
        if then and d.ok and _off_aim(ctx, d.shape):
            lean = lean_to_margin(ctx, d.shape)
            d = levers.Deformation(family, lean.shape, lean.ok, lean.message, d.height_m,
                                   lean.accel)
        out.append(judge(ctx, d))
        if out[-1].stands(ctx.safe):
            break
    return out


def _banded(ctx: StandContext, family: str, h: float) -> levers.Deformation:
    s = ctx.settings
    if family == "feet":
        return levers.lower_feet(ctx.mesh, ctx.S, ctx.material, h, s.feet_zone, ctx.solver)
    for gap in s.squash_gaps:
        d = levers.squash_sole(ctx.mesh, ctx.S, ctx.material, h, gap * ctx.scene.contact_tol,
                               s.squash_zone, ctx.solver)
        if d.ok:
            break
    return d


def _why_not(tried: list, safe: float, allowed: float) -> str:
    """One line: the best margin reached by any candidate and why none is taken."""
    judged = [c for c in tried if c.verdict is not None]
    standing = [c for c in judged if c.stands(safe)]
    if standing:
        least = min(standing, key=lambda c: c.change_max_m)
        return (f"the least change that stands ({least.deformation.lever}, largest distance "
                f"{least.change_max_m:.3g} m, removed volume "
                f"{100 * least.removed_volume_fraction:.2g} %) exceeds the allowed "
                f"{allowed:.3g} m or volume")
    best = max(judged, key=lambda c: (c.verdict.dynamic, c.verdict.margin))
    dyn = "stands" if best.verdict.dynamic else "topples"
    return (f"no lever within the allowed change reaches the safe margin {safe:.3g} m by both "
            f"verdicts: the best, {best.deformation.lever} (h {best.deformation.height_m:.3g} m, "
            f"|a| {best.deformation.accel:.3g} m/s2), reaches {best.verdict.margin:.3g} m and "
            f"{dyn} in the rigid-body test")


def _off_aim(ctx: StandContext, S: np.ndarray) -> bool:
    """Whether the centre of mass of S lies less than the lean's aim inside its support."""
    masses = tet_masses(S, ctx.mesh.tets, ctx.material.rho)
    margin = standability(S, ctx.mesh.tets, masses, ctx.scene.contact_tol)["stand_margin_m"]
    return margin < ctx.settings.lean_aim * ctx.safe


def lean_to_margin(ctx: StandContext, S: np.ndarray) -> levers.Deformation:
    """The lean of S whose centre of mass (S's masses) reaches the aim point: the point of the
    support polygon with ``lean_aim`` times the safe margin nearest to the centre of mass.
    A chord Newton iteration on the acceleration (2,) with the linear compliance at S; it
    stops where the lean moves the shape more than the allowed change from the search's
    shape (``max_change``: bean_flower spent 60 of its 84 s on such leans)."""
    s, tets = ctx.settings, ctx.mesh.tets
    masses = tet_masses(S, tets, ctx.material.rho)
    info = standability(S, tets, masses, ctx.scene.contact_tol)
    if info["stand_margin_m"] >= s.lean_aim * ctx.safe:
        return levers.Deformation("lean", S.copy(), False,
                                  "the centre of mass is already safely inside: nothing to lean")
    aim = nearest_inner_point(info["com"][:2], info["support_polygon"], s.lean_aim * ctx.safe)
    if aim is None:
        return levers.Deformation("lean", S.copy(), False,
                                  "the support polygon is too small for the safe margin")
    base = ctx.base(S)
    C = lean_compliance(ctx, S, base)
    a, x, com = np.zeros(2), S.copy(), info["com"][:2]
    for _ in range(s.lean_max_iter):
        # least squares: a base that holds the lean in one direction makes C singular
        a = a + np.linalg.lstsq(C, aim - com, rcond=None)[0]
        d = levers.lean(ctx.mesh, S, ctx.material, base, a, x, ctx.solver)
        if not d.ok:
            return d
        x, com = d.shape, center_of_mass(d.shape, tets, masses)[:2]
        if np.linalg.norm(com - aim) <= s.lean_tol * ctx.safe:
            return d
        change = float(np.sqrt(((x - ctx.S) ** 2).sum(axis=1)).max())
        if change > s.max_change * ctx.size:  # no candidate any more: stop paying for it
            return levers.Deformation("lean", x, False, f"the lean needs more than the allowed "
                                      f"change ({change:.3g} m largest distance)",
                                      accel=float(np.linalg.norm(a)))
    return levers.Deformation("lean", x, False, f"the centre of mass did not reach the aim in "
                              f"{s.lean_max_iter} steps", accel=float(np.linalg.norm(a)))


def lean_compliance(ctx: StandContext, S: np.ndarray, base: np.ndarray) -> np.ndarray:
    """d CoM_xy / d a (2, 2) [s^2] of the linear elastic response of S (N, 3), the ``base``
    (N,) bool held, to a uniform horizontal acceleration a."""
    problem = StaticProblem.create(ctx.mesh, ctx.material, base, rest_vertices=S)
    newton = NewtonSolver.for_problem(problem, ctx.solver)
    M = problem.masses.sum()
    C = np.empty((2, 2))
    for k in range(2):
        load = np.zeros_like(S)
        load[:, k] = problem.masses
        u = problem.scatter(newton.solve_tangent(problem, S, problem.gather(load), exact=False))
        C[:, k] = problem.masses @ u[:, :2] / M
    return C


def nearest_inner_point(p: np.ndarray, polygon: np.ndarray, depth: float) -> np.ndarray | None:
    """The point nearest to p (2,) whose distance inside the counter-clockwise convex polygon
    (K, 2) is at least ``depth`` [m]; None where there is none (K < 3, or too thin)."""
    if len(polygon) < 3:
        return None
    a, b = polygon, np.roll(polygon, -1, axis=0)
    e = b - a
    n = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]   # inward
    off = np.einsum("ij,ij->i", n, a) + depth            # inside: n . q >= off
    inside = lambda q: np.all(q @ n.T >= off - 1e-12 * (1 + np.abs(off)), axis=-1)  # noqa: E731
    if inside(p[None])[0]:
        return p.copy()
    on_lines = p - (p @ n.T - off)[:, None] * n           # projections onto each offset line
    i, j = np.triu_indices(len(n), 1)
    det = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    corners = np.stack([(off[i] * n[j, 1] - off[j] * n[i, 1]) / det,
                        (n[i, 0] * off[j] - n[j, 0] * off[i]) / det], axis=1)
    points = np.concatenate([on_lines, corners])
    points = points[inside(points)]
    if not len(points):
        return None
    return points[np.argmin(np.linalg.norm(points - p, axis=1))]
