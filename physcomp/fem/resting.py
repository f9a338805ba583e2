"""The object resting on a floor (SPEC sections 2-4): the default scene.

The floor is the plane z = 0 under the lowest point; it pushes, never pulls, and holds what
touches it by sticking friction.  A resting solve of a stress-free rest shape X (N, 3):

1. Rigid settling (:func:`settle_rigid`), where the support is lost: the body, rigid, rolls
   quasi-statically on its convex hull: while the ground projection of its centre of mass
   lies outside the support (the hull of the vertices on the floor), it turns about the
   support's edge or vertex nearest to it, towards it, until another vertex touches; it
   settles where the projection lies inside.  It runs first where the rest shape's floor
   vertices are a point or an edge, and after an elastic round whose static shape's centre
   of mass left its support; one that would turn more than ``max_tilt_deg`` from its
   depicted pose topples (said at once).
2. Elastic active set (:func:`rest_on_floor`): the holding model's floor vertices (within
   ``hold_band`` of the floor, the band widened where they span too little:
   physcomp.fem.scene.floor_vertices) are the first sticking contacts, held on the floor
   where they touch (all three DOFs: on the plane and, sticking, against sliding, which also
   holds the horizontal translation and the spin a floor alone leaves free); their reactions
   are the residuals of those eliminated DOFs.  Under the other vertices the floor is a stiff
   one-sided spring (penalty, ``contact_stiffness`` E h per vertex, frictionless), which
   carries what the sag brings down to it.  A sticking contact whose normal reaction pulls
   is released and the solve repeated.  A contact set whose support no longer holds the
   (deformed) centre of mass -- shrunk to a segment or a point, or the sag moved the centre
   off it -- rolls rigidly again (step 1, from the deformed shape) and the elastic solve
   goes on from there.  A static shape turned more than ``max_tilt_deg`` from its depicted
   pose (tipped, or bent over under its weight) topples.
3. The equilibrium counts only where the exact Hessian with the contacts held is positive
   definite (a stable equilibrium); the tangential reactions above ``friction`` times the
   normal ones are counted as slips.

By moment balance, compressive normal reactions put the centre of mass inside the hull of
the contacts that carry them, so the margin is that of the accepted equilibrium itself.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from physcomp.fem import compiled
from physcomp.fem.contact import GroundContact, ground_contact
from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.scene import Scene, floor_vertices
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.fem.support import closest_point, hull_2d
from physcomp.mesh.tetmesh import TetMesh

#: Rolls of one rigid settling before it gives up (each turns onto a new hull vertex).
MAX_ROLLS = 500

#: Largest vertex move of one Newton step of the resting solves, a fraction of the mesh's
#: bounding-box diagonal (SolverSettings.max_step_ratio, at most): the steps stay on the
#: near side of the barrier of tipping over.
MAX_STEP = 0.01


@dataclass(frozen=True)
class Pose:
    """A rigid motion p -> R p + t of a body, and how it was reached."""

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    """Rotation (3, 3)."""
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Translation (3,) [m]."""
    max_tilt_deg: float = 0.0
    """Largest tilt on the way [deg]."""
    toppled: bool = False
    """The roll passed the largest tilt allowed (or found no support)."""
    rolls: int = 0

    def apply(self, p: np.ndarray) -> np.ndarray:
        """The points (M, 3) moved by the pose."""
        return p @ self.R.T + self.t

    def then(self, other: "Pose") -> "Pose":
        """This motion followed by ``other``."""
        return Pose(other.R @ self.R, other.R @ self.t + other.t,
                    max(self.max_tilt_deg, other.max_tilt_deg), self.toppled or other.toppled,
                    self.rolls + other.rolls)

    @property
    def tilt_deg(self) -> float:
        """Angle between the body's depicted up axis and +z [deg]."""
        return tilt_of(self.R)


