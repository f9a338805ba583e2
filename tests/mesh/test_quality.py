"""Quality measures and connectivity on tets with known angles."""

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.mesh.components import cell_components
from physcomp.mesh.quality import (aspect_ratios, dihedral_angles, hausdorff_distance,
                                   min_dihedral_deg)
from physcomp.mesh.tetmesh import TetMesh

REGULAR = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
CORNER = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET = np.array([[0, 1, 2, 3]])


def test_regular_tet_angles_and_aspect_ratio():
    mesh = TetMesh.oriented(REGULAR, TET)
    np.testing.assert_allclose(dihedral_angles(mesh.vertices, mesh.tets), np.arccos(1 / 3), atol=1e-12)
    np.testing.assert_allclose(aspect_ratios(mesh.vertices, mesh.tets), 1.0, atol=1e-12)


def test_corner_tet_angles():
    angles = np.sort(np.degrees(dihedral_angles(CORNER, TET)[0]))
    expected = np.sort([90, 90, 90] + [np.degrees(np.arccos(1 / np.sqrt(3)))] * 3)
    np.testing.assert_allclose(angles, expected, atol=1e-10)
    assert aspect_ratios(CORNER, TET)[0] > 1.0


def test_quality_is_invariant_to_rigid_motion_and_scale():
    rng = np.random.default_rng(3)
    v = rng.random((4, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    w = 7.5 * v @ q.T + 3.0
    mesh_v, mesh_w = TetMesh.oriented(v, TET), TetMesh.oriented(w, TET)
    np.testing.assert_allclose(dihedral_angles(mesh_v.vertices, mesh_v.tets),
                               dihedral_angles(mesh_w.vertices, mesh_w.tets), atol=1e-9)
    np.testing.assert_allclose(aspect_ratios(mesh_v.vertices, mesh_v.tets),
                               aspect_ratios(mesh_w.vertices, mesh_w.tets), rtol=1e-9)


def test_flat_tet_is_flagged():
    flat = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    assert min_dihedral_deg(flat, TET) == pytest.approx(0.0, abs=1e-6)
    assert np.isinf(aspect_ratios(flat, TET)[0])


def test_box_angles_are_those_of_the_kuhn_split():
    box = box_mesh()
    assert min_dihedral_deg(box.vertices, box.tets) == pytest.approx(45.0, abs=1e-9)


def test_cell_components():
    box = box_mesh(1, 1, 1)
    assert cell_components(box.tets, box.n_vertices)[0] == 1
    two = np.concatenate([box.tets, box.tets + box.n_vertices])
    n, labels = cell_components(two, 2 * box.n_vertices + 5)  # unreferenced vertices: no component
    assert n == 2
    assert set(labels[:box.n_tets]) == {labels[0]} and labels[-1] != labels[0]
    # one shared vertex joins two pieces
    shared = two.copy()
    shared[shared == box.n_vertices] = 0
    assert cell_components(shared, 2 * box.n_vertices)[0] == 1


def test_hausdorff_of_concentric_spheres():
    import trimesh

    s = trimesh.creation.icosphere(4)
    d = hausdorff_distance(s.vertices, s.faces, 1.05 * s.vertices, s.faces, n_samples=50_000)
    # 0.05 between the vertices; the flat faces of the larger sphere come nearer
    assert d == pytest.approx(0.05, abs=1e-4)
    assert hausdorff_distance(s.vertices, s.faces, s.vertices, s.faces, n_samples=50_000) < 1e-12
