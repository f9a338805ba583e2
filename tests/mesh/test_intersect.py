"""Self-intersection test of triangle surfaces and longest-edge bisection."""

import numpy as np
import trimesh

from physcomp.mesh.intersect import self_intersecting_faces
from physcomp.mesh.surface import face_areas, split_long_edges
from physcomp.mesh.surface import is_closed_manifold


def test_a_closed_sphere_does_not_cross_itself_and_a_pushed_vertex_does():
    s = trimesh.creation.icosphere(2)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    assert not self_intersecting_faces(v, f).any()
    pushed = v.copy()
    pushed[0] = -1.5 * v[0]  # through the sphere and out on the other side
    hit = self_intersecting_faces(pushed, f)
    assert hit.any() and not hit.all()


def test_two_separate_triangles_crossing_are_found_and_touching_ones_are_not():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0],
                  [0.2, 0.2, -0.5], [0.2, 0.2, 0.5], [0.3, -0.4, 0.1]], dtype=float)
    assert self_intersecting_faces(v, np.array([[0, 1, 2], [3, 4, 5]])).all()
    v[3:, 2] += 1.0  # lifted above the first one
    assert not self_intersecting_faces(v, np.array([[0, 1, 2], [3, 4, 5]])).any()


def test_bisection_keeps_the_surface_and_shortens_every_edge():
    box = trimesh.creation.box(extents=(1.0, 0.5, 0.25))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    sv, sf = split_long_edges(v, f, 0.1, 100_000)
    assert is_closed_manifold(sf)
    assert abs(face_areas(sv, sf).sum() - face_areas(v, f).sum()) < 1e-12
    assert abs(trimesh.Trimesh(sv, sf, process=False).volume - box.volume) < 1e-12
    edges = sf[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert np.linalg.norm(sv[edges[:, 0]] - sv[edges[:, 1]], axis=1).max() <= 0.1
    capped = split_long_edges(v, f, 0.1, 100)  # the face bound stops it
    assert len(capped[1]) <= 100 and len(capped[1]) > len(f)
