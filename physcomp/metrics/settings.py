"""Settings of the evaluate stage (SPEC section 4): one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from physcomp.errors import InvalidValue
from physcomp.metrics.fracture import fracture_thresholds
from physcomp.metrics.render import CameraSettings
from physcomp.metrics.rigid import RigidSettings
from physcomp.metrics.view import ViewSearchSettings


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
    ``marginal`` in ``stand_verdict`` (physcomp.metrics.standability.stand_verdict), since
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
        return fracture_thresholds(self.fracture_min_kpa, self.fracture_max_kpa, self.fracture_points)
