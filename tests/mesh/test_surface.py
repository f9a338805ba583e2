"""Surface repair: welding, component counting, normalization, sheets and base flattening."""

import numpy as np
import pytest
import trimesh

from physcomp.errors import ConfigError
from physcomp.mesh import surface
from physcomp.mesh.components import cell_components


def cube(offset=(0.0, 0.0, 0.0), size=1.0):
    m = trimesh.creation.box(extents=(size, size, size))
    return np.asarray(m.vertices) + size / 2 + np.asarray(offset), np.asarray(m.faces)


def join(*parts):
    verts, faces, n = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + n)
        n += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def split_at_seams(v, f):
    """Every face gets its own copies of its vertices (as a loader splitting at UV seams)."""
    return v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)


def test_weld_merges_identical_positions_including_signed_zero():
    v = np.array([[0.0, 0, 0], [-0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 2, 3], [1, 3, 2]])
    wv, wf = surface.weld(v, f)
    assert len(wv) == 3
    np.testing.assert_array_equal(wv[wf], v[f] + 0.0)


def test_components_touching_at_a_vertex_count_as_one():
    assert surface.count_components(*join(cube(), cube((1.0, 1.0, 1.0)))) == 1


def test_components_apart_count_separately():
    assert surface.count_components(*join(cube(), cube((3.0, 0, 0)))) == 2


def test_seam_split_cube_welds_to_one_component():
    v, f = split_at_seams(*cube())
    assert cell_components(f, len(v))[0] == 12  # unwelded: every triangle alone
    assert surface.count_components(v, f) == 1


def test_largest_component_is_by_area():
    big = cube(size=2.0)  # 12 faces, area 24
    s = trimesh.creation.icosphere(4, radius=0.5)  # 5120 faces, area about 3.1
    v, f = surface.largest_component(*join(big, (np.asarray(s.vertices) + 10, np.asarray(s.faces))))
    assert len(f) == 12 and len(v) == 8
    np.testing.assert_allclose(np.ptp(v, axis=0), 2.0)


@pytest.mark.parametrize("up", list(surface.UP_ROTATIONS))
def test_up_rotations_are_proper_and_map_the_axis_to_z(up):
    r = surface.up_rotation(up)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)
    axis = {"x": 0, "y": 1, "z": 2}[up[-1]]
    e = np.zeros(3)
    e[axis] = -1.0 if up.startswith("-") else 1.0
    np.testing.assert_allclose(r @ e, [0, 0, 1], atol=1e-15)


def test_unknown_up_axis():
    with pytest.raises(ConfigError, match="up: .w. is not one of z, -z, y, -y, x, -x"):
        surface.up_rotation("w")


def test_normalize_conventions_and_invariance():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 3)) * [3.0, 1.0, 0.5] + [10.0, -4.0, 2.0]
    n = surface.normalize(v, size_m=1.0)
    lo, hi = n.min(axis=0), n.max(axis=0)
    assert abs((hi - lo).max() - 1.0) < 1e-12
    assert abs(lo[2]) < 1e-15
    np.testing.assert_allclose((lo + hi)[:2] / 2, 0.0, atol=1e-15)
    np.testing.assert_allclose(surface.normalize(7.0 * v - 3.0, 1.0), n, atol=1e-12)
    np.testing.assert_allclose(surface.normalize(v, 0.25), 0.25 * n, atol=1e-15)
    with pytest.raises(ValueError):
        surface.normalize(np.ones((4, 3)), 1.0)


