"""The view of a target picture as a manifest or a caller gives it: :class:`View`, the named
views of ``configs/views.yaml`` (:func:`view_presets`) and :func:`load_view`.

Light (no numpy): the manifest reads views; finding one from a photo is
:mod:`physcomp.metrics.view`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

from physcomp.errors import ConfigError, InvalidValue
from physcomp.metrics.settings import CameraSettings
from physcomp.settings import config_dir, from_mapping, load_yaml, preset

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class View:
    """A camera direction and projection."""

    azimuth_deg: float = 0.0
    """Azimuth [deg] (physcomp.metrics.render)."""
    elevation_deg: float = 0.0
    """Elevation [deg], in (-90, 90)."""
    distance: float | None = None
    """Perspective camera distance from the shape's bounding-box centre [longest sides, >= 1];
    None: orthographic."""

    def __post_init__(self):
        if not -90.0 < self.elevation_deg < 90.0:
            raise InvalidValue(f"elevation_deg must lie strictly between -90 and 90, "
                             f"got {self.elevation_deg}")
        if self.distance is not None and not self.distance >= 1.0:
            raise InvalidValue(f"distance must be at least 1 (longest sides), got {self.distance}")

    def camera(self, vertices: np.ndarray, settings: CameraSettings = CameraSettings()):
        """The camera of this view framing ``vertices`` (N, 3) [m]."""
        from physcomp.metrics.render import frame_camera  # heavy: numpy (the renderer)

        return frame_camera(vertices, settings, self.azimuth_deg, self.elevation_deg,
                            self.distance)


def view_presets() -> dict[str, View]:
    """The named views of ``configs/views.yaml``."""
    path = config_dir() / "views.yaml"
    return {name: from_mapping(View, spec, f"{path}: {name}")
            for name, spec in load_yaml(path).items()}


def load_view(spec) -> View:
    """A View from a preset name (configs/views.yaml) or a mapping of View fields."""
    if isinstance(spec, str):
        return preset(view_presets(), spec, "view")
    if isinstance(spec, Mapping):
        return from_mapping(View, spec, "view")
    raise ConfigError(f"view: expected a preset name or a mapping with azimuth_deg, "
                      f"elevation_deg and optionally distance, got {spec!r}")
