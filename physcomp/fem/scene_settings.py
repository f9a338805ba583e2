"""The scene's settings: :class:`Scene` and the physical constants it defaults to (gravity,
the contact height, the floor's friction).

Light (no numpy): the command line's help and defaults read them; the array code that builds a
scene's constraints on a mesh is :mod:`physcomp.fem.scene`, whose docstring describes the
scenes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from physcomp.errors import InvalidValue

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
