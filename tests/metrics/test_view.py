"""Views of the camera: the basis, perspective, the silhouette search, presets, and the real
TripoSR chair photo found without a hand-set view."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.errors import ConfigError
from physcomp.metrics.image import mask_iou, silhouette
from physcomp.metrics.render import frame_camera, render_mask, view_basis
from physcomp.metrics.view import View, ViewSearchSettings, load_view, search_view


def l_shape():
    """An asymmetric shape (no mirror symmetry in any view): a box with a block on one corner
    and a post on another.  (vertices, boundary faces)."""
    parts = [box_mesh(1, 1, 1, size=(0.6, 0.3, 0.2)),
             box_mesh(1, 1, 1, size=(0.2, 0.3, 0.5)),
             box_mesh(1, 1, 1, size=(0.1, 0.1, 0.8))]
    offsets = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.2), (0.5, 0.2, 0.2)]
    vertices, faces = [], []
    for part, offset in zip(parts, offsets):
        faces.append(part.boundary_faces() + sum(len(v) for v in vertices))
        vertices.append(part.vertices + offset)
    return np.concatenate(vertices), np.concatenate(faces)


@pytest.mark.parametrize("az, el", [(0.0, 0.0), (90.0, 0.0), (37.0, -20.0), (200.0, 60.0)])
def test_view_basis_is_right_handed_with_up_towards_z(az, el):
    right, up, forward = view_basis(az, el)
    np.testing.assert_allclose(np.stack([right, up, forward]) @ np.stack([right, up, forward]).T,
                               np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.cross(right, forward), up, atol=1e-15)  # right x view = up
    assert right[2] == 0.0 and up[2] >= 0.0
    assert forward[2] == pytest.approx(-np.sin(np.radians(el)))  # positive elevation looks down


def test_default_view_looks_along_y_and_azimuth_90_from_x():
    np.testing.assert_allclose(view_basis(0.0, 0.0), np.eye(3)[[0, 2, 1]], atol=1e-15)
    right, up, forward = view_basis(90.0, 0.0)
    np.testing.assert_allclose(forward, [-1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(right, [0.0, 1.0, 0.0], atol=1e-15)
    with pytest.raises(ValueError):
        view_basis(0.0, 90.0)


def test_perspective_shows_near_parts_larger_and_far_cameras_tend_to_orthographic():
    """Two equal squares at depths 0 and 1: seen from 2 longest sides away (eye at distance 2
    from the pivot y = 0.5, so at 1.5 and 2.5 from the squares), the near one is 2.5/1.5 wider."""
    near = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0, 0.2], [0, 0, 0.2]], dtype=float)
    far = near + [0.6, 1.0, 0.0]
    v = np.concatenate([near, far])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    cam = frame_camera(v, distance=2.0)  # longest side 1 (y): eye 2 from the pivot
    q = cam.project(v)
    width = lambda pts: np.ptp(pts[:, 0])  # noqa: E731
    assert width(q[:4]) / width(q[4:]) == pytest.approx(2.5 / 1.5)
    ortho, far_cam = frame_camera(v), frame_camera(v, distance=1e6)
    np.testing.assert_allclose(render_mask(v, f, far_cam, 64), render_mask(v, f, ortho, 64))
    with pytest.raises(ValueError, match="at least 1"):
        frame_camera(v, distance=0.5)


def test_masks_are_iou_compared_with_holes_filled():
    ring = np.ones((9, 9), dtype=bool)
    ring[3:6, 3:6] = False
    assert mask_iou(silhouette(ring), np.ones((9, 9), dtype=bool)) == 1.0
    assert mask_iou(ring, np.ones((9, 9), dtype=bool)) == pytest.approx(72 / 81)
    assert mask_iou(np.zeros((3, 3), bool), np.zeros((3, 3), bool)) == 1.0
    with pytest.raises(ValueError):
        mask_iou(ring, ring[:3])


@pytest.mark.parametrize("truth", [View(130.0, 20.0, 2.0), View(300.0, -10.0, None),
                                   View(45.0, 35.0, 3.0)])
def test_search_recovers_the_view_of_a_render(truth):
    """The target is a render from a view off the grid, in another framing (bigger image): the
    search finds its angles to a few degrees and its camera, IoU near 1."""
    v, f = l_shape()
    target = render_mask(v, f, truth.camera(v), 200)
    found, iou = search_view(v, f, target)
    assert iou > 0.97
    assert found.distance == truth.distance
    assert abs((found.azimuth_deg - truth.azimuth_deg + 180) % 360 - 180) <= 3.0
    assert abs(found.elevation_deg - truth.elevation_deg) <= 3.0


def test_search_returns_the_default_view_for_a_default_render_of_a_symmetric_shape():
    """A box seen from the front and from the back gives the same silhouette: ties keep the
    default view, so the default camera's own renders are found as themselves."""
    box = box_mesh(1, 1, 1, size=(0.4, 0.2, 0.6))
    faces = box.boundary_faces()
    target = render_mask(box.vertices, faces, frame_camera(box.vertices), 128)
    found, iou = search_view(box.vertices, faces, target)
    assert (found, iou) == (View(0.0, 0.0, None), 1.0)


