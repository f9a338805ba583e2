"""Scenes: the external forces and constraints a simulation models.

Gravity is always on.  The default scene (``kind: resting``, SPEC section 2) is the object
resting on the floor z = 0 under its lowest point, nothing glued: unilateral contact by an
active set with sticking friction (:mod:`physcomp.fem.resting`).  The reference code's scene
(``kind: glued``) fixes vertices by rule (``fix_below``: within that height of the lowest
point) or by explicit vertex indices (``fixed_vertices``, which make a scene glued whatever
its kind), optionally with penalty ground contact for the rest; a glued scene with no fixed
vertex needs that contact, otherwise the body floats freely and has no static equilibrium
(refused with a clear error).  The library reads no files here: a vertex-list file is read
by ``pipelines.scenes.read_vertex_list``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from physcomp.fem.contact import ground_contact
from physcomp.errors import ConfigError, InvalidValue
from physcomp.fem.support import hull_2d
from physcomp.mesh.tetmesh import TetMesh

GRAVITY = (0.0, 0.0, -9.8)
"""Gravitational acceleration [m/s^2], up is +z (SPEC): the default of Scene.gravity and of
every library function that takes a gravity."""

CONTACT_TOL = 1.0e-3
"""Height above the lowest point within which a vertex touches the ground [m] (SPEC metric 3):
the default of Scene.contact_tol, which the contact penalty, the standing loss and the
standability metric all take."""


FRICTION = 0.5
"""Default sticking-friction coefficient of the floor [-] (SPEC section 2): a mid value for
plastics and resins on wood or laminate (dry static coefficients 0.3-0.6); the reference used
0.1 in rigid-IPC, which lets bases slide that a table would hold.  A recorded setting."""


@dataclass(frozen=True)
class Scene:
    """Forces and constraints of a static simulation."""

    gravity: tuple[float, ...] = GRAVITY
    """Gravitational acceleration [m/s^2]; up is +z."""
    fix_below: float | None = 5.0e-3
    """Fix the vertices with z < min z + fix_below [m] (SPEC ground attachment); null: no rule."""
    fixed_vertices: tuple[int, ...] | None = None
    """0-based indices of the vertices to fix (replaces the fix_below rule); a manifest or
    ``--fixed`` gives them as a file, read by pipelines.scenes."""
    contact: bool = True
    """Penalty ground contact under the rest shape (physcomp.fem.contact), as every profile of
    ``physcomp run`` models it; with fix_below null and no fixed_vertices the shape rests on
    the ground instead of being attached to it."""
    contact_tol: float = CONTACT_TOL
    """Vertices within this height of the lowest point touch the ground [m]: they stick to it
    under contact (the rest shape), and they span the support polygon of the standing loss
    and of the standability metric (the static shape)."""
    contact_stiffness: float = 100.0
    """Penalty stiffness per vertex, as a multiple of E times the mean edge length [-]."""
    kind: Literal["resting", "glued"] = "resting"
    """``resting``: on the floor, nothing glued (physcomp.fem.resting; fix_below and contact
    are then unused); ``glued``: the reference's attachment (fix_below or fixed_vertices)."""
    friction: float = FRICTION
    """Sticking-friction coefficient of the floor [-] (:data:`FRICTION`); a contact whose
    tangential reaction exceeds it times the normal one is reported as a slip."""
    touch_tol: float = 1.0e-6
    """A vertex within this fraction of the size (longest bounding-box side) of the floor
    touches it, in the rigid settling and for the first contact set [-] (50 nm at 5 cm)."""
    pull_tol: float = 1.0e-6
    """A contact whose normal reaction is below minus this fraction of the weight pulls
    and is released [-]."""
    hold_band: float = 4.0e-3
    """Resting: the height above the lowest point within which a shape's vertices are its
    floor vertices, a fraction of the size [-] (0.2 mm at 5 cm): what the holding model of
    the optimizer and the material rule holds (:func:`floor_vertices`; the glued band,
    fix_below, is the reference's).  Wide enough that a raw output's sole, flat within a few
    hundred micrometres, holds more than a point (the scans of the shared meshes: 10-222
    vertices at 5 cm, one vertex at 50 um)."""
    active_set_rounds: int = 40
    """Largest number of contact-set changes (releases, joins, rolls) of one resting solve."""
    max_tilt_deg: float = 20.0
    """A body that settles more than this from its depicted pose topples (DSO's rule) [deg];
    the rigid settling stops there and says so."""
    gravity_ramp: int = 4
    """Load steps of gravity (1/n .. n/n) where a resting solve in one step fails [-]."""

    @property
    def glued(self) -> bool:
        """Whether the scene attaches vertices (kind glued, or explicit fixed vertices)."""
        return self.kind == "glued" or self.fixed_vertices is not None

    def __post_init__(self):
        if self.kind not in ("resting", "glued"):
            raise InvalidValue(f"scene kind must be resting or glued, got {self.kind!r}")
        if not (self.friction >= 0 and self.touch_tol > 0 and self.pull_tol > 0):
            raise InvalidValue("friction must be >= 0, touch_tol and pull_tol > 0")
        if not 0 < self.hold_band < 1:
            raise InvalidValue("hold_band must be in (0, 1) (a fraction of the size)")
        if self.active_set_rounds < 1 or self.gravity_ramp < 1 or not 0 < self.max_tilt_deg < 90:
            raise InvalidValue("active_set_rounds, gravity_ramp >= 1 and max_tilt_deg in (0, 90)")
        if len(self.gravity) != 3:
            raise InvalidValue("gravity must have 3 components")
        if self.fix_below is not None and not self.fix_below >= 0:
            raise InvalidValue(f"fix_below must be >= 0 [m], got {self.fix_below}")
        if self.fixed_vertices is not None and any(i < 0 for i in self.fixed_vertices):
            raise InvalidValue("fixed_vertices must be 0-based vertex indices (>= 0)")


