"""Scenes: the external forces and constraints a simulation models.

Gravity is always on.  The default scene (``kind: resting``, SPEC section 2) is the object
resting on the floor z = 0 under its lowest point, nothing glued: unilateral contact by an
active set with sticking friction (:mod:`physcomp.fem.resting`).  The reference code's scene
(``kind: glued``) fixes vertices by rule (``fix_below``: within that height of the lowest
point) or by explicit vertex indices (``fixed_vertices``, which make a scene glued whatever
its kind), optionally with penalty ground contact for the rest; a glued scene with no fixed
vertex needs that contact, otherwise the body floats freely and has no static equilibrium
(refused with a clear error).  The library reads no files here: a vertex-list file is read
by ``pipelines.scenes.read_vertex_list``.  The settings (:class:`Scene`, :data:`GRAVITY`,
:data:`CONTACT_TOL`, :data:`FRICTION`) are :mod:`physcomp.fem.scene_settings`'s, light for the
command line.
"""

from __future__ import annotations

import numpy as np

from physcomp.errors import ConfigError
from physcomp.fem.contact import ground_contact
# the scene's settings and constants, here beside the array code that uses them
from physcomp.fem.scene_settings import CONTACT_TOL, FRICTION, GRAVITY, Scene  # noqa: F401
from physcomp.fem.support import hull_2d, polygon_area
from physcomp.mesh.tetmesh import TetMesh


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
        if floor.sum() >= MIN_FLOOR and polygon_area(hull) >= (MIN_FLOOR_SPAN * size) ** 2:
            break
        band *= 2.0
    return floor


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
