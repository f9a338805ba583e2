"""The scene built on a rest shape by the function the evaluation uses.

The evaluation simulates ``ours`` from the optimized rest shape X under the constraints the
scene builds on X (:func:`physcomp.metrics.evaluation.scene_constraints`): the attachment band
z < min z + fix_below of X, and the ground contact under X (its plane at min z of X, its
sticking vertices those within the support tolerance of it).  The optimize stage solves the
same problem (built by the same function), or what was optimized is not what is evaluated:
:class:`SceneRule` gives the static problem of a rest shape under that construction, and says
whether a rest shape's construction is the one a problem was built with (inverse statics moves
the rest shape, so the band can gain or lose vertices; the driver then solves again with the
new construction).
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.evaluation import scene_constraints


class SceneRule:
    """Static problems of rest shapes of one mesh under one scene; one Newton solver (one
    symbolic factorization) per attachment, reused for every rest shape with it."""

    def __init__(self, mesh: TetMesh, material: Material, scene: Scene,
                 solver: SolverSettings = SolverSettings(), deadline: float | None = None):
        self.mesh = mesh
        self.material = material
        self.scene = scene
        self.settings = solver
        self.deadline = deadline
        """The stage's time budget for every solve of its solvers (NewtonSolver.deadline)."""
        self._problems: dict[bytes, StaticProblem] = {}
        self._solvers: dict[tuple[bytes, bool], NewtonSolver] = {}
        self._last: tuple[np.ndarray, StaticProblem] | None = None
        self._floor: np.ndarray | None = None
        """Resting, while a goal is realized (:meth:`holding_floor`): its floor vertices
        (N,) bool, held whatever the rest shape."""

    @contextlib.contextmanager
    def holding_floor(self, floor: np.ndarray | None):
        """Within the block, the resting holding model holds the floor vertices ``floor``
        (N,) bool on every rest shape (None: the floor band of each rest shape): a goal's
        floor vertices, which a band rebuilt on each rest shape X would gain and lose as the
        pre-sag of X moves them (a narrow band: inverse statics then chases its own held
        set).  Glued scenes: nothing changes (their band is the rest shape's)."""
        if self.scene.glued or floor is None:
            yield
            return
        self._floor, self._last = np.asarray(floor, dtype=bool), None
        try:
            yield
        finally:
            self._floor, self._last = None, None

    def problem(self, X: np.ndarray) -> StaticProblem:
        """The static problem of the stress-free rest shape X (N, 3) [m] under the scene
        built on X (fixed vertices held where a solve's start has them: at X).  The last one
        is remembered: asking again for the same X costs nothing."""
        if self._last is not None and np.array_equal(self._last[0], X):
            return self._last[1]
        problem = self._build(X)
        self._last = (np.array(X, copy=True), problem)
        return problem

    def _build(self, X: np.ndarray) -> StaticProblem:
        rest = self.mesh.with_vertices(X)
        fixed, ground = scene_constraints(rest, self.scene, self.material, "optimize")
        if self._floor is not None:
            fixed = self._floor
        key = np.packbits(fixed).tobytes()
        if key not in self._problems:
            self._problems[key] = StaticProblem.create(self.mesh, self.material, fixed,
                                                       gravity=self.scene.gravity)
        base = dataclasses.replace(self._problems[key], ground=ground)
        return base.with_rest_positions(X)

    def solver(self, problem: StaticProblem, budgeted: bool = True) -> NewtonSolver:
        """The Newton solver of the problem's attachment (made once per attachment): one that
        stops at the stage's deadline for the search and refinement, or (``budgeted`` false)
        one without, for the solves every result needs (the baseline, the verification)."""
        key = (np.packbits(problem.fixed).tobytes(), budgeted)
        if key not in self._solvers:
            self._solvers[key] = NewtonSolver.for_problem(
                self._problems[key[0]], self.settings, self.deadline if budgeted else None)
        return self._solvers[key]

    def agrees(self, problem: StaticProblem, X: np.ndarray, tol: float) -> bool:
        """Whether the scene built on X has the attachment and contact of ``problem``: the same
        fixed and sticking vertices, the ground plane and anchors within ``tol`` [m]."""
        other = self.problem(X)
        if not np.array_equal(other.fixed, problem.fixed):
            return False
        a, b = problem.ground, other.ground
        if a is None or b is None:
            return a is b
        return (np.array_equal(a.stick, b.stick) and abs(a.z0 - b.z0) <= tol
                and bool(np.all(np.abs(a.anchor_xy - b.anchor_xy) <= tol)))


def holding(fixed: np.ndarray, gravity=None) -> Scene:
    """The scene that holds the vertices of the mask ``fixed`` (N,) bool and nothing else (no
    attachment rule, no contact); gravity (3,) [m/s^2] default the scene's."""
    extra = {} if gravity is None else {"gravity": tuple(gravity)}
    return Scene(fix_below=None, fixed_vertices=tuple(int(i) for i in np.flatnonzero(fixed)),
                 contact=False, **extra)
