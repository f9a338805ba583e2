"""Colour carried from the input surface to the renders: reading, transfer, drawing, metrics."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.fem.material import Material
from physcomp.fem.static import SolverSettings
from physcomp.mesh.colour import SurfaceColour, sample_texture, transfer_colour
from physcomp.mesh.io import read_coloured_surface, read_vertex_colours
from physcomp.metrics import EvaluateSettings
from physcomp.metrics.image import silhouette_l1
from physcomp.metrics.render import frame_camera, render
from physcomp.fem.scene import Scene
from physcomp.metrics.evaluation import Conditions
from pipelines.evaluate import ShapeInputs, evaluate_shape, target_view, view_columns

SMALL = EvaluateSettings(image_size=96)
STIFF = Conditions(material=Material(E=1e10), scene=Scene(contact=False), solver=SolverSettings(tol=1e-5),
                   evaluate=SMALL)
RED, BLUE = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def two_colour_texture() -> np.ndarray:
    """A 16 x 16 texture (uint8): red where u < 1/2, blue where u > 1/2."""
    image = np.zeros((16, 16, 3), dtype=np.uint8)
    image[:, :8] = (255, 0, 0)
    image[:, 8:] = (0, 0, 255)
    return image


def textured_box(path, size=0.05):
    """A box (12 triangles) textured red on its -x half and blue on its +x half (u = x
    across the box), written to ``path`` (.obj with its .mtl and .png, or .glb)."""
    import trimesh
    from PIL import Image

    box = trimesh.creation.box(extents=(size, size, size))
    uv = np.column_stack([box.vertices[:, 0] / size + 0.5, box.vertices[:, 2] / size + 0.5])
    # white diffuse: a glb's base-colour factor (1) times the texture is the texture
    material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(two_colour_texture()),
                                                      diffuse=(255, 255, 255, 255))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    box.export(path)
    return path


def test_texture_sampling_is_bilinear_with_v_up():
    texture = np.zeros((2, 2, 3))
    texture[0, 0] = 1.0             # top-left pixel: (u, v) = (0, 1)
    np.testing.assert_allclose(sample_texture(texture, np.array([[0.0, 1.0], [0.5, 0.5],
                                                                  [1.0, 0.0]])),
                               [[1, 1, 1], [0.25, 0.25, 0.25], [0, 0, 0]])


def test_transfer_takes_the_nearest_surface_point_inside_large_faces():
    """Two triangles of a unit square with a red/blue texture along u = x: points above the
    square get the texture's colour where they are, not that of the square's corners."""
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    colour = SurfaceColour(vertices, faces, uv=vertices[:, [0, 2]],
                           texture=two_colour_texture() / 255.0)
    points = np.array([[0.2, 0.01, 0.5], [0.8, -0.01, 0.3], [0.3, 0.0, 0.9]])
    np.testing.assert_allclose(transfer_colour(colour, points, spacing=0.05),
                               [RED, BLUE, RED], atol=1e-9)
    rgb = SurfaceColour(vertices, faces, rgb=np.array([RED, RED, BLUE, BLUE]))
    np.testing.assert_allclose(transfer_colour(rgb, [[0.5, 0.0, 0.5]], spacing=0.01),
                               [[0.5, 0.0, 0.5]], atol=0.02)  # interpolated between corners


@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_textured_file_is_read_as_its_texture(tmp_path, suffix):
    vertices, faces, colour = read_coloured_surface(textured_box(tmp_path / f"box{suffix}"))
    assert len(faces) == 12 and colour is not None and colour.texture is not None
    left = transfer_colour(colour, [[-0.02, -0.026, 0.0]], spacing=0.002)[0]
    right = transfer_colour(colour, [[0.02, -0.026, 0.0]], spacing=0.002)[0]
    np.testing.assert_allclose(left, RED, atol=0.02)
    np.testing.assert_allclose(right, BLUE, atol=0.02)


def test_vertex_colours_of_a_ply_are_read(tmp_path):
    import trimesh

    box = trimesh.creation.box()
    box.visual.vertex_colors = np.where(box.vertices[:, :1] < 0, [255, 0, 0, 255], [0, 0, 255, 255])
    box.export(tmp_path / "box.ply")
    _, _, colour = read_coloured_surface(tmp_path / "box.ply")
    expected = np.where(colour.vertices[:, :1] < 0, RED, BLUE)
    np.testing.assert_allclose(colour.rgb, expected)


def test_uvs_without_a_material_are_no_colour(tmp_path):
    """An .obj with texture coordinates and no material file (spot, bob, human of the shared
    data): trimesh makes up a grey placeholder, which is not the file's colour."""
    (tmp_path / "plain.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\n"
                                        "f 1/1 2/2 3/3\n")
    assert read_coloured_surface(tmp_path / "plain.obj")[2] is None
    import trimesh

    trimesh.creation.box().export(tmp_path / "plain.stl")
    assert read_coloured_surface(tmp_path / "plain.stl")[2] is None