def test_flatten_base_clips_the_bottom():
    s = trimesh.creation.icosphere(3)
    v = surface.normalize(np.asarray(s.vertices), 1.0)
    out = surface.flatten_base(v, 0.1)
    assert out[:, 2].min() == pytest.approx(0.0, abs=1e-15)
    assert out[:, 2].max() == pytest.approx(0.9)
    below = v[:, 2] < 0.1
    np.testing.assert_allclose(out[below, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(out[~below, 2], v[~below, 2] - 0.1)
    with pytest.raises(ValueError):
        surface.flatten_base(v, 2.0)


def test_winding_numbers_closed_and_open():
    s = trimesh.creation.icosphere(3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    pts = np.array([[0, 0, 0], [0.3, -0.2, 0.5], [2, 0, 0], [0, 0, -1.5]])
    np.testing.assert_allclose(surface.winding_numbers(pts, v, f), [1, 1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(surface.winding_numbers(pts, v, f[:, ::-1]), [-1, -1, 0, 0], atol=1e-9)
    # a flat square sheet: +-1/2 just beside its middle
    sq = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    w = surface.winding_numbers(np.array([[0.1, 0.2, 1e-6], [0.1, 0.2, -1e-6]]), sq, tri)
    np.testing.assert_allclose(w, [-0.5, 0.5], atol=1e-4)


def grid_sheet(n=8, bend=0.0):
    """An open n x n square sheet on [0, 1]^2 in the plane z = bend * x^2 (zero thickness)."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="ij")
    v = np.column_stack([x.ravel(), y.ravel(), bend * x.ravel() ** 2])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def test_sheet_faces_finds_open_sheets_only():
    v, f = cube()
    assert not surface.sheet_faces(v - 0.5, f, probe=1e-4).any()
    sv, sf = grid_sheet(bend=0.3)
    assert surface.sheet_faces(sv - 0.5, sf, probe=1e-4).all()
    # stored twice with opposite windings: closed, but still no volume
    assert surface.sheet_faces(sv - 0.5, np.concatenate([sf, sf[:, ::-1]]), probe=1e-4).all()
    slab = trimesh.creation.box(extents=(1.0, 1.0, 0.01))  # thin but closed: a solid
    assert not surface.sheet_faces(np.asarray(slab.vertices), np.asarray(slab.faces), probe=1e-4).any()
    # a cube with one sheet attached along an edge: only the sheet
    sheet = sv * [1.0, 1.0, 0.0] + [1.0, 0.0, 0.5]
    jv, jf = join((v, f), (sheet, sf))
    mask = surface.sheet_faces(jv - 0.5, jf, probe=1e-4, max_samples=1000)
    np.testing.assert_array_equal(mask, np.arange(len(jf)) >= len(f))


def test_consistent_winding_repairs_random_flips():
    s = trimesh.creation.icosphere(2)
    f = np.asarray(s.faces).copy()
    flip = np.random.default_rng(1).random(len(f)) < 0.4
    f[flip] = f[flip][:, ::-1]
    fixed = surface.consistent_winding(f)
    t = np.asarray(s.vertices)[fixed]
    volume = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6
    assert abs(volume) == pytest.approx(s.volume, rel=1e-12)


def test_thicken_sheet_makes_a_closed_solid_of_the_thickness():
    v, f = grid_sheet()
    f[::3] = f[::3, ::-1]  # inconsistent winding is repaired first
    tv, tf = surface.thicken_sheets(v, f, np.ones(len(f), dtype=bool), 0.02)
    edges = np.sort(tf[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    assert np.all(np.unique(edges, axis=0, return_counts=True)[1] == 2)  # closed
    t = tv[tf]
    volume = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6
    assert volume == pytest.approx(0.02, rel=1e-9)  # area 1 x thickness, outward oriented
    w = surface.winding_numbers(np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.02]]), tv, tf)
    np.testing.assert_allclose(w, [1.0, 0.0], atol=1e-9)


def test_thin_closed_components_are_inflated_to_the_thickness():
    slab = trimesh.creation.box(extents=(1.0, 1.0, 0.002))
    v, f = join((np.asarray(slab.vertices), np.asarray(slab.faces)), cube((3.0, 0, 0)))
    out, inflated = surface.inflate_thin_components(v, f, 0.01)
    np.testing.assert_array_equal(inflated, np.arange(len(f)) < 12)
    np.testing.assert_array_equal(out[8:], v[8:])  # the cube is thick enough: untouched
    assert np.ptp(out[:8, 2]) == pytest.approx(0.01, rel=2e-3)  # corner normals are nearly z
    # inside out: inflated all the same (outward is decided by the volume's sign)
    out2, _ = surface.inflate_thin_components(v, f[:, ::-1], 0.01)
    np.testing.assert_allclose(out2, out)


def test_inside_out_components_are_reversed():
    a, b = cube(), cube((3.0, 0, 0))
    v, f = join(a, (b[0], b[1][:, ::-1]))
    out = surface.orient_outward(v, f)
    np.testing.assert_array_equal(out[:12], f[:12])
    np.testing.assert_array_equal(out[12:], b[1] + 8)
