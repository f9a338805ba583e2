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

import numpy as np

from physcomp.metrics.image import frame_picture, mask_iou, silhouette
from physcomp.metrics.render import render_mask
from physcomp.metrics.settings import CameraSettings, ViewSearchSettings
# the views a manifest gives (light, for the command line), here beside the search
from physcomp.metrics.view_spec import View, load_view, view_presets  # noqa: F401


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
