"""Scenes: the external forces and constraints a simulation models.

Gravity is always on.  A scene fixes vertices by rule (``fix_below``: within that
height of the lowest point), by explicit vertex indices, or not at all; a scene
with no fixed vertex needs ground contact, otherwise the body floats freely and
has no static equilibrium (refused with a clear error).  The library reads no
files here: a vertex-list file is read by ``pipelines.scenes.read_vertex_list``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physcomp.fem.contact import ground_contact
from physcomp.errors import ConfigError, InvalidValue
from physcomp.mesh.tetmesh import TetMesh

GRAVITY = (0.0, 0.0, -9.8)
"""Gravitational acceleration [m/s^2], up is +z (SPEC): the default of Scene.gravity and of
every library function that takes a gravity."""

CONTACT_TOL = 1.0e-3
"""Height above the lowest point within which a vertex touches the ground [m] (SPEC metric 3):
the default of Scene.contact_tol, which the contact penalty, the standing loss and the
standability metric all take."""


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

    def __post_init__(self):
        if len(self.gravity) != 3:
            raise InvalidValue("gravity must have 3 components")
        if self.fix_below is not None and not self.fix_below >= 0:
            raise InvalidValue(f"fix_below must be >= 0 [m], got {self.fix_below}")
        if self.fixed_vertices is not None and any(i < 0 for i in self.fixed_vertices):
            raise InvalidValue("fixed_vertices must be 0-based vertex indices (>= 0)")


def fixed_mask(mesh: TetMesh, scene: Scene, where: str = "scene") -> np.ndarray:
    """Boolean mask (N,) of the vertices held at their position; an index beyond the mesh is
    a ConfigError naming ``where``."""
    mask = np.zeros(mesh.n_vertices, dtype=bool)
    if scene.fixed_vertices is not None:
        idx = np.asarray(scene.fixed_vertices, dtype=np.int64)
        if idx.size and idx.max() >= mesh.n_vertices:
            raise ConfigError(f"{where}: fixed vertex index {int(idx.max())} is out of range "
                              f"(the mesh has {mesh.n_vertices} vertices)")
        mask[idx] = True
    elif scene.fix_below is not None:
        z = mesh.vertices[:, 2]
        mask = z < z.min() + scene.fix_below
    return mask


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

    Only the terms the scene declares are built; an under-constrained scene is refused.
    """
    fixed = fixed_mask(mesh, scene, where)
    require_constrained(fixed, where, scene.contact)
    ground = None
    if scene.contact:
        ground = ground_contact(mesh.vertices, mesh.tets, E, tol=scene.contact_tol,
                                stiffness=scene.contact_stiffness)
    return fixed, ground
