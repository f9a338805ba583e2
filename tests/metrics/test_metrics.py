"""The metric functions on constructed arrays with known answers (SPEC section 4)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.metrics import (EvaluateSettings, center_of_mass, stand_verdict, fracture_auc, fracture_curve,
                              image_l1, stand_margin, standability, support_polygon, tet_masses,
                              von_mises_stats)


# --- 1. connected components (physcomp.mesh.surface.count_components, reused) -------------------------

def test_component_counts_of_constructed_meshes():
    from physcomp.mesh.surface import count_components

    tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    V = np.concatenate([tri, tri + [5.0, 0, 0]])
    assert count_components(V, np.array([[0, 1, 2], [3, 4, 5]])) == 2
    # Faces sharing only a vertex are one component.
    V = np.concatenate([tri, [[-1.0, 0, 0], [0, -1, 0]]])
    assert count_components(V, np.array([[0, 1, 2], [0, 3, 4]])) == 1
    # Duplicate vertex positions are merged first: two triangles touching at a copied vertex.
    V = np.concatenate([tri, [[0.0, 0, 0], [-1, 0, 0], [0, -1, 0]]])
    assert count_components(V, np.array([[0, 1, 2], [3, 4, 5]])) == 1
    # A closed box surface plus a far-away tetrahedron surface.
    box = box_mesh(1, 1, 1)
    Fb = box.boundary_faces()
    Vt = np.array([[10.0, 0, 0], [11, 0, 0], [10, 1, 0], [10, 0, 1]])
    Ft = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]) + len(box.vertices)
    assert count_components(np.concatenate([box.vertices, Vt]), np.concatenate([Fb, Ft])) == 2


# --- 2. von Mises statistics ---------------------------------------------------------------------

def test_von_mises_stats_units_and_weights():
    stats = von_mises_stats(np.array([1000.0, 3000.0]), np.array([3.0, 1.0]))
    assert stats["mean_von_mises_kpa"] == pytest.approx(2.0)
    assert stats["vw_mean_von_mises_kpa"] == pytest.approx((3 * 1 + 1 * 3) / 4)
    assert stats["max_von_mises_kpa"] == pytest.approx(3.0)


# --- 3. standability -----------------------------------------------------------------------------

def test_box_stands_with_the_margin_its_geometry_predicts():
    box = box_mesh(3, 2, 4, size=(1.0, 0.6, 2.0))
    x = box.vertices + [0.3, -0.7, 0.2]  # anywhere in space; the ground is its min z
    result = standability(x, box.tets, tet_masses(box.vertices, box.tets, 1000.0))
    np.testing.assert_allclose(result["com"], [0.8, -0.4, 1.2], atol=1e-12)
    assert result["standable"]
    assert result["stand_margin_m"] == pytest.approx(0.3)  # half the short side
    assert len(result["support_polygon"]) == 4  # the 4 corners; edge midpoints are not hull vertices


@pytest.mark.parametrize("shear, margin", [(0.05, 0.05), (0.5, -0.4)])
def test_leaning_column(shear, margin):
    """A 0.2 x 0.2 x 2 column sheared by x += shear * z: CoM x = 0.1 + shear * 1."""
    col = box_mesh(1, 1, 6, size=(0.2, 0.2, 2.0))
    x = col.vertices.copy()
    x[:, 0] += shear * x[:, 2]
    result = standability(x, col.tets, tet_masses(col.vertices, col.tets, 1000.0))
    assert result["com"][0] == pytest.approx(0.1 + shear)
    assert result["standable"] == (margin > 0)
    assert result["stand_margin_m"] == pytest.approx(margin)


def test_support_polygon_is_ccw_and_uses_the_contact_tolerance():
    x = np.array([[0, 0, 0], [1, 0, 0.0005], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0], [2, 2, 0.01]])
    poly = support_polygon(x, tol=1e-3)
    assert len(poly) == 4 and {tuple(p) for p in poly} == {(0, 0), (1, 0), (1, 1), (0, 1)}
    nxt = np.roll(poly, -1, axis=0)
    signed_area = 0.5 * np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1])
    assert signed_area == pytest.approx(1.0)  # positive: counter-clockwise
    assert len(support_polygon(x, tol=0.02)) == 4  # (2, 2) joins the hull, (1, 1) becomes interior
    assert (2.0, 2.0) in {tuple(p) for p in support_polygon(x, tol=0.02)}


def test_single_contact_vertex_and_collinear_contacts_never_stand():
    point_down = np.array([[0.0, 0, 0], [1, 0, 1], [0, 1, 1], [-1, -1, 1]])
    poly = support_polygon(point_down)
    assert poly.shape == (1, 2)
    assert stand_margin([0.0, 0.0], poly) == 0.0
    assert stand_margin([3.0, 4.0], poly) == pytest.approx(-5.0)
    on_edge = np.array([[0.0, 0, 0], [1, 1, 0], [2, 2, 0], [0.5, 0.5, 0], [1, 0, 1], [0, 1, 1]])
    seg = support_polygon(on_edge)
    assert {tuple(p) for p in seg} == {(0.0, 0.0), (2.0, 2.0)}
    assert stand_margin([0.0, 2.0], seg) == pytest.approx(-np.sqrt(2.0))
    assert stand_margin([3.0, 2.0], seg) == pytest.approx(-1.0)  # beyond the end point (2, 2)


@pytest.mark.parametrize("kind", ["normal", "grid", "circle", "small and far"])
def test_the_support_hull_has_qhulls_vertices_counter_clockwise(kind):
    """physcomp.fem.support.hull_2d (a monotone chain) against scipy's Qhull: the same
    vertices, collinear points on a grid's edges dropped, a circle's close points kept."""
    from scipy.spatial import ConvexHull

    from physcomp.fem.support import hull_2d, polygon_area

    rng = np.random.default_rng(7)
    for n in rng.integers(3, 300, size=200):
        p = {"normal": lambda: rng.normal(size=(n, 2)),
             "grid": lambda: np.round(rng.uniform(size=(n, 2)) * 5) / 5,
             "circle": lambda: 0.003 * np.exp(1j * rng.uniform(0, 2 * np.pi, n)).view(float).reshape(n, 2),
             "small and far": lambda: rng.uniform(size=(n, 2)) * 1e-3 + [0.01, -0.02]}[kind]()
        q = np.unique(p, axis=0)
        hull = hull_2d(p)
        assert {tuple(v) for v in hull} == {tuple(v) for v in q[ConvexHull(q).vertices]}
        nxt = np.roll(hull, -1, axis=0)
        assert np.sum(hull[:, 0] * nxt[:, 1] - nxt[:, 0] * hull[:, 1]) > 0
        assert polygon_area(hull) == pytest.approx(ConvexHull(q).volume, rel=1e-12)


@pytest.mark.parametrize("margin, tol, verdict", [
    (1e-3, 5e-4, "stands"), (5e-4, 5e-4, "stands"), (4.9e-4, 5e-4, "marginal"),
    (0.0, 5e-4, "marginal"), (-4.9e-4, 5e-4, "marginal"), (-5e-4, 5e-4, "topples"),
    (1e-9, 0.0, "stands"), (0.0, 0.0, "topples"), (-1e-9, 0.0, "topples")])
def test_stand_verdict_calls_margins_within_the_tolerance_marginal(margin, tol, verdict):
    assert stand_verdict(margin, tol) == verdict


def test_leaning_column_verdicts_follow_the_margin_and_the_tolerance():
    """Column of test_leaning_column: margin 0.1 - shear; tolerance 0.02 of its 2 m height."""
    col = box_mesh(1, 1, 6, size=(0.2, 0.2, 2.0))
    masses = tet_masses(col.vertices, col.tets, 1000.0)
    verdicts = []
    for shear in (0.0, 0.08, 0.12, 0.2):
        x = col.vertices.copy()
        x[:, 0] += shear * x[:, 2]
        verdicts.append(stand_verdict(standability(x, col.tets, masses)["stand_margin_m"], 0.04))
    assert verdicts == ["stands", "marginal", "marginal", "topples"]


def test_center_of_mass_is_mass_weighted():
    x = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                  [4.0, 0, 0], [5, 0, 0], [4, 1, 0], [4, 0, 1]])
    tets = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    com = center_of_mass(x, tets, np.array([3.0, 1.0]))
    np.testing.assert_allclose(com, (3 * np.array([0.25, 0.25, 0.25]) + [4.25, 0.25, 0.25]) / 4)


# --- 5. fracture ---------------------------------------------------------------------------------

def test_fracture_curve_shape_and_analytic_area():
    """Stresses uniform on [0, S]: curve(tau) = 1 - tau / S below S, so the area is S / 2."""
    thresholds = EvaluateSettings().thresholds_kpa()
    assert thresholds[0] == 0.0 and thresholds[-1] == 2.0 and len(thresholds) == 101
    s_kpa = 1.0
    n = 200_000
    vm_pa = (np.arange(n) + 0.5) / n * s_kpa * 1e3
    curve = fracture_curve(np.random.default_rng(0).permutation(vm_pa), thresholds)
    assert curve[0] == 1.0
    assert np.all(np.diff(curve) <= 0)
    np.testing.assert_allclose(curve, np.clip(1 - thresholds / s_kpa, 0, 1), atol=1.0 / n)
    assert fracture_auc(curve, thresholds) == pytest.approx(s_kpa / 2, rel=1e-4)


def test_fracture_curve_counts_strictly_greater():
    curve = fracture_curve(np.array([0.0, 1000.0, 1000.0, 5000.0]), np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(curve, [0.75, 0.25, 0.25])


# --- 4. image L1 ---------------------------------------------------------------------------------

def test_image_l1():
    a = np.zeros((4, 4, 3))
    b = np.zeros((4, 4, 3))
    b[0, 0] = 1.0
    assert image_l1(a, a) == 0.0
    assert image_l1(a, b) == pytest.approx(3 / 48)
    with pytest.raises(ValueError):
        image_l1(a, np.zeros((2, 2, 3)))


def test_unicorn_reference_standability(shared_data):
    """The data README's check: the flattened input tips, the optimized rest and static stand."""
    from physcomp.mesh.io import read_tetmesh

    folder = shared_data / "physcomp_examples" / "unicorn"
    result = {}
    for name in ("make_it_stand_init_flattened", "stand_opt_rest", "stand_opt"):
        mesh = read_tetmesh(folder / f"{name}.veg")
        result[name] = standability(mesh.vertices, mesh.tets,
                                    tet_masses(mesh.vertices, mesh.tets, 1000.0))
    np.testing.assert_allclose(result["make_it_stand_init_flattened"]["com"][:2] * 1e3,
                               [-0.69, 0.47], atol=0.01)
    np.testing.assert_allclose(result["stand_opt_rest"]["com"][:2] * 1e3, [-2.09, -6.85], atol=0.01)
    assert not result["make_it_stand_init_flattened"]["standable"]
    assert result["stand_opt_rest"]["standable"] and result["stand_opt"]["standable"]
