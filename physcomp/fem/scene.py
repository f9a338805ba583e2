"""Scenes: the external forces and constraints a simulation models.

Gravity is always on.  A scene fixes vertices by rule (``fix_below``: within that
height of the lowest point), by an explicit vertex list, or not at all; a scene
with no fixed vertex needs ground contact, otherwise the body floats freely and
has no static equilibrium (refused with a clear error).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physcomp.fem.contact import ground_contact
from physcomp.errors import ConfigError, InputError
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
    fixed_vertices: str | None = None
    """Path of a text file of 0-based vertex indices to fix (replaces the fix_below rule)."""
    contact: bool = False
    """Penalty ground contact under the rest shape (physcomp.fem.contact); with fix_below null
    and no fixed_vertices the shape rests on the ground instead of being attached to it."""
    contact_tol: float = CONTACT_TOL
    """Vertices within this height of the lowest point touch the ground [m]: they stick to it
    under contact (the rest shape), and they span the support polygon of the standing loss
    and of the standability metric (the static shape)."""
    contact_stiffness: float = 100.0
    """Penalty stiffness per vertex, as a multiple of E times the mean edge length [-]."""

    def __post_init__(self):
        if len(self.gravity) != 3:
            raise ValueError("gravity must have 3 components")
        if self.fix_below is not None and not self.fix_below >= 0:
            raise ValueError(f"fix_below must be >= 0 [m], got {self.fix_below}")


def read_vertex_list(path: str | Path, n_vertices: int) -> np.ndarray:
    """0-based vertex indices (K,) from a text file, one per line, validated against N."""
    path = Path(path)
    try:
        idx = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except OSError:
        raise InputError(path, "cannot read the fixed-vertex list") from None
    except ValueError:
        raise InputError(path, "fixed-vertex list must hold one integer index per line") from None
    if idx.size and (np.any(idx != np.round(idx)) or idx.min() < 0 or idx.max() >= n_vertices):
        raise InputError(path, f"fixed-vertex indices must be integers in [0, {n_vertices})")
    return idx.astype(np.int64)


def fixed_mask(mesh: TetMesh, scene: Scene) -> np.ndarray:
    """Boolean mask (N,) of the vertices held at their position."""
    mask = np.zeros(mesh.n_vertices, dtype=bool)
    if scene.fixed_vertices is not None:
        mask[read_vertex_list(scene.fixed_vertices, mesh.n_vertices)] = True
    elif scene.fix_below is not None:
        z = mesh.vertices[:, 2]
        mask = z < z.min() + scene.fix_below
    return mask


def require_constrained(mask: np.ndarray, where: str = "scene", contact: bool = False) -> None:
    """Refuse a scene with no fixed vertex and no contact: a free body has no equilibrium."""
    if not np.any(mask) and not contact:
        raise ConfigError(f"{where}: no vertex is fixed and the scene has no ground contact; "
                          "a free-floating body has no static equilibrium")


def build_constraints(mesh: TetMesh, scene: Scene, E: float, where: str = "scene"):
    """What the scene declares for this mesh: (fixed (N,) bool, GroundContact or None).

    Only the terms the scene declares are built; an under-constrained scene is refused.
    """
    fixed = fixed_mask(mesh, scene)
    require_constrained(fixed, where, scene.contact)
    ground = None
    if scene.contact:
        ground = ground_contact(mesh.vertices, mesh.tets, E, tol=scene.contact_tol,
                                stiffness=scene.contact_stiffness)
    return fixed, ground
