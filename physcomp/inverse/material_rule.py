"""The per-shape material rule (SPEC section 2; the paper: "E = 5e4 or 5e5, selected based on
whether the shape would become overly soft").

Of a list of candidate Young's moduli, a shape takes the softest at which its baseline static
solve (the shape itself as the rest shape, under the scene built on it, as the evaluate stage
solves it) converges and does not collapse: its RMS displacement stays below
``max_sag`` (15 %) of the size, the longest side of the bounding box.  A shape that holds its
baseline can still be too soft to be made physical: where no stress-free rest shape has the
shape itself as a stable equilibrium (inverse statics finds one whose equilibrium it is, but
an unstable one), the optimize stage cannot match it at that E, so with ``hold_target`` such
a candidate is rejected too while a stiffer one remains (scorpion at 5e4 sags 8.6 %, but its
target buckles: 600 s of optimization for nothing); in the resting scene also where that rest
shape, put on the floor, falls over although the target stands as depicted (the leaning
figure at 5e4: :func:`_falls`).  Softer candidates are tried first;
every rejected one is listed with its reason, and the accepted one's baseline solve is
returned, so that the stages after the rule need not solve it again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.resting import element_masses, mass_centre, rest_on_floor
from physcomp.fem.scene import Scene, floor_vertices
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.fem.support import closest_point, hull_2d
from physcomp.inverse.rest_shape import confirm_steps, inverse_steps
from physcomp.inverse.settings import (DEFAULT_CANDIDATES, MAX_SAG,  # noqa: F401 (re-exported)
                                       MaterialRuleSettings, OptimizeSettings)
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.evaluation import scene_constraints


@dataclass(frozen=True, eq=False)
class MaterialChoice:
    """The material the rule took and why."""

    material: Material
    """The softest candidate that holds (the stiffest when none does)."""
    held: bool
    """Whether it holds (False: no candidate does; the stiffest is returned)."""
    reason: str
    """One line: why this E (e.g. 'softest of 5e+04, 5e+05 that holds: RMS sag 1.2 mm
    (2.4 % of the size)')."""
    rejected: tuple = ()
    """(E [Pa], reason) of every softer candidate that did not hold."""
    baseline: StaticResult | None = field(default=None, repr=False)
    """The baseline static solve at ``material`` (x (N, 3) [m])."""
    sag_rms_m: float = float("nan")
    """RMS displacement of that solve [m] (inf where it did not converge)."""
    sags: tuple = ()
    """(E [Pa], RMS sag [m], inf where the solve did not converge) of every candidate
    tried, softest first."""


def choose_material(mesh: TetMesh, scene: Scene, candidates=DEFAULT_CANDIDATES, nu: float = 0.45,
                    rho: float = 1000.0, solver: SolverSettings = SolverSettings(),
                    settings: MaterialRuleSettings = MaterialRuleSettings()) -> MaterialChoice:
    """The softest of ``candidates`` [Pa] at which the baseline solve of ``mesh`` (its vertices
    the rest shape [m]) under ``scene`` converges with an RMS displacement below
    ``settings.max_sag`` times the size (and, with ``settings.hold_target``, below the stiffest
    candidate, at which the shape is no unstable equilibrium: :func:`unstable_target`); nu
    [-], rho [kg/m^3] as in :class:`~physcomp.fem.material.Material`."""
    if not len(candidates):
        raise InvalidValue("material rule: no candidate E given")
    size, max_sag = _size(mesh), settings.max_sag
    ordered = sorted(float(e) for e in candidates)
    rejected, sags, last = [], [], None
    for E in ordered:
        material = Material(E=E, nu=nu, rho=rho)
        problem = baseline_problem(mesh, material, scene)
        newton = NewtonSolver.for_problem(problem, solver)
        res = newton.solve(problem)
        sag = rms_sag(res, mesh)
        sags.append((E, sag))
        held = res.converged and sag < max_sag * size
        buckles = (_buckles(newton, problem, scene, solver)
                   if held and settings.hold_target and E < ordered[-1] else "")
        if held and not buckles:
            why = (f"softest of {_list(candidates)} that holds: RMS sag {sag:.3g} m "
                   f"({100 * sag / size:.2g} % of the size)"
                   + "".join(f"; {e:.0e} rejected: {r}" for e, r in rejected))
            return MaterialChoice(material, True, why, tuple(rejected), res, sag, tuple(sags))
        why = (f"does not converge under its weight ({res.message})" if not res.converged else
               f"collapses: RMS sag {sag:.3g} m is {100 * sag / size:.3g} % of the size "
               f"(limit {100 * max_sag:g} %)" if not held else
               f"holds (RMS sag {100 * sag / size:.2g} % of the size) but cannot hold its "
               f"target: {buckles}")
        rejected.append((E, why))
        last = (material, res, sag)
    material, res, sag = last
    # The stiffest is rejected only for not converging or collapsing under its weight.
    advice = f"; a stiffer E or a smaller size_m (its longest side is {size:.3g} m) would hold it"
    return MaterialChoice(material, False, f"no candidate of {_list(candidates)} holds; the "
                          f"stiffest {rejected[-1][1]}{advice}", tuple(rejected[:-1]), res,
                          sag, tuple(sags))


def material_choice(mesh: TetMesh, material: Material, candidates: Sequence[float], scene: Scene,
                    solver: SolverSettings = SolverSettings(),
                    settings: MaterialRuleSettings = MaterialRuleSettings()) -> MaterialChoice:
    """The material stage's choice: the rule's among ``candidates`` [Pa] with ``material``'s
    nu and rho (:func:`choose_material`), or, where ``candidates`` is empty, ``material``
    itself with its baseline solve (held; the reason gives its RMS sag)."""
    if len(candidates):
        return choose_material(mesh, scene, tuple(candidates), material.nu, material.rho,
                               solver, settings)
    res = baseline_solve(mesh, material, scene, solver)
    sag = rms_sag(res, mesh)
    return MaterialChoice(material, True, _fixed_reason(material, sag, _size(mesh)), (), res,
                          sag, ((material.E, sag),))


def _size(mesh: TetMesh) -> float:
    return float(np.ptp(mesh.vertices, axis=0).max())


def _fixed_reason(material: Material, sag: float, size: float) -> str:
    given = f"preset {material.name}" if material.name not in ("custom", "default") else \
        "given by the manifest"
    held = (f"RMS sag {sag:.3g} m ({100 * sag / size:.2g} % of the size)"
            if np.isfinite(sag) else "the baseline solve did not converge")
    return f"E {material.E:.3g} Pa fixed ({given}, no candidates): {held}"


def baseline_solve(mesh: TetMesh, material: Material, scene: Scene,
                   solver: SolverSettings = SolverSettings()) -> StaticResult:
    """The baseline static solve: ``mesh`` (its vertices the rest shape [m]) under gravity and
    the constraints ``scene`` builds on it, from the rest shape, as the evaluation solves its
    baseline (physcomp.metrics.evaluation)."""
    problem = baseline_problem(mesh, material, scene)
    return NewtonSolver.for_problem(problem, solver).solve(problem)


def baseline_problem(mesh: TetMesh, material: Material, scene: Scene) -> StaticProblem:
    """The static problem of the baseline: ``mesh`` as its own rest shape under gravity and
    the constraints ``scene`` builds on it."""
    fixed, ground = scene_constraints(mesh, scene, material, "material rule")
    return StaticProblem.create(mesh, material, fixed, gravity=scene.gravity, ground=ground)


def unstable_target(mesh: TetMesh, material: Material, scene: Scene,
                    solver: SolverSettings = SolverSettings()) -> str:
    """Why ``mesh`` (its vertices the target [m]) is an unstable equilibrium of the rest shape
    that inverse statics finds for it under the scene built on it, or "" (stable, or not
    found within the default budget: the optimize stage then decides)."""
    problem = baseline_problem(mesh, material, scene)
    return _buckles(NewtonSolver.for_problem(problem, solver), problem, scene, solver)


def _buckles(newton: NewtonSolver, problem: StaticProblem, scene: Scene,
             solver: SolverSettings) -> str:
    """:func:`unstable_target` with the baseline's problem and its solver (its factorization
    analysed once for both).  Where inverse statics reaches the target as an equilibrium, the
    exact Newton matrix there was factorized last: when that Cholesky factorization succeeded
    the equilibrium is stable and nothing more is solved but, resting, :func:`_falls`; only
    where it failed does the static solve from the target say how the shape buckles
    (inverse_rest_positions' verdict)."""
    target, settings = problem.mesh.vertices, OptimizeSettings()
    steps = inverse_steps(newton, problem, target, target, settings)
    if steps is None or steps.gap_m > settings.refine_rms_tol:
        return ""
    if newton.is_stable(steps.problem, target):
        return _falls(problem, steps.X, scene, solver)
    ref = confirm_steps(newton, steps, target, settings)
    return ref.message if ref.unstable else ""


def _falls(problem: StaticProblem, X: np.ndarray, scene: Scene, solver: SolverSettings) -> str:
    """Resting: why the rest shape X (N, 3) [m] found for a target that stands as depicted
    (the centre of mass over its floor vertices) falls over on the floor, or "".  Held at its
    floor, the target needs the floor to pull where its centre of mass lies off the middle of
    its sole; on a table that part lifts, and a soft body then bends further over its
    shortened support (the leaning figure of the embedded data at E 5e4 tips over so, at 5e5
    it stands)."""
    target, tets = problem.mesh.vertices, problem.mesh.tets
    if scene.glued:
        return ""
    com = mass_centre(target, tets, element_masses(target, tets, problem.material.rho))
    if closest_point(com[:2], hull_2d(target[floor_vertices(target, scene), :2]))[1] <= 0:
        return ""                   # it does not stand as depicted: no material makes it
    rest = rest_on_floor(problem.mesh.with_vertices(X), problem.material, scene, solver, target)
    return "" if rest.converged else f"its rest shape for the target, put on the floor, {rest.message}"


def rms_sag(res: StaticResult, mesh: TetMesh) -> float:
    """RMS displacement [m] of the static solve ``res`` from ``mesh``'s vertices; inf where
    the solve did not converge."""
    if not res.converged:
        return float("inf")
    return float(np.sqrt(np.mean(np.sum((res.x - mesh.vertices) ** 2, axis=1))))


def _list(values) -> str:
    return ", ".join(f"{float(v):.0e}" for v in sorted(values))