def fixed_mask(mesh: TetMesh, scene: Scene, where: str = "scene") -> np.ndarray:
    """Boolean mask (N,) of the vertices held at their position (resting: the holding model's
    floor vertices, :func:`build_constraints`); an index beyond the mesh is a ConfigError
    naming ``where``."""
    mask = np.zeros(mesh.n_vertices, dtype=bool)
    if not scene.glued:
        return floor_vertices(mesh.vertices, scene)
    elif scene.fixed_vertices is not None:
        idx = np.asarray(scene.fixed_vertices, dtype=np.int64)
        if idx.size and idx.max() >= mesh.n_vertices:
            raise ConfigError(f"{where}: fixed vertex index {int(idx.max())} is out of range "
                              f"(the mesh has {mesh.n_vertices} vertices)")
        mask[idx] = True
    elif scene.fix_below is not None:
        z = mesh.vertices[:, 2]
        mask = z < z.min() + scene.fix_below
    return mask


#: Smallest support of the holding model's floor vertices: the side of a square of the same
#: area, a fraction of the size [-].  A point, an edge or a sliver (a tentacle tip's three
#: vertices) would leave the body free to turn about it.
MIN_FLOOR_SPAN = 0.01

#: Fewest floor vertices the holding model holds.
MIN_FLOOR = 3


def floor_vertices(vertices: np.ndarray, scene: Scene) -> np.ndarray:
    """(N,) bool: the floor vertices of a shape (N, 3) [m] in the resting scene's holding
    model, those within ``scene.hold_band`` of the size above its lowest point; the band is
    doubled (at most ten times) until their support spans :data:`MIN_FLOOR_SPAN` of the size."""
    z = vertices[:, 2] - vertices[:, 2].min()
    size = float(np.ptp(vertices, axis=0).max()) or 1.0
    band = scene.hold_band * size
    for _ in range(10):
        floor = z <= band
        hull = hull_2d(vertices[floor, :2])
        if floor.sum() >= MIN_FLOOR and _area(hull) >= (MIN_FLOOR_SPAN * size) ** 2:
            break
        band *= 2.0
    return floor


def _area(polygon: np.ndarray) -> float:
    """Area [m^2] of a polygon (K, 2) (0 for K < 3)."""
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def require_constrained(mask: np.ndarray, where: str = "scene", contact: bool = False) -> None:
    """Refuse a scene with no fixed vertex and no contact (a free body has no equilibrium)
    and one that fixes every vertex (nothing is free to move: a shape lying wholly within
    the ``fix_below`` band)."""
    if not np.any(mask) and not contact:
        raise ConfigError(f"{where}: no vertex is fixed and the scene has no ground contact; "
                          "a free-floating body has no static equilibrium")
    if mask.size and np.all(mask):
        raise ConfigError(f"{where}: every vertex is fixed (the shape lies wholly within the "
                          "fixed band or list), nothing is free to move; lower fix_below "
                          "(--fix-below) or make the shape taller (size_m)")


def build_constraints(mesh: TetMesh, scene: Scene, E: float, where: str = "scene"):
    """What the scene declares for this mesh: (fixed (N,) bool, GroundContact or None).

    Glued: only the terms the scene declares are built; an under-constrained scene is refused.
    Resting: the holding model the optimizer and the material rule work in (SPEC section 3,
    inverse statics in this scene): the floor vertices (:func:`floor_vertices`) held, the
    floor a one-sided penalty spring for the others (frictionless: a spring holding a vertex
    above the floor in place would hold a moment).  The resting equilibrium itself, which every
    verdict and metric comes from, is :func:`physcomp.fem.resting.rest_on_floor`.
    """
    fixed = fixed_mask(mesh, scene, where)
    if not scene.glued:
        return fixed, ground_contact(mesh.vertices, mesh.tets, E, tol=0.0,
                                     stiffness=scene.contact_stiffness)
    require_constrained(fixed, where, scene.contact)
    ground = None
    if scene.contact:
        ground = ground_contact(mesh.vertices, mesh.tets, E, tol=scene.contact_tol,
                                stiffness=scene.contact_stiffness)
    return fixed, ground
