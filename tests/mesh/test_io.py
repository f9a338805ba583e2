"""Mesh I/O: round trips of every format, orientation, scenes, errors, the real .veg files."""

import numpy as np
import pytest
import trimesh

from conftest import box_mesh
from physcomp.mesh import io as mesh_io
from physcomp.errors import InputError
from physcomp.mesh.tetmesh import TetMesh


@pytest.mark.parametrize("suffix", [".vtu", ".msh", ".mesh", ".veg"])
def test_tetmesh_round_trip(tmp_path, suffix):
    box = box_mesh(2, 1, 3, size=(0.3, 0.1, 0.7))
    path = tmp_path / f"box{suffix}"
    mesh_io.write_tetmesh(path, box)
    back = mesh_io.read_tetmesh(path)
    np.testing.assert_allclose(back.vertices, box.vertices, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(back.tets, box.tets)
    assert np.all(back.volumes() > 0)
    assert back.volumes().sum() == pytest.approx(0.3 * 0.1 * 0.7)


@pytest.mark.parametrize("suffix", [".vtu", ".veg"])
def test_negative_tets_are_read_positive(tmp_path, suffix):
    box = box_mesh()
    flipped = TetMesh(box.vertices, box.tets[:, [1, 0, 2, 3]])
    assert np.all(flipped.volumes() < 0)
    path = tmp_path / f"neg{suffix}"
    mesh_io.write_tetmesh(path, flipped)
    back = mesh_io.read_tetmesh(path)
    assert np.all(back.volumes() > 0)
    np.testing.assert_allclose(back.volumes(), box.volumes())


def test_vtu_cell_and_point_data(tmp_path):
    import meshio

    box = box_mesh()
    vm = np.arange(box.n_tets, dtype=float)
    disp = np.random.default_rng(0).random((box.n_vertices, 3))
    mesh_io.write_vtu(tmp_path / "s.vtu", box, cell_data={"von_mises": vm},
                      point_data={"displacement": disp})
    m = meshio.read(tmp_path / "s.vtu")
    np.testing.assert_array_equal(m.cell_data["von_mises"][0], vm)
    np.testing.assert_array_equal(m.point_data["displacement"], disp)
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_surface_round_trip(tmp_path, suffix):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    path = tmp_path / f"b{suffix}"
    if suffix in (".obj", ".stl"):
        mesh_io.write_surface(path, box.vertices, box.faces)
    else:
        box.export(path)
    v, f = mesh_io.read_surface(path)
    assert len(v) == 8 and len(f) == 12  # the STL's 36 corners weld back to 8
    np.testing.assert_allclose(np.sort(v, axis=0), np.sort(box.vertices, axis=0), atol=1e-6)
    t = v[f]
    volume = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6
    assert volume == pytest.approx(6.0, rel=1e-6)


def test_scene_is_flattened_with_transforms(tmp_path):
    a = trimesh.creation.box()
    b = trimesh.creation.box()
    scene = trimesh.Scene()
    scene.add_geometry(a, node_name="a")
    scene.add_geometry(b, node_name="b", transform=trimesh.transformations.translation_matrix([5, 0, 0]))
    scene.export(tmp_path / "s.glb")
    v, f = mesh_io.read_surface(tmp_path / "s.glb")
    assert len(f) == 24
    assert np.ptp(v[:, 0]) == pytest.approx(6.0)


def test_uv_seam_split_obj_is_welded(tmp_path):
    lines = []
    box = trimesh.creation.box()
    for i, face in enumerate(box.faces):  # every face its own vertices, as a UV-split export
        lines += [f"v {x} {y} {z}" for x, y, z in box.vertices[face]]
        lines.append(f"vt 0 0\nvt 1 0\nvt 0 1\nf {3*i+1}/1 {3*i+2}/2 {3*i+3}/3")
    (tmp_path / "split.obj").write_text("\n".join(lines) + "\n")
    v, f = mesh_io.read_surface(tmp_path / "split.obj")
    assert len(v) == 8 and len(f) == 12


def test_read_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        mesh_io.read_surface(tmp_path / "missing.obj")
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(InputError, match="unknown mesh format"):
        mesh_io.mesh_kind(tmp_path / "x.xyz")
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(InputError, match="no triangles"):
        mesh_io.read_surface(tmp_path / "empty.obj")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="not all finite"):
        mesh_io.read_surface(tmp_path / "nan.obj")
    (tmp_path / "bad.veg").write_text("*VERTICES\n2 3 0 0\n1 0 0\n")
    with pytest.raises(InputError, match="malformed"):
        mesh_io.read_tetmesh(tmp_path / "bad.veg")
    (tmp_path / "bad.vtu").write_text("not xml")
    with pytest.raises(InputError, match="cannot read"):
        mesh_io.read_tetmesh(tmp_path / "bad.vtu")


def test_octopus_medit_mesh(shared_data):
    mesh = mesh_io.read_tetmesh(shared_data / "meshes" / "octopus-low.mesh")
    assert mesh.n_vertices == 452 and mesh.n_tets == 1140  # the unreferenced vertex is kept
    assert np.all(mesh.volumes() > 0)
    assert len(mesh.boundary_faces()) == 898


def _veg_numbers(path):
    """Header counts and the numeric vertex and element blocks of a .veg file."""
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    iv, ie = lines.index("*VERTICES"), lines.index("*ELEMENTS")
    nv, ne = int(lines[iv + 1].split()[0]), int(lines[ie + 2].split()[0])
    verts = np.array([ln.split() for ln in lines[iv + 2:iv + 2 + nv]], dtype=float)
    elems = np.array([ln.split() for ln in lines[ie + 3:ie + 3 + ne]], dtype=np.int64)
    return nv, ne, verts, elems


def test_reference_veg_files_load_and_write_back(shared_data, tmp_path):
    paths = sorted((shared_data / "physcomp_examples").glob("*/*.veg"))
    assert paths
    for path in paths:
        nv, ne, verts, elems = _veg_numbers(path)
        mesh, material = mesh_io.read_veg(path)
        assert (mesh.n_vertices, mesh.n_tets) == (nv, ne), path.name
        assert np.all(mesh.volumes() > 0)
        assert material is not None and material["nu"] == pytest.approx(0.45)
        mesh_io.write_veg(tmp_path / "w.veg", mesh, material)
        nv2, ne2, verts2, elems2 = _veg_numbers(tmp_path / "w.veg")
        assert (nv2, ne2) == (nv, ne)
        np.testing.assert_array_equal(verts2, verts)  # identical up to float formatting
        np.testing.assert_array_equal(elems2, elems)
        assert mesh_io.read_veg(tmp_path / "w.veg")[1] == material
