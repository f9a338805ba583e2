"""A stress-free rest shape simulated under gravity in its scene: the one entry point that
``physcomp simulate``, the material rule and the evaluate stage share.

Resting (the default): :func:`physcomp.fem.resting.rest_on_floor`, the active-set
equilibrium on the floor in the settled pose.  A shape that topples has no resting
equilibrium; one that tips or bends over under its weight is reported in the shape it fell
to (turned past the tilt allowed on its contacts), one that rolls over rigidly as the static
shape held at its floor vertices (the holding model of
:func:`physcomp.fem.scene.build_constraints`) in its depicted pose; the verdict says it
topples.  Glued: the reference's attachment, one Newton solve
from the rest shape.  Every solve starts from the rest shape itself and counts only at a
stable equilibrium (:class:`~physcomp.fem.newton.NewtonSolver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.resting import Resting, best_fit_rotation, rest_on_floor
from physcomp.fem.scene import Scene, build_constraints
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.mesh.tetmesh import TetMesh


@dataclass(frozen=True, eq=False)
class Simulated:
    """The static shape of a rest shape in a scene."""

    x: np.ndarray
    """Static shape (N, 3) [m] (resting: in the settled pose, the floor at z = 0)."""
    reference: np.ndarray
    """The rest shape moved rigidly as the body settled (N, 3) [m]: x minus this is the
    elastic displacement (the rest shape itself where nothing rolled)."""
    converged: bool
    """A stable equilibrium was found (a topple with its held static shape counts)."""
    message: str
    held: np.ndarray
    """(N,) bool: the vertices held (floor contacts, or the glued attachment)."""
    iterations: int
    rel_residual: float
    resting: Resting | None = None
    """The resting solve (None in a glued scene)."""
    newton: StaticResult | None = None
    """The last Newton solve."""

    def up(self) -> np.ndarray:
        """The depicted up axis (3,) in the static shape's pose: +z turned by the best-fit
        rotation from the depicted shape to the static shape (the rotation its tilt
        measures); +z in a glued scene.  The rigid-body cross-check simulates the static shape
        as it stands and measures its tilt from this axis, so from the depicted pose."""
        r = self.resting
        if r is None or r.depicted is None:
            return np.array([0.0, 0.0, 1.0])
        return best_fit_rotation(r.depicted, self.x)[:, 2]

    @property
    def unstable(self) -> bool:
        """The solve ended on a saddle (an equilibrium that does not hold)."""
        return self.newton is not None and self.newton.unstable


def simulate(rest: TetMesh, material: Material, scene: Scene = Scene(),
             solver: SolverSettings = SolverSettings(), where: str = "scene",
             depicted: np.ndarray | None = None) -> Simulated:
    """The static shape of ``rest`` (its vertices the stress-free rest shape [m]) under
    gravity in ``scene`` (module docstring); ``depicted`` (N, 3) [m]: the pose tilts are
    measured from (physcomp.fem.resting.rest_on_floor; default the rest shape).  Never
    raises for a solve that fails."""
    if scene.glued:
        res, fixed = held_solve(rest, material, scene, solver, where)
        return Simulated(res.x, rest.vertices, res.converged, res.message, fixed,
                         res.iterations, res.rel_residual, None, res)
    resting = rest_on_floor(rest, material, scene, solver, depicted)
    if not resting.toppled:
        return Simulated(resting.x, resting.rest_pose, resting.converged, resting.message,
                         resting.contacts, resting.iterations, resting.rel_residual, resting,
                         resting.newton)
    if resting.tilt is not None:     # it fell over elastically: the shape it fell to
        return Simulated(resting.x, resting.rest_pose, True, resting.message,
                         resting.contacts, resting.iterations, resting.rel_residual, resting)
    res, fixed = held_solve(rest, material, scene, solver, where)
    message = (f"{resting.message}; static shape held at its {int(fixed.sum())} floor "
               f"vertices: {res.message}")
    return Simulated(res.x, rest.vertices, res.converged, message, fixed,
                     resting.iterations + res.iterations, res.rel_residual, resting, res)


def held_solve(rest: TetMesh, material: Material, scene: Scene, solver: SolverSettings,
               where: str = "scene") -> tuple[StaticResult, np.ndarray]:
    """(the Newton solve of ``rest`` from itself with the vertices ``scene`` holds
    (:func:`~physcomp.fem.scene.build_constraints`), that fixed mask (N,) bool)."""
    fixed, ground = build_constraints(rest, scene, material.E, where)
    problem = StaticProblem.create(rest, material, fixed, gravity=scene.gravity, ground=ground)
    return NewtonSolver.for_problem(problem, solver).solve(problem), fixed
