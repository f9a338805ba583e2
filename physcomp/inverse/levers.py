"""Levers that make a shape stand: deformations of a shape S (N, 3) into a candidate S'.

Each lever prescribes the positions of some vertices and solves the rest of a zone
elastically (a static solve without gravity, S the rest shape, the prescribed and the anchor
vertices held), so the candidate is smooth; one whose solve does not converge or that
inverts a tet is marked not ok (the stable Neo-Hookean energy allows inverted equilibria):

* :func:`lower_feet`: the vertices within a band ``h`` of the bottom, split into connected
  components ("feet"), each foot translated down until its lowest vertex is on the ground
  (z = min z); vertices above ``zone`` h stay.  A short leg of a table gets longer.
* :func:`squash_sole`: the band z in [zmin, zmin + h] mapped affinely into
  [zmin + h - gap, zmin + h] (gap below the support tolerance, so every vertex of the band
  touches the ground); vertices above ``zone`` h stay.  Like cutting off the bottom h,
  without removing elements: a point or edge contact becomes a flat sole.
* :func:`lean`: a uniform horizontal body force a (2,) [m/s^2] on the shape, its base held:
  the elastically nearest shape whose centre of mass has moved (a uniform acceleration is
  exactly the Lagrange multiplier of a centre-of-mass constraint on the elastic energy).

The heights are in metres; which lever and which height a shape takes is decided in
:mod:`physcomp.inverse.standing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import GRAVITY
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.mesh.tetmesh import TetMesh, signed_volumes


@dataclass(frozen=True, eq=False)
class Deformation:
    """One candidate of a lever."""

    lever: str
    """'none', 'feet', 'squash', 'lean', a band lever followed by the lean ('squash+lean'),
    'carve', or 'carve+' one of those (the lever on the carved body)."""
    shape: np.ndarray
    """The deformed shape S' (N, 3) [m]."""
    ok: bool
    """The elastic solve converged and no tet is inverted."""
    message: str = ""
    height_m: float = 0.0
    """Band height h of the feet or squash lever [m] (0: none)."""
    accel: float = 0.0
    """Magnitude of the lean's horizontal acceleration [m/s^2] (0: none)."""
    carving: object = None
    """The carved body (physcomp.inverse.carve.Carving) whose vertices ``shape`` gives, for
    the levers 'carve' and 'carve+...'; None: the input mesh."""


def elastic_fill(mesh: TetMesh, material: Material, rest: np.ndarray, held: np.ndarray,
                 x0: np.ndarray, solver: SolverSettings, accel=None) -> StaticResult:
    """Static solve of the free vertices of ``rest`` (N, 3) [m] taken stress-free, the ``held``
    (N,) bool vertices where ``x0`` (N, 3) puts them; no gravity, or the uniform acceleration
    ``accel`` (3,) [m/s^2] as the only load.  Tolerance relative to the shape's weight."""
    problem = StaticProblem.create(mesh, material, held, rest_vertices=rest,
                                   gravity=GRAVITY if accel is None else accel)
    newton = NewtonSolver.for_problem(problem, solver)
    if accel is None:
        return newton.solve(problem, x0, with_gravity=False)
    # The weight's norm sets the tolerance scale of a gravity-free solve; keep that scale.
    scale = np.linalg.norm(accel) / np.linalg.norm(GRAVITY)
    return newton.solve(problem, x0, tol=solver.tol / max(scale, 1e-12))


def _outcome(lever: str, res: StaticResult, tets: np.ndarray, **params) -> Deformation:
    ok = bool(res.converged and signed_volumes(res.x, tets).min() > 0)
    message = "" if ok else (res.message if not res.converged else "a tet is inverted")
    return Deformation(lever, res.x, ok, message, **params)


def band_components(tets: np.ndarray, band: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the ``band`` (N,) bool vertices through the tet edges between
    them: (count, labels (B,) of the band's vertices in index order)."""
    idx = np.flatnonzero(band)
    local = np.full(len(band), -1)
    local[idx] = np.arange(len(idx))
    pairs = np.concatenate([tets[:, [i, j]] for i in range(4) for j in range(i + 1, 4)])
    pairs = pairs[band[pairs[:, 0]] & band[pairs[:, 1]]]
    graph = sp.coo_matrix((np.ones(len(pairs)), (local[pairs[:, 0]], local[pairs[:, 1]])),
                          shape=(len(idx), len(idx)))
    return connected_components(graph, directed=False)


def lower_feet(mesh: TetMesh, S: np.ndarray, material: Material, h: float, zone: float,
               solver: SolverSettings) -> Deformation:
    """Each foot (component of the band z < zmin + h of S (N, 3)) translated down to the
    ground; the vertices above zmin + zone h held at S; the zone between solved elastically."""
    z = S[:, 2]
    zmin = float(z.min())
    band = z < zmin + h
    _, labels = band_components(mesh.tets, band)
    lowest = np.full(labels.max() + 1, np.inf)
    np.minimum.at(lowest, labels, z[band])
    x0 = S.copy()
    x0[band, 2] -= (lowest - zmin)[labels]
    if not np.any(lowest > zmin):
        return Deformation("feet", S.copy(), False, "every foot already touches the ground",
                           height_m=h)
    held = band | (z > zmin + zone * h)
    return _outcome("feet", elastic_fill(mesh, material, S, held, x0, solver), mesh.tets,
                    height_m=h)


def squash_sole(mesh: TetMesh, S: np.ndarray, material: Material, h: float, gap: float,
                zone: float, solver: SolverSettings) -> Deformation:
    """The band z <= zmin + h of S (N, 3) mapped affinely into [zmin + h - gap, zmin + h]; the
    vertices above zmin + zone h held at S; the zone between solved elastically."""
    z = S[:, 2]
    zmin = float(z.min())
    band = z <= zmin + h
    x0 = S.copy()
    x0[band, 2] = zmin + h - gap + (z[band] - zmin) * (gap / h)
    held = band | (z > zmin + zone * h)
    return _outcome("squash", elastic_fill(mesh, material, S, held, x0, solver), mesh.tets,
                    height_m=h)


def lean(mesh: TetMesh, S: np.ndarray, material: Material, base: np.ndarray, accel: np.ndarray,
         x0: np.ndarray, solver: SolverSettings) -> Deformation:
    """S (N, 3) under the horizontal acceleration ``accel`` (2,) [m/s^2] alone, the ``base``
    (N,) bool vertices held; warm-started from x0 (N, 3)."""
    a = np.array([accel[0], accel[1], 0.0])
    res = elastic_fill(mesh, material, S, base, np.where(base[:, None], S, x0), solver, accel=a)
    return _outcome("lean", res, mesh.tets, accel=float(np.linalg.norm(accel)))
