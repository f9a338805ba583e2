"""Settings of the evaluate stage (SPEC section 4): :class:`EvaluateSettings` and its sections,
the camera (:class:`CameraSettings`, physcomp.metrics.render), the rigid-body test
(:class:`RigidSettings`, physcomp.metrics.rigid) and the view search
(:class:`ViewSearchSettings`, physcomp.metrics.view).

Light (no numpy): the command line's help and defaults read them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from physcomp.errors import InvalidValue
from physcomp.fem.scene_settings import FRICTION

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class CameraSettings:
    """How the default camera frames and shades a shape."""

    margin: float = 0.1
    """Frame half width = (1 + margin) x half the longer side of the box bounding the framed
    shape's projection (fraction)."""
    light: tuple[float, float, float] = (-0.4, -1.0, 0.6)
    """Direction towards the directional light in the camera's frame (image right, viewing
    direction, image up), which is the world's (x, y, z) in the default view (any length)."""
    ambient: float = 0.25
    """Ambient intensity in [0, 1]."""
    diffuse: float = 0.7
    """Diffuse (Lambert) intensity in [0, 1]; ambient + diffuse <= 1 keeps shades below white."""


@dataclass(frozen=True)
class RigidSettings:
    """The rigid-body standing test (DSO 2025 protocol; MuJoCo)."""

    duration_s: float = 10.0
    """Simulated time [s]."""
    time_step_s: float = 1e-3
    """Integration time step [s]."""
    friction: float = FRICTION
    """Sliding (Coulomb) friction coefficient between body and plane [-], the resting scene's
    (physcomp.fem.scene_settings.FRICTION, 0.5: plastics on a table); no rolling or torsional friction
    (MuJoCo condim 3).  The reference's rigid-IPC used 0.1; what matters for a tilt is that the
    base does not slide while it rocks, which 0.5 ensures for tilts below atan(0.5) = 27 deg."""
    roll_damping_ratio: float = 1.0
    """Damping of the body's rotation (a ball joint at its centre of mass; translations are
    free), as a fraction of the critical damping of rocking about its lowest point,
    2 sqrt(I m g h) with I the largest moment of inertia about that point and h the height of
    the centre of mass [-].  A rigid body that rolls without slipping on a rigid plane never
    comes to rest (no rolling resistance), so the final tilt of an undamped run is wherever
    its rocking is at the end; damped, it settles at its resting tilt, while a body that
    topples still falls (the damped inverted pendulum diverges at 0.41 of its rocking
    frequency: tens of milliseconds at 5 cm).  0: the free joint, undamped."""
    contact_timeconst_s: float = 5e-3
    """Time constant of MuJoCo's soft contact (solref[0]) [s]; at least 2 time steps. Smaller is
    stiffer: the resting penetration grows with its square (3.2e-7 m at 5e-3 s)."""
    contact_dampratio: float = 1.0
    """Damping ratio of the contact (solref[1]) [-]; 1 = critically damped, no restitution."""
    contact_impedance: float = 0.99
    """MuJoCo's contact impedance in (0, 1), constant (solimp dmin = dmax): closer to 1 is
    harder.  MuJoCo's default rises from 0.9 to 0.95 over 1 mm of penetration, which is not
    scale-free: a 1 x 6 column whose centre of mass is 2 % of the half width inside its base
    falls at 6 cm and stands at 1.2 m; a constant 0.9 or 0.95 fails at 1 %, 0.99 at neither."""
    tilt_tol_deg: float = 20.0
    """Toppled when the final tilt from the start exceeds this [deg]."""

    def __post_init__(self):
        if not (self.duration_s > 0 and self.time_step_s > 0 and self.friction >= 0
                and self.roll_damping_ratio >= 0):
            raise InvalidValue("rigid: duration_s and time_step_s must be > 0, friction and "
                               "roll_damping_ratio >= 0")
        if not self.contact_timeconst_s >= 2 * self.time_step_s:
            raise InvalidValue("rigid: contact_timeconst_s must be at least 2 time steps")
        if not 0.0 < self.contact_impedance < 1.0:
            raise InvalidValue("rigid: contact_impedance must lie in (0, 1)")


