"""The renderer and its camera: coverage, orientation, depth order, shading, target pictures."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.metrics import load_target_image
from physcomp.metrics.render import Camera, CameraSettings, frame_camera, render


def quad(x0, x1, z0, z1, y=0.0):
    """Two triangles spanning [x0, x1] x {y} x [z0, z1]."""
    v = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], dtype=float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_frame_camera_frames_the_bounding_box_with_the_margin():
    v, _ = quad(-1.0, 3.0, 2.0, 3.0)
    cam = frame_camera(v, CameraSettings(margin=0.1))
    assert cam.center == pytest.approx((1.0, 2.5))
    assert cam.half_width == pytest.approx(2.2)


def test_square_covers_exactly_its_pixels_with_lambert_shade():
    """Unit square, margin 0.1, 110 px: 1 cm pixels, the square covers columns/rows 5..104."""
    v, f = quad(0.0, 1.0, 0.0, 1.0)
    cam = frame_camera(v)
    rgb, mask = render(v, f, cam, 110)
    expected = np.zeros((110, 110), dtype=bool)
    expected[5:105, 5:105] = True
    np.testing.assert_array_equal(mask, expected)
    light = np.array(cam.light) / np.linalg.norm(cam.light)
    shade = cam.ambient + cam.diffuse * abs(light[1])  # the normal is -y or +y
    np.testing.assert_allclose(rgb[mask], shade)
    np.testing.assert_array_equal(rgb[~mask], 1.0)  # white background


def test_image_axes_x_right_z_up():
    v, f = quad(0.0, 1.0, 0.0, 1.0)
    cam = frame_camera(v)
    small_v, small_f = quad(0.0, 0.2, 0.8, 1.0)  # top-left corner of the frame's object
    _, mask = render(small_v, small_f, cam, 110)
    rows, cols = np.nonzero(mask)
    assert rows.max() < 30 and cols.max() < 30


@pytest.mark.parametrize("near_first", [True, False])
def test_nearer_surface_wins_whatever_the_face_order(near_first):
    far_v, far_f = quad(0.0, 1.0, 0.0, 1.0, y=1.0)
    # The near square (smaller y) is tilted so that its shade differs from the far one's.
    near_v, near_f = quad(0.0, 0.5, 0.0, 1.0, y=0.0)
    near_v[[1, 2], 1] = -0.3
    parts = [(near_v, near_f), (far_v, far_f)] if near_first else [(far_v, far_f), (near_v, near_f)]
    v = np.concatenate([parts[0][0], parts[1][0]])
    f = np.concatenate([parts[0][1], parts[1][1] + 4])
    cam = frame_camera(far_v)
    rgb, _ = render(v, f, cam, 110)
    alone_near, near_mask = render(near_v, near_f, cam, 110)
    alone_far, _ = render(far_v, far_f, cam, 110)
    np.testing.assert_allclose(rgb[near_mask], alone_near[near_mask])
    assert not np.allclose(alone_near[near_mask], alone_far[near_mask])


def test_closed_box_silhouette():
    box = box_mesh(2, 3, 2, size=(1.0, 0.5, 1.0))
    _, mask = render(box.vertices, box.boundary_faces(), frame_camera(box.vertices), 110)
    assert mask.sum() == 100 * 100


def test_camera_is_translation_invariant_when_framed():
    box = box_mesh(1, 1, 1)
    a, _ = render(box.vertices, box.boundary_faces(), frame_camera(box.vertices), 64)
    moved = box.vertices + [3.0, -2.0, 7.0]
    b, _ = render(moved, box.boundary_faces(), frame_camera(moved), 64)
    np.testing.assert_allclose(a, b, atol=1e-12)


def _write_picture(path, rgba):
    from PIL import Image

    Image.fromarray(rgba).save(path)


def test_target_picture_is_framed_like_the_geometry(tmp_path):
    """A 100 x 50 px dark rectangle anywhere on grey lands on the pixels of a 2 m x 1 m quad."""
    picture = np.full((200, 300, 3), 127, dtype=np.uint8)
    picture[37:87, 151:251] = 20
    _write_picture(tmp_path / "target.png", picture)
    image = load_target_image(tmp_path / "target.png", 110, margin=0.1, background_tol=0.04)
    assert image.shape == (110, 110, 3)
    v, f = quad(0.0, 2.0, 0.0, 1.0)
    _, mask = render(v, f, frame_camera(v), 110)
    np.testing.assert_array_equal(image[..., 0] < 0.5, mask)
    np.testing.assert_allclose(image[~mask], 1.0)  # background made white


def test_target_picture_alpha_channel(tmp_path):
    rgba = np.zeros((64, 64, 4), dtype=np.uint8)
    rgba[8:40, 16:48] = (200, 10, 10, 255)
    _write_picture(tmp_path / "target.png", rgba)
    image = load_target_image(tmp_path / "target.png", 32, margin=0.0, background_tol=0.04)
    np.testing.assert_allclose(image[0, 0], [200 / 255, 10 / 255, 10 / 255], atol=1 / 255)


def test_unreadable_or_empty_picture_is_a_clear_error(tmp_path):
    from physcomp.errors import InputError

    (tmp_path / "bad.png").write_text("not an image")
    with pytest.raises(InputError, match="bad.png: cannot read image"):
        load_target_image(tmp_path / "bad.png", 32, margin=0.1, background_tol=0.04)
    _write_picture(tmp_path / "blank.png", np.full((16, 16, 3), 90, dtype=np.uint8))
    with pytest.raises(InputError, match="no foreground"):
        load_target_image(tmp_path / "blank.png", 32, margin=0.1, background_tol=0.04)


def test_empty_and_off_frame_meshes_render_white():
    cam = Camera(center=(0.0, 0.0), half_width=1.0)
    rgb, mask = render(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), cam, 16)
    assert not mask.any() and np.all(rgb == 1.0)
    v, f = quad(5.0, 6.0, 5.0, 6.0)
    _, mask = render(v, f, cam, 16)
    assert not mask.any()


def test_background_coloured_parts_inside_the_silhouette_stay(tmp_path):
    picture = np.full((60, 60, 3), 127, dtype=np.uint8)
    picture[10:50, 10:50] = 30
    picture[20:40, 20:40] = 127  # a grey panel inside the object, like the background
    _write_picture(tmp_path / "target.png", picture)
    image = load_target_image(tmp_path / "target.png", 44, margin=0.1, background_tol=0.04)
    assert np.isclose(image[22, 22], 127 / 255, atol=1 / 255).all()  # the panel is kept
    assert np.all(image[0, 0] == 1.0)  # the real background is white