def test_search_settings_are_checked():
    with pytest.raises(ValueError):
        ViewSearchSettings(min_step_deg=0.0)
    with pytest.raises(ValueError):
        ViewSearchSettings(grid_size=4)


def test_view_presets_and_mappings():
    assert load_view("default") == View()
    triposr = load_view("triposr")
    assert (triposr.azimuth_deg, triposr.elevation_deg) == (90.0, 0.0)
    assert load_view({"azimuth_deg": 10, "elevation_deg": -5}) == View(10.0, -5.0, None)
    with pytest.raises(ConfigError, match="unknown view preset 'front'"):
        load_view("front")
    with pytest.raises(ConfigError, match="elevation"):
        load_view({"azimuth_deg": 0, "elevation_deg": 90})
    with pytest.raises(ConfigError, match="unknown setting"):
        load_view({"azimuth": 0})


@pytest.mark.slow
def test_triposr_chair_photo_view_is_found_without_a_hand_set_view(shared_data):
    """Acceptance (issue 13): the chair as the pipeline normalizes it (largest piece, z up,
    5 cm) and its TripoSR input photo: the searched view is TripoSR's input view (the triposr
    preset: azimuth 90, elevation 0) and the render's silhouette matches the photo's, IoU >= 0.8
    at the evaluation's 512 px."""
    from physcomp.mesh import surface
    from physcomp.mesh.io import read_surface
    from physcomp.metrics.image import load_target_picture

    folder = shared_data / "meshes"
    vertices, faces = surface.largest_component(*read_surface(folder / "triposr_chair_mesh.obj"))
    vertices = surface.normalize(vertices @ surface.up_rotation("z").T, 0.05)
    _, photo = load_target_picture(folder / "triposr_chair_input.png", 512, 0.1, 0.04)
    found, _ = search_view(vertices, faces, photo)
    preset = load_view("triposr")
    assert abs(found.azimuth_deg - preset.azimuth_deg) <= 10.0
    assert abs(found.elevation_deg - preset.elevation_deg) <= 10.0
    for view in (found, preset):
        mask = render_mask(vertices, faces, view.camera(vertices), 512)
        assert mask_iou(silhouette(mask), silhouette(photo)) >= 0.8
    # The default camera shows the chair from its side: far from the photo.
    assert mask_iou(silhouette(render_mask(vertices, faces, View().camera(vertices), 512)),
                    silhouette(photo)) < 0.5


@pytest.mark.parametrize("entry, up", [("giraffe_lgm", "y"), ("leaning_figure_triposr", "z"),
                                       ("mushroom_wonder3d", "z")])
def test_the_embedded_pictures_are_found_near_the_default_view(entry, up):
    """The embedded pictures are renders of the intended shapes from the default camera
    (pipelines.embedded_data); the reconstructions differ from them (fragments, thinner parts),
    so the search finds the default view within a few degrees, and a search without the
    preference for the default view never scores lower."""
    from pathlib import Path

    from physcomp.mesh import surface
    from physcomp.mesh.io import read_surface
    from physcomp.metrics.image import load_target_picture

    data = Path(__file__).resolve().parents[2] / "pipelines" / "data"
    vertices, faces = surface.largest_component(*read_surface(data / "meshes" / f"{entry}.obj"))
    vertices = surface.normalize(vertices @ surface.up_rotation(up).T, 0.05)
    _, picture = load_target_picture(data / "images" / f"{entry}.png", 256, 0.1, 0.04)
    found, iou = search_view(vertices, faces, picture)
    off = min(found.azimuth_deg, 360.0 - found.azimuth_deg)
    assert off <= 6.0 and abs(found.elevation_deg) <= 2.0 and iou > 0.95
    strict = search_view(vertices, faces, picture,
                         settings=ViewSearchSettings(default_preference=0.0))
    assert strict[1] >= iou