@dataclass(frozen=True)
class ViewSearchSettings:
    """The views :func:`physcomp.metrics.view.search_view` tries."""

    azimuth_step_deg: float = 15.0
    """Grid azimuths 0, step, 2 step, ... below 360 [deg]."""
    elevations_deg: tuple[float, ...] = (0.0, 15.0, -15.0, 30.0, 45.0)
    """Grid elevations [deg], in the order ties are kept."""
    grid_distance: float = 2.0
    """The grid's perspective camera distance [longest sides] (beside the orthographic one)."""
    distances: tuple[float, ...] = (3.0, 2.0, 1.5)
    """Perspective distances of the refinement [longest sides], far to near (after orthographic)."""
    grid_size: int = 48
    """Side of the silhouettes compared on the grid [pixels]."""
    refine_size: int = 128
    """Side of the silhouettes compared in the refinement [pixels]."""
    refine_step_deg: float = 8.0
    """First angular step of the refinement [deg]."""
    min_step_deg: float = 1.0
    """The refinement stops when the step falls below this [deg]."""
    max_elevation_deg: float = 80.0
    """Elevations searched lie within +- this [deg]."""
    default_preference: float = 0.01
    """The default view is kept unless the best view's IoU beats it by more than this [-]:
    smaller differences do not tell views apart (the project's own renders of the default
    camera, with their fTetWild boundaries, are matched 0.0005-0.0085 better 1-20 degrees off)."""

    def __post_init__(self):
        if not (self.azimuth_step_deg > 0 and self.min_step_deg > 0
                and self.refine_step_deg >= self.min_step_deg):
            raise InvalidValue("view search: steps must be > 0 and refine_step_deg >= min_step_deg")
        if min(self.grid_size, self.refine_size) < 8:
            raise InvalidValue("view search: grid_size and refine_size must be at least 8 pixels")


@dataclass(frozen=True)
class EvaluateSettings:
    """How the five metrics are computed; every field is recorded with the results."""

    fracture_min_kpa: float = 0.0
    """First stress threshold of the fracture curve [kPa]."""
    fracture_max_kpa: float = 2.0
    """Last stress threshold of the fracture curve [kPa] (SPEC section 4: 2 kPa at the 5 cm
    default size, where nearly every mean stress lies below 1.3 kPa; it was 20 kPa for 1 m)."""
    fracture_points: int = 101
    """Number of evenly spaced fracture thresholds."""
    image_size: int = 512
    """Side of the square rendered and target images [pixels]."""
    max_picture_pixels: float = 8.0e7
    """Largest target picture accepted, width times height [pixels]: a larger one (a
    decompression bomb, or far more than the camera needs) is refused before its pixels
    are decoded (8e7: about 8900 x 8900, below PIL's own bomb warning at 8.9e7)."""
    picture_oversample: int = 4
    """A target picture is read reduced by the largest whole factor that keeps its longer
    side at least this many times ``image_size`` (PIL's box reduction): the camera frame
    is ``image_size`` pixels across, a crop of the picture [-]."""
    background_tol: float = 0.04
    """Target pictures without alpha: background = pixels connected to the border whose channels
    all lie within this of the border's median colour (values in [0, 1])."""
    ground_tol: float = 1e-3
    """A static shape whose lowest point lies more than this fraction of the rest shape's size
    (the longest side of its bounding box) below the rest shape's lowest point (the ground)
    hangs through the ground from its attachment (no contact modelled, or too soft a
    contact): its row fails instead of reporting metrics of an impossible shape [-].
    50 um at the 5 cm default size, 1 mm at 1 m."""
    stand_tol: float = 0.02
    """The standing margin's tolerance, a fraction of the rest shape's size (the longest
    side of its bounding box): a shape whose margin lies within it of zero is
    ``marginal`` in ``stand_verdict`` (physcomp.metrics.stand.stand_verdict), since
    an equally good remeshing can move it across.  1 mm at the 5 cm default size: the
    margins of the shared meshes move by at most 0.99 mm over five remeshings, except where
    the mesher's choice of surface changes the shape's stiffness (docs/evaluate.md, "Spread
    over remeshings"); the same as the optimize stage's safe margin
    (physcomp.inverse.settings.StandSettings.safe_margin), so that ``stands`` means standing
    with the margin the optimization aims for [-]."""
    camera: CameraSettings = field(default_factory=CameraSettings)
    """Camera framing and shading (physcomp.metrics.render)."""
    rigid: RigidSettings = field(default_factory=RigidSettings)
    """The rigid-body standing test (physcomp.metrics.rigid)."""
    view_search: ViewSearchSettings = field(default_factory=ViewSearchSettings)
    """The views tried for a target picture without a view (physcomp.metrics.view)."""

    def __post_init__(self):
        if self.fracture_points < 2 or not self.fracture_max_kpa > self.fracture_min_kpa:
            raise InvalidValue("fracture thresholds need >= 2 points and max > min")
        if self.image_size < 8:
            raise InvalidValue("image_size must be at least 8 pixels")
        if not self.max_picture_pixels >= self.image_size ** 2 or self.picture_oversample < 1:
            raise InvalidValue("max_picture_pixels must be >= image_size^2 and "
                               "picture_oversample >= 1")
        if not self.ground_tol >= 0 or not self.stand_tol >= 0:
            raise InvalidValue("ground_tol and stand_tol must be >= 0")

    def thresholds_kpa(self) -> np.ndarray:
        """The fracture threshold grid (fracture_points,) [kPa]."""
        from physcomp.metrics.fracture import fracture_thresholds  # heavy: numpy

        return fracture_thresholds(self.fracture_min_kpa, self.fracture_max_kpa, self.fracture_points)