def test_textured_mesh_renders_with_its_texture_colours(tmp_path):
    """The textured box through the tetrahedralize stage: mesh.vtu carries the colours, and a
    render from the default view (looking along +y, image columns along +x) shows the red
    half on the left and the blue half on the right, each shaded like the grey render."""
    from physcomp.mesh.io import read_tetmesh
    from physcomp.mesh.tetrahedralize import load_profile
    from pipelines.tetrahedralize import tetrahedralize_file

    record = tetrahedralize_file(textured_box(tmp_path / "box.obj"), tmp_path / "mesh.vtu",
                                 load_profile("fast"), size_m=0.05)
    assert record["coloured"]
    mesh, colours = read_tetmesh(tmp_path / "mesh.vtu"), read_vertex_colours(tmp_path / "mesh.vtu")
    assert colours.shape == (mesh.n_vertices, 3)
    camera = frame_camera(mesh.vertices)
    rgb, mask = render(mesh.vertices, mesh.boundary_faces(), camera, 64, colours)
    grey, grey_mask = render(mesh.vertices, mesh.boundary_faces(), camera, 64)
    np.testing.assert_array_equal(mask, grey_mask)
    left, right = mask.copy(), mask.copy()
    left[:, 26:], right[:, :38] = False, False       # away from the seam in the middle
    np.testing.assert_allclose(rgb[left], grey[left] * RED, atol=0.05)
    np.testing.assert_allclose(rgb[right], grey[right] * BLUE, atol=0.05)
    np.testing.assert_array_equal(rgb[~mask], 1.0)


def test_colour_changes_only_the_image_columns():
    """A shape with and without vertex colours: identical geometry metrics (stress, standing,
    silhouettes), different image loss; the target is a render of the same colours (kind
    render, floor 0), so a shape that does not move scores ~0 either way."""
    mesh = box_mesh(2, 2, 3, size=(0.02, 0.02, 0.03))
    colours = np.where(mesh.vertices[:, :1] < 0.01, RED, BLUE)
    grey = evaluate_shape(ShapeInputs("b", "M", mesh, ours=mesh), STIFF)
    coloured = evaluate_shape(ShapeInputs("b", "M", mesh, ours=mesh, colours=colours), STIFF)
    image_columns = {"image_l1", "image_l1_floor"}
    for g, c in zip(grey.variants, coloured.variants):
        assert g.row["status"] == c.row["status"] == "ok"
        assert c.row["target_kind"] == "render" and c.row["image_l1_floor"] == 0.0
        assert {k: v for k, v in g.row.items() if k not in image_columns} == \
            {k: v for k, v in c.row.items() if k not in image_columns}
        assert c.row["image_l1"] < 1e-3
    assert not np.array_equal(grey.target_image, coloured.target_image)


def test_photo_target_has_its_appearance_floor(tmp_path):
    """Against a picture the floor is the loss of the target geometry's own render: grey
    against a red picture of the shape, about the difference of the colours over the object."""
    from PIL import Image

    mesh = box_mesh(2, 2, 2, size=(0.02, 0.02, 0.02))
    camera = frame_camera(mesh.vertices)
    _, mask = render(mesh.vertices, mesh.boundary_faces(), camera, 200)
    picture = np.ones((200, 200, 3))
    picture[mask] = RED
    Image.fromarray(np.uint8(picture * 255)).save(tmp_path / "red.png")
    grey = target_view(mesh, SMALL, tmp_path / "red.png")
    red = target_view(mesh, SMALL, tmp_path / "red.png",
                      colours=np.tile(RED, (mesh.n_vertices, 1)))
    assert grey.kind == red.kind == "photo"
    assert red.floor < 0.5 * grey.floor
    assert view_columns(grey)["image_l1_floor"] == grey.floor > 0.05


def test_silhouette_l1_counts_the_pixels_that_differ():
    a = np.zeros((4, 5), dtype=bool)
    b = a.copy()
    b[0, :3] = True
    assert silhouette_l1(a, a) == 0.0 and silhouette_l1(a, b) == pytest.approx(3 / 20)
    with pytest.raises(ValueError):
        silhouette_l1(a, np.zeros((2, 2), dtype=bool))


def test_a_carved_ours_keeps_its_colours_and_is_measured_against_the_target_it_carries(tmp_path):
    """An ours on vertices of its own (a carved body: physcomp.inverse.carve) is drawn in the
    colours its rest.vtu carries and measured against its ``carved_target``: the same box
    meshed finer, coloured by the same linear field, lands on its target and scores like the
    target's own render; drawn grey it would not."""
    from physcomp.mesh.io import CARVED_TARGET, VERTEX_COLOURS, read_tetmesh, write_vtu
    from pipelines.evaluate import OURS, ours_inputs

    size = (0.02, 0.02, 0.03)
    mesh, fine = box_mesh(2, 2, 3, size=size), box_mesh(4, 4, 6, size=size)
    # A colour linear in x: drawn alike on both meshes (vertex colours are interpolated).
    paint = lambda v: np.stack([v[:, 0] / 0.02, 0 * v[:, 0], 1 - v[:, 0] / 0.02], axis=1)  # noqa: E731
    write_vtu(tmp_path / "rest.vtu", fine, point_data={CARVED_TARGET: fine.vertices,
                                                       VERTEX_COLOURS: paint(fine.vertices)})
    ours = read_tetmesh(tmp_path / "rest.vtu")
    extra = ours_inputs(tmp_path / "rest.vtu")
    np.testing.assert_array_equal(extra["ours_target"], fine.vertices)
    rows = {}
    for name, fields in (("coloured", extra), ("grey", {"ours_target": fine.vertices})):
        shape = evaluate_shape(ShapeInputs("b", "M", mesh, ours=ours, colours=paint(mesh.vertices),
                                           **fields), STIFF)
        rows[name] = next(v.row for v in shape.variants if v.row["variant"] == OURS)
    row = rows["coloured"]
    assert row["status"] == "ok" and row["target_gap_max_m"] < 1e-6 and row["change_max_m"] < 1e-6
    assert row["image_l1"] < 1e-3 < rows["grey"]["image_l1"]
    assert ours_inputs(_plain(tmp_path, mesh)) == {}


def _plain(folder, mesh):
    """A rest.vtu without carved_target (a rest shape on the baseline's vertices)."""
    from physcomp.mesh.io import write_vtu

    write_vtu(folder / "plain.vtu", mesh)
    return folder / "plain.vtu"
