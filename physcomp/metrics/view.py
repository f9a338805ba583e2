"""The view of the target photo: given by the manifest, or found by silhouette agreement.

A view is an azimuth and an elevation (physcomp.metrics.render.view_basis) and a camera:
orthographic, or perspective at a distance from the shape given in longest sides of its bounding
box.  A photo is perspective; a render of the default camera is orthographic.

:func:`search_view` finds the view of a photo from the target geometry and the photo's
foreground mask.  Both silhouettes are framed alike (the square around their bounding box, with
the camera margin, physcomp.metrics.image.frame_picture and render.frame_camera), so what is
compared is their shape, not their position or size in the picture; enclosed holes are filled in
both (:func:`physcomp.metrics.image.silhouette`).  The agreement is the silhouettes'
intersection over union (IoU).  First every view of a grid (all azimuths at a step, a list of
elevations, the orthographic camera and one perspective distance) at a small image size; then,
from the best, a pattern search at a larger size: azimuth and elevation by +-step, the camera by
one place in the list (orthographic, then the distances from far to near), moving to the best
neighbour while it improves and halving the step when none does, down to a minimum step.  Ties
keep the earlier candidate, the grid starts from the default view (azimuth 0, elevation 0,
orthographic), and the default view is kept unless the best beats it by more than a small IoU
margin, so a render of the default camera is found as itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from physcomp.errors import ConfigError, InvalidValue
from physcomp.metrics.image import frame_picture, mask_iou, silhouette
from physcomp.metrics.render import CameraSettings, frame_camera, render_mask
from physcomp.settings import config_dir, from_mapping, load_yaml, preset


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
        return frame_camera(vertices, settings, self.azimuth_deg, self.elevation_deg,
                            self.distance)


@dataclass(frozen=True)
class ViewSearchSettings:
    """The views :func:`search_view` tries."""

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


class _Scorer:
    """IoU of the shape's silhouette in a view with the target's, at one image size."""

    def __init__(self, vertices, faces, target_mask, size, camera: CameraSettings):
        self.vertices, self.faces, self.size, self.camera = vertices, faces, size, camera
        mask = silhouette(target_mask)
        _, self.target = frame_picture(np.ones(mask.shape + (3,)), mask, size, camera.margin)
        self.cache: dict = {}

    def __call__(self, view: View) -> float:
        key = (round(view.azimuth_deg % 360.0, 9), view.elevation_deg, view.distance)
        if key not in self.cache:
            mask = render_mask(self.vertices, self.faces,
                               view.camera(self.vertices, self.camera), self.size)
            self.cache[key] = mask_iou(silhouette(mask), self.target)
        return self.cache[key]


def _grid(settings: ViewSearchSettings) -> list[View]:
    azimuths = np.arange(0.0, 360.0, settings.azimuth_step_deg)
    return [View(float(az), float(el), dist) for dist in (None, settings.grid_distance)
            for el in settings.elevations_deg for az in azimuths]


def _neighbours(view: View, step: float, settings: ViewSearchSettings) -> list[View]:
    cameras = [None, *settings.distances]
    index = cameras.index(view.distance) if view.distance in cameras else 0
    out = [View(view.azimuth_deg + d, view.elevation_deg, view.distance) for d in (-step, step)]
    out += [View(view.azimuth_deg, view.elevation_deg + d, view.distance) for d in (-step, step)
            if abs(view.elevation_deg + d) <= settings.max_elevation_deg]
    out += [View(view.azimuth_deg, view.elevation_deg, cameras[i])
            for i in (index - 1, index + 1) if 0 <= i < len(cameras)]
    return out


def search_view(vertices: np.ndarray, faces: np.ndarray, target_mask: np.ndarray,
                camera: CameraSettings = CameraSettings(),
                settings: ViewSearchSettings = ViewSearchSettings()) -> tuple[View, float]:
    """The view whose silhouette of the shape best agrees with ``target_mask`` (module docstring).

    vertices (N, 3) [m], faces (F, 3): the target geometry; target_mask (H, W) bool: the photo's
    foreground, any framing.  Returns the view (azimuth in [0, 360)) and its IoU at
    ``settings.refine_size``.
    """
    coarse = _Scorer(vertices, faces, target_mask, settings.grid_size, camera)
    best = max(_grid(settings), key=coarse)  # max keeps the first of equal scores
    fine = _Scorer(vertices, faces, target_mask, settings.refine_size, camera)
    score, step = fine(best), settings.refine_step_deg
    while step >= settings.min_step_deg:
        candidate = max(_neighbours(best, step, settings), key=fine)
        if fine(candidate) > score:
            best, score = candidate, fine(candidate)
        else:
            step /= 2.0
    if score - fine(View()) <= settings.default_preference:
        return View(), fine(View())
    return View(best.azimuth_deg % 360.0, best.elevation_deg, best.distance), score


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