def tilt_of(R: np.ndarray) -> float:
    """Tilt [deg] of a rotation (3, 3): the angle it turns +z by."""
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` [rad] about the unit ``axis`` (3,) (Rodrigues)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def settle_rigid(points: np.ndarray, com: np.ndarray, touch: float, max_tilt_deg: float,
                 support: np.ndarray | None = None,
                 start: np.ndarray | None = None) -> tuple[Pose, float]:
    """Roll a rigid body (its points (M, 3) [m], centre of mass com (3,) [m]) on the floor
    z = 0 until its centre of mass projects inside its support (module docstring, step 1).

    touch [m]: a point within it of the floor touches; support: a bool mask (M,) of the
    points that carry it at first (default: those touching); start: the rotation (3, 3) the
    points are already turned by from the depicted pose (its tilt counts).  Returns (the pose
    that moves ``points`` to rest with min z = 0, the signed margin [m] of the centre of mass
    on the first support: negative where the body had to roll).
    """
    start = np.eye(3) if start is None else start
    p = np.vstack([points, com])
    pose = Pose(t=np.array([0.0, 0.0, -points[:, 2].min()]))
    p = pose.apply(p)
    base = p[:-1, 2] <= touch if support is None else np.asarray(support, dtype=bool)
    first = None
    for _ in range(MAX_ROLLS):
        q, margin = closest_point(p[-1, :2], hull_2d(p[:-1][base, :2]))
        first = margin if first is None else first
        d = p[-1, :2] - q
        if margin > 0 or not np.linalg.norm(d) > 0:   # inside, or exactly over its boundary
            return pose, first
        d /= np.linalg.norm(d)
        s = (p[:-1, :2] - q) @ d
        ahead = s > touch
        if not ahead.any():                    # nothing ahead stops it: it rolls over
            return dataclasses.replace(pose, toppled=True, max_tilt_deg=90.0), first
        theta = float(np.arctan2(np.maximum(p[:-1, 2][ahead], 0.0), s[ahead]).min())
        R = _rotation(np.array([-d[1], d[0], 0.0]), theta)      # z x d: tips towards d
        q3 = np.array([q[0], q[1], 0.0])
        step = Pose(R, q3 - R @ q3)
        p = step.apply(p)
        lift = Pose(t=np.array([0.0, 0.0, -p[:-1, 2].min()]))
        p = lift.apply(p)
        pose = pose.then(step).then(lift)
        tilt = tilt_of(pose.R @ start)
        pose = dataclasses.replace(pose, max_tilt_deg=max(pose.max_tilt_deg, tilt),
                                   rolls=pose.rolls + 1, toppled=tilt > max_tilt_deg)
        if pose.toppled:
            return pose, first
        base = p[:-1, 2] <= touch
    return dataclasses.replace(pose, toppled=True), first


@dataclass(frozen=True, eq=False)
class Resting:
    """A resting solve: the static shape in its settled pose, its contacts and verdict."""

    x: np.ndarray
    """Static shape (N, 3) [m] in the settled pose (the floor at z = 0)."""
    rest_pose: np.ndarray
    """The rest shape (N, 3) [m] moved rigidly to the settled pose."""
    pose: Pose
    """The rigid motion from the depicted rest shape to ``rest_pose``."""
    converged: bool
    """A stable equilibrium with compressive reactions was found (False also for a topple)."""
    toppled: bool
    """The body has no resting equilibrium within ``max_tilt_deg`` of its depicted pose."""
    stable: bool | None
    """Whether the exact Hessian with the contacts held is positive definite (None: no
    equilibrium to test)."""
    message: str
    contacts: np.ndarray
    """(N,) bool: the vertices held on the floor."""
    reactions: np.ndarray
    """Floor forces on the vertices (N, 3) [N] (zero off the contacts)."""
    margin_m: float
    """Signed distance of the centre of mass's ground projection to the boundary of the hull
    of the vertices carrying a reaction [m], positive inside; for a topple, on the support
    the body started from (negative)."""
    support: np.ndarray
    """That hull (K, 2) [m]."""
    com: np.ndarray
    """Centre of mass of x (3,) [m]."""
    slips: int = 0
    """Contacts whose tangential reaction exceeds friction times the normal one."""
    rounds: int = 0
    """Contact-set rounds (elastic solves)."""
    iterations: int = 0
    """Newton iterations of all rounds."""
    rel_residual: float = float("nan")
    newton: StaticResult | None = field(default=None, repr=False)
    """The last elastic solve."""

    depicted: np.ndarray | None = field(default=None, repr=False)
    """The shape as depicted (N, 3) [m] that the tilts are measured from."""
    tilt: float | None = None
    """Tilt of the static shape from the depicted rest shape [deg]: the rotation of the
    best-fit rigid motion between them (:func:`shape_tilt`), which adds to the rigid
    settling the rotation of the elastic solve (None: the rigid pose's)."""

    @property
    def tilt_deg(self) -> float:
        """Tilt of the settled static shape from the depicted pose [deg]."""
        return self.pose.tilt_deg if self.tilt is None else self.tilt

    @property
    def standable(self) -> bool:
        """SPEC 4.3: a stable equilibrium on compressive reactions within the tilt allowed,
        the centre of mass strictly inside the support."""
        return bool(self.converged and not self.toppled and self.margin_m > 0)


def best_fit_rotation(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The rotation R (3, 3) that best takes the shape X (N, 3) to x (N, 3) about their
    centroids (Kabsch): x - mean(x) ~ (X - mean(X)) R^T."""
    A, B = X - X.mean(axis=0), x - x.mean(axis=0)
    U, _, Vt = np.linalg.svd(B.T @ A)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def shape_tilt(X: np.ndarray, x: np.ndarray) -> float:
    """Tilt [deg] of the best-fit rotation taking the shape X (N, 3) to x (N, 3)."""
    return tilt_of(best_fit_rotation(X, x))


def element_masses(X: np.ndarray, tets: np.ndarray, rho: float) -> np.ndarray:
    """Tet masses (Z,) [kg] of the rest shape X (N, 3): rho times the rest volumes."""
    e = X[tets[:, 1:]] - X[tets[:, :1]]
    return rho * np.abs(np.linalg.det(e)) / 6.0


def pull_force(masses: np.ndarray, scene: Scene) -> float:
    """The normal reaction [N] below minus which a contact pulls: ``scene.pull_tol`` of the
    weight of the element masses (Z,) [kg]."""
    return scene.pull_tol * float(masses.sum() * np.linalg.norm(scene.gravity))


def mass_centre(x: np.ndarray, tets: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Centre of mass (3,) [m] of positions x (N, 3), tet masses (Z,) at tet centroids."""
    return masses @ x[tets].mean(axis=1) / masses.sum()


def reactions(problem: StaticProblem, x: np.ndarray) -> np.ndarray:
    """The net force f_int - f_ext (N, 3) [N] at every vertex at x (N, 3): at an equilibrium
    with some vertices held, the forces the supports exert on them (zero elsewhere up to the
    solve's tolerance); +z pushes up."""
    rest, tets = problem.rest, problem.mesh.tets
    fe = compiled.element_forces(x - problem.reference, tets, rest.G, rest.W,
                                 problem.strain_offset, problem.mu, problem.lam_s,
                                 np.empty((len(tets), 4, 3)))
    f = np.zeros_like(x)
    np.add.at(f, tets, fe)
    return f - problem.f_ext


@dataclass
class _Floor:
    """The fixed data of one resting solve."""

    mesh: TetMesh
    material: Material
    scene: Scene
    solver: SolverSettings
    masses: np.ndarray
    """Tet masses (Z,) [kg]."""
    touch: float
    """Touching distance [m]."""
    pull: float
    """A normal reaction below -pull [N] pulls (Scene.pull_tol times the weight)."""
    depicted: np.ndarray
    """The shape (N, 3) [m] whose pose tilts are measured from: the depicted one."""
    k_floor: float
    """Stiffness of the floor's guarding spring per vertex [N/m] (physcomp.fem.contact:
    ``contact_stiffness`` E h)."""


def rest_on_floor(mesh: TetMesh, material: Material, scene: Scene = Scene(),
                  solver: SolverSettings = SolverSettings(),
                  depicted: np.ndarray | None = None) -> Resting:
    """The resting equilibrium of ``mesh`` (its vertices the stress-free rest shape [m]) on
    the floor under its lowest point (module docstring).  ``depicted`` (N, 3) [m]: the shape
    as depicted, from which the static shape's tilt is measured (default: the rest shape; an
    optimized rest shape is pre-deformed against its sag, and its target is the pose it is
    meant to stand in).  Never raises for a shape that does not stand or whose solve fails:
    the result says so."""
    X, tets = mesh.vertices, mesh.tets
    size = float(np.ptp(X, axis=0).max()) or 1.0
    masses = element_masses(X, tets, material.rho)
    k_floor = ground_contact(X, tets, material.E, tol=0.0,
                             stiffness=scene.contact_stiffness).k_normal
    floor = _Floor(mesh, material, scene, solver, masses, scene.touch_tol * size,
                   pull_force(masses, scene), X if depicted is None else depicted, k_floor)
    pose = Pose(t=np.array([0.0, 0.0, -X[:, 2].min()]))
    Xp = pose.apply(X)
    band = floor_vertices(Xp, scene)
    first = closest_point(mass_centre(Xp, tets, masses)[:2], hull_2d(Xp[band, :2]))[1]
    if len(hull_2d(Xp[band, :2])) < 3:      # a point or an edge: it rolls onto its hull first
        pose, first = settle_rigid(X, mass_centre(X, tets, masses), floor.touch,
                                   scene.max_tilt_deg)
        if pose.toppled:
            return _toppled(floor, pose, pose.apply(X), first, 0, 0,
                            f"topples: rolls past {scene.max_tilt_deg:g} deg on its hull")
        Xp = pose.apply(X)
        band = Xp[:, 2] <= floor.touch
    return _active_set(floor, pose, Xp, band, first)


def _active_set(floor: _Floor, pose: Pose, Xp: np.ndarray, band: np.ndarray,
                first: float) -> Resting:
    """The elastic active-set rounds (module docstring, 2-3) from the rest pose Xp (N, 3) on
    the floor, its vertices ``band`` (N,) bool the first sticking contacts.

    Each round holds the sticking contacts and lets the floor carry the other vertices as a
    stiff one-sided spring (:func:`_floor_solve`), and releases the sticking contacts that
    pull.  The first round deforms the body before any rigid roll: a soft rest shape made
    to deform into a standing one (the optimizer's) gets there long before it could tip, its
    elastic time scale far below that of tipping."""
    # The band is held where it is (within hold_band of the floor, as the holding model
    # holds it): put down, a designed rest shape's floor would be moved off its design.
    x, contacts, iterations, tets = Xp.copy(), band, 0, floor.mesh.tets
    seen = set()
    for rounds in range(1, floor.scene.active_set_rounds + 1):
        com = mass_centre(x, tets, floor.masses)
        carrying = contacts | (x[:, 2] < 0.0)     # the sticking contacts and the floor's spring
        if rounds > 1 and closest_point(com[:2], hull_2d(x[carrying, :2]))[1] <= 0:
            step, _ = settle_rigid(x, com, floor.touch, floor.scene.max_tilt_deg, contacts, pose.R)
            pose = pose.then(step)
            if step.toppled or step.rolls == 0:
                return _toppled(floor, pose, step.apply(x), first, rounds, iterations,
                                "topples: its contacts cannot carry it (the sag moves the centre "
                                "of mass off its support)" + (f" and it rolls past "
                                f"{floor.scene.max_tilt_deg:g} deg" if step.toppled else ""))
            Xp, (x, contacts) = step.apply(Xp), _touching(step.apply(x), floor.touch)
        key = np.packbits(contacts).tobytes()
        if key in seen:
            return _failed(floor, pose, x, contacts, rounds, iterations,
                           "the contact set cycles (no resting equilibrium found)")
        seen.add(key)
        res, problem = _floor_solve(floor, Xp, x, contacts)
        iterations += res.iterations
        if not res.converged:
            return _failed(floor, pose, res.x, contacts, rounds, iterations,
                           f"static solve did not converge: {res.message}", res)
        tilt = shape_tilt(floor.depicted, res.x)
        if tilt > floor.scene.max_tilt_deg:     # it fell over (bent or tipped): said at once
            return _fallen(floor, pose, res.x, Xp, contacts, tilt, (rounds, iterations))
        x, carried = res.x, contacts | (res.x[:, 2] < 0.0)
        R = np.where(carried[:, None], reactions(problem, res.x), 0.0)
        pulling = contacts & (R[:, 2] < -floor.pull)
        if not pulling.any():
            return _accepted(floor, pose, x, Xp, carried, R, (rounds, iterations), res)
        contacts = contacts & ~pulling
        if not contacts.any():        # every sticking contact pulls: the spring's carry it
            x, contacts = _touching(x, 0.0, carried & ~pulling)
    return _failed(floor, pose, x, contacts, rounds, iterations,
                   f"the contact set did not settle in {floor.scene.active_set_rounds} rounds")


def _floor_solve(floor: _Floor, Xp: np.ndarray, x: np.ndarray,
                 contacts: np.ndarray) -> tuple[StaticResult, StaticProblem]:
    """The static solve of the settled rest pose Xp (N, 3) from x (N, 3) with the sticking
    contacts (N,) bool held and the floor a stiff one-sided spring under the other vertices
    (``floor.k_floor`` per vertex, no friction: their penetration is their share of the
    weight over k, under a micrometre at 5 cm), and its problem.  The spring also keeps the
    Newton path from passing through the floor: held at a few points of a near-flat sole, a
    solve without it swings the body about them, down to hanging upside down from them (the
    armadillo of the shared meshes on 3 vertices: 176 deg)."""
    guard = GroundContact(0.0, floor.k_floor, 0.0, np.empty(0, dtype=np.int64), np.empty((0, 2)))
    problem = StaticProblem.create(floor.mesh.with_vertices(Xp), floor.material, contacts,
                                   gravity=floor.scene.gravity, ground=guard)
    # Straight Newton steps: the rotation-aware path does not see the spring's kinks.
    settings = dataclasses.replace(floor.solver, rotation_aware=False,
                                   max_step_ratio=min(MAX_STEP, floor.solver.max_step_ratio))
    return solve_ramped(problem, x, settings, floor.scene.gravity_ramp), problem


def _touching(x: np.ndarray, touch: float,
              contacts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x (N, 3) with the vertices within ``touch`` [m] of the floor (or those of the mask
    ``contacts`` (N,) bool) put on it, their mask)."""
    contacts = x[:, 2] <= touch if contacts is None else contacts
    x = x.copy()
    x[contacts, 2] = 0.0
    return x, contacts


def solve_ramped(problem: StaticProblem, x0: np.ndarray, settings: SolverSettings,
                 ramp: int) -> StaticResult:
    """The static solve of ``problem`` from x0 (N, 3); where one step fails (not for a saddle),
    gravity is applied in ``ramp`` load steps, each started from the last."""
    newton = NewtonSolver.for_problem(problem, settings)
    res = newton.solve(problem, x0)
    if res.converged or res.unstable or ramp <= 1:
        return res
    x, iterations = x0, res.iterations
    for k in range(1, ramp + 1):
        step = dataclasses.replace(problem, gravity=problem.gravity * (k / ramp))
        out = newton.solve(step, x)
        iterations += out.iterations
        if not out.converged:
            return dataclasses.replace(out, iterations=iterations, message=(
                f"{res.message}; ramped gravity, step {k}/{ramp}: {out.message}"))
        x = out.x
    return dataclasses.replace(out, iterations=iterations,
                               message=f"{out.message} (gravity ramped in {ramp} steps)")


def _accepted(floor: _Floor, pose: Pose, x: np.ndarray, Xp: np.ndarray, contacts: np.ndarray,
              R: np.ndarray, counts: tuple[int, int], res: StaticResult) -> Resting:
    """The resting equilibrium found (``counts``: its active-set rounds and Newton
    iterations): its support, margin and slips."""
    rounds, iterations = counts
    tilt = shape_tilt(floor.depicted, x)
    carrying = contacts & (R[:, 2] > floor.pull)
    com = mass_centre(x, floor.mesh.tets, floor.masses)
    support = hull_2d(x[carrying if carrying.any() else contacts, :2])
    margin = closest_point(com[:2], support)[1]
    slips = int(np.sum(contacts & (np.linalg.norm(R[:, :2], axis=1)
                                   > floor.scene.friction * R[:, 2] + floor.pull)))
    return Resting(depicted=floor.depicted, x=x, rest_pose=Xp, pose=pose, converged=True,
                   toppled=False, stable=True,
                   message=f"rests on {int(carrying.sum())} of {int(contacts.sum())} contacts "
                           f"after {rounds} round(s), tilted {tilt:.3g} deg", tilt=tilt,
                   contacts=contacts, reactions=R, margin_m=margin, support=support, com=com,
                   slips=slips, rounds=rounds, iterations=iterations,
                   rel_residual=res.rel_residual, newton=res)


def _fallen(floor: _Floor, pose: Pose, x: np.ndarray, Xp: np.ndarray, contacts: np.ndarray,
            tilt: float, counts: tuple[int, int]) -> Resting:
    """A topple found by the elastic solve: the static shape x (N, 3) on its contacts turned
    ``tilt`` [deg] from its depicted pose, more than ``max_tilt_deg`` (a body held at a few
    sticking points that swings down about them, or one that bends over under its weight:
    it falls over)."""
    first = closest_point(mass_centre(Xp, floor.mesh.tets, floor.masses)[:2],
                          hull_2d(x[contacts, :2]))[1]
    out = _toppled(floor, pose, x, min(first, -0.0), *counts,
                   f"topples: the static shape on its {int(contacts.sum())} contacts turns "
                   f"{tilt:.3g} deg from its depicted pose (more than "
                   f"{floor.scene.max_tilt_deg:g}): it tips or bends over under its weight")
    return dataclasses.replace(out, tilt=tilt)


def _toppled(floor: _Floor, pose: Pose, x: np.ndarray, first: float, rounds: int,
             iterations: int, message: str) -> Resting:
    """A body with no resting equilibrium within the tilt allowed (x: its last pose)."""
    com = mass_centre(x, floor.mesh.tets, floor.masses)
    contacts = x[:, 2] <= x[:, 2].min() + floor.touch
    return Resting(depicted=floor.depicted, x=x, rest_pose=pose.apply(floor.mesh.vertices),
                   pose=pose, converged=False, toppled=True, stable=None, message=message, contacts=contacts,
                   reactions=np.zeros_like(x), margin_m=min(first, -0.0),
                   support=hull_2d(x[contacts, :2]), com=com, rounds=rounds,
                   iterations=iterations)


def _failed(floor: _Floor, pose: Pose, x: np.ndarray, contacts: np.ndarray, rounds: int,
            iterations: int, message: str, res: StaticResult | None = None) -> Resting:
    """A resting solve that found no equilibrium (a saddle, a solve that did not converge)."""
    com = mass_centre(x, floor.mesh.tets, floor.masses)
    stable = False if res is not None and res.unstable else None
    return Resting(depicted=floor.depicted, x=x, rest_pose=pose.apply(floor.mesh.vertices),
                   pose=pose, converged=False, toppled=False, stable=stable, message=message, contacts=contacts,
                   reactions=np.zeros_like(x), margin_m=float("nan"),
                   support=hull_2d(x[contacts, :2]), com=com, rounds=rounds,
                   iterations=iterations, newton=res,
                   rel_residual=res.rel_residual if res is not None else float("nan"))
