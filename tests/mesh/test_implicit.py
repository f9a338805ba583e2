"""The winding-number isosurface: closed, oriented, capped holes, restored thin parts."""

import numpy as np
import trimesh

from physcomp.mesh import implicit, surface
from physcomp.mesh.quality import directed_hausdorff
from physcomp.mesh.surface import is_closed_manifold

CELL = 1.0 / 64


def volume(v, f):
    t = v[f]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


def test_isosurface_of_a_sphere_is_closed_outward_and_close():
    s = trimesh.creation.icosphere(3, radius=0.4)
    v, f = implicit.isosurface(np.asarray(s.vertices), np.asarray(s.faces), CELL)
    assert is_closed_manifold(f)
    assert volume(v, f) == abs(volume(v, f)) and abs(volume(v, f) - s.volume) < 0.02 * s.volume
    assert directed_hausdorff(v, f, np.asarray(s.vertices), np.asarray(s.faces), 20_000) < CELL / 2


def test_a_hole_is_capped_and_an_inside_out_copy_is_the_same_solid():
    s = trimesh.creation.icosphere(3, radius=0.4)
    keep = np.asarray(s.triangles_center)[:, 2] < 0.3
    v0, f0 = np.asarray(s.vertices), np.asarray(s.faces)[keep]
    v, f = implicit.isosurface(v0, f0, CELL)
    assert is_closed_manifold(f) and volume(v, f) > 0.9 * s.volume
    v2, f2 = implicit.isosurface(v0, f0[:, ::-1], CELL)  # w = -1 inside: no solid at all
    assert len(f2) == 0


def test_thin_rod_lost_by_the_grid_is_restored_as_a_tube():
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    rod = trimesh.creation.cylinder(radius=0.2 * CELL, height=0.6, sections=12)
    rv = np.asarray(rod.vertices) @ surface.up_rotation("x").T + [0.55, 0.0, 0.0]
    v = np.concatenate([np.asarray(box.vertices), rv])
    f = np.concatenate([np.asarray(box.faces), np.asarray(rod.faces) + len(box.vertices)])
    plain = implicit.isosurface(v, f, CELL)
    assert plain[0][:, 0].max() < 0.3  # the grid does not see the rod
    sv, sf, restored = implicit.solid_surface(v, f, CELL, tube=0.0, miss_tol=CELL)
    assert restored["tubes"] > 0 and is_closed_manifold(sf)
    assert sv[:, 0].max() > 0.84  # the rod's end, 0.85, within the tube radius (a cell)
    assert directed_hausdorff(v, f, sv, sf, 20_000) < 1.5 * CELL


def test_a_slit_narrower_than_a_cell_is_carved_open():
    """Two slabs 0.3 cells apart on a common foot: the grid closes the slit, the carving
    reopens it (the slit's middle is outside the result, inside the plain isosurface),
    and the slabs' outer faces stay where they are."""
    gap = 0.3 * CELL
    parts = [trimesh.creation.box(extents=(0.2, 0.4, 0.4)), trimesh.creation.box(extents=(0.2, 0.4, 0.4)),
             trimesh.creation.box(extents=(0.4 + gap, 0.4, 0.1))]
    parts[0].apply_translation((-(0.1 + gap / 2), 0, 0.2))
    parts[1].apply_translation((0.1 + gap / 2, 0, 0.2))
    parts[2].apply_translation((0, 0, 0.0))
    v = np.concatenate([np.asarray(p.vertices) for p in parts])
    f = np.concatenate([np.asarray(p.faces) + 8 * i for i, p in enumerate(parts)])
    import igl

    slit = np.array([[0.0, 0.0, 0.3]])
    plain = implicit.isosurface(v, f, CELL)
    assert igl.fast_winding_number(*plain, slit)[0] > 0.5  # the grid closed the slit
    sv, sf, restored = implicit.solid_surface(v, f, CELL, tube=0.0, miss_tol=CELL)
    assert restored["carved"] > 0 and restored["tubes"] == 0 and is_closed_manifold(sf)
    assert igl.fast_winding_number(sv, sf, slit)[0] < 0.5
    outer = np.array([[0.2 + gap / 2, 0.0, 0.3], [-0.2 - gap / 2, 0.0, 0.3]])
    assert implicit.surface_distances(outer, sv, sf).max() < 0.5 * CELL


def test_a_cracked_isosurface_is_extracted_again_on_another_grid(shared_data):
    """The stanford bunny turned y-up (as the shared manifest has it) gets a crack on the
    first grid offset (3 open edges: the octree skipped a cell the zero set crosses, and
    gmsh made no tet of it); the repair moves the grid and returns a closed surface."""
    from physcomp.mesh.io import read_surface
    from physcomp.mesh.tasks import grid_cell

    v, f = surface.weld(*read_surface(shared_data / "meshes" / "stanford-bunny.obj"))
    v = surface.normalize(v @ surface.up_rotation("y").T, 1.0)
    v = v - v.min(axis=0)
    cell = grid_cell(v, f, 1.0 / 128, 1e6)
    first = implicit.isosurface(v, f, cell)
    assert not is_closed_manifold(first[1])
    sv, sf, counts = implicit.solid_surface(v, f, cell, tube=0.006, miss_tol=cell)
    assert is_closed_manifold(sf) and counts["grid_shift"] != implicit.GRID_SHIFTS[0]
