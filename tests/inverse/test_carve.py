"""The carving lever (physcomp.inverse.carve): walls, outer surface, centre of mass, masses,
the printed STL's void, and a bent column that stands by carving alone."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh
from scipy.optimize import linprog

from physcomp.fem.material import Material
from physcomp.fem.scene import CONTACT_TOL, Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse.carve import (CarveSettings, carve, inward_edges, min_wall,
                                    remaining_margin, threshold_scan)
from physcomp.mesh.io import write_surface
from physcomp.mesh.tetmesh import TetMesh, box_mesh, boundary_faces
from physcomp.metrics.stand import center_of_mass, stand_margin, support_polygon, tet_masses

SIZE = 0.05
RHO = 1000.0


def bent_column(bend: float, width: float = 0.012, n: int = 6) -> TetMesh:
    """A square column width x width x 5 cm [m], its axis bent to x = bend z^2 [1/m]."""
    box = box_mesh(n, n, 4 * n, (width, width, SIZE))
    v = box.vertices.copy()
    v[:, :2] -= width / 2
    v[:, 0] += bend * v[:, 2] ** 2
    return TetMesh.oriented(v, box.tets)


@pytest.fixture(scope="module")
def carved():
    """The carving of a bent column whose centre of mass lies 1 mm outside its base."""
    mesh = bent_column(8.4)
    body, why = carve(mesh.tets, mesh.vertices, RHO, CONTACT_TOL, 0.02 * SIZE, SIZE,
                      CarveSettings())
    assert body is not None, why
    return mesh, body


def test_projection_ratio_optimum_is_a_threshold_set():
    """Over every subset of 10 tets, the best projection of the remaining centre of mass
    on a direction is reached by removing the tets below a threshold of that projection."""
    rng = np.random.default_rng(3)
    q, m = rng.normal(size=12), rng.uniform(0.5, 2.0, size=12)
    removable = np.arange(10)                      # the last two always stay
    ratio = lambda r: (m @ q - m[r] @ q[r]) / (m.sum() - m[r].sum())  # noqa: E731
    brute = max(ratio(list(r)) for k in range(11) for r in itertools.combinations(removable, k))
    order = removable[np.argsort(q[removable])]
    prefix = max(ratio(list(order[:k])) for k in range(11))
    assert prefix == pytest.approx(brute, rel=1e-12)


def relaxed_best_margin(p, m, idx, polygon):
    """The largest margin of the centre of mass over removal densities in [0, 1] of the
    tets ``idx`` (an LP after Charnes-Cooper: s = 1 / remaining mass, y = density s)."""
    n, off = inward_edges(polygon)
    R = len(idx)
    c = np.zeros(2 + R)
    c[0] = -1.0                                      # variables t, s, y; maximize t
    edges = np.zeros((len(n), 2 + R))
    edges[:, 0], edges[:, 1] = 1.0, -(n @ (m @ p))
    edges[:, 2:] = (m[idx][:, None] * (p[idx] @ n.T)).T
    caps = np.zeros((R, 2 + R))
    caps[:, 1], caps[np.arange(R), 2 + np.arange(R)] = -1.0, 1.0
    mass = np.concatenate([[0.0, m.sum()], -m[idx]])[None]
    res = linprog(c, A_ub=np.vstack([edges, caps]), b_ub=np.concatenate([-off, np.zeros(R)]),
                  A_eq=mass, b_eq=[1.0], bounds=[(None, None)] + [(0, None)] * (R + 1))
    return -res.fun


@pytest.mark.parametrize("seed", [0, 1])
def test_threshold_scan_reaches_the_relaxed_optimum(seed):
    """The largest margin of the threshold carvings lies within 0.5 % of the optimum over
    removal densities (which bounds every carving): a triangle, whose best point is its
    incentre, where all three edges are active."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1.0, 3.0, size=(3000, 2))
    m = rng.uniform(0.5, 2.0, size=3000)
    tri = np.array([[0.0, 0.0], [1.5, 0.2], [0.3, 1.0]])
    idx = np.arange(2500)
    _, top = threshold_scan(p[idx], m[idx], m.sum(), m @ p, tri, np.inf, 32, 2)
    got, bound = remaining_margin(p, m, idx[top], tri), relaxed_best_margin(p, m, idx, tri)
    assert bound * 0.995 <= got <= bound + 1e-12


def test_wall_thickness_respected(carved):
    _, body = carved
    wall = min_wall(body.mesh.vertices, body.mesh.tets, body.outer)
    assert np.isfinite(wall) and wall >= body.min_wall_m * (1 - 1e-9)
    assert body.min_wall_m == pytest.approx(CarveSettings().min_wall * SIZE)


def test_outer_boundary_unchanged(carved):
    """The carved body's outer triangles are the input's, on bit-identical coordinates."""
    mesh, body = carved
    faces = boundary_faces(body.mesh.tets)
    outer = faces[np.all(body.outer[faces], axis=1)]
    key = lambda f: {tuple(np.roll(t, -int(np.argmin(t)))) for t in f.tolist()}  # noqa: E731
    assert key(body.source[outer]) == key(mesh.boundary_faces())
    assert np.array_equal(body.mesh.vertices[body.outer], mesh.vertices[body.source[body.outer]])
    assert len(faces) > len(outer)                   # and there is a void surface


def test_centre_of_mass_moves_the_predicted_way(carved):
    mesh, body = carved
    polygon = support_polygon(mesh.vertices)
    com0 = center_of_mass(mesh.vertices, mesh.tets, tet_masses(mesh.vertices, mesh.tets, RHO))
    com1 = center_of_mass(body.mesh.vertices, body.mesh.tets,
                          tet_masses(body.mesh.vertices, body.mesh.tets, RHO))
    assert com1[0] < com0[0]                         # towards the base, against the bend
    assert stand_margin(com1[:2], polygon) == pytest.approx(body.margin_m, abs=1e-12)
    assert body.margin_m > stand_margin(com0[:2], polygon) + 5e-4


def test_carved_mass_and_volume_consistent(carved):
    mesh, body = carved
    before = RHO * mesh.volumes().sum()
    after = RHO * body.mesh.volumes().sum()
    assert body.mass_before_kg == pytest.approx(before, rel=1e-9)
    assert body.mass_after_kg == pytest.approx(after, rel=1e-9)
    assert body.removed_volume_fraction == pytest.approx(1 - after / before, rel=1e-9)
    assert 0 < body.removed_volume_fraction < 1


def test_stl_has_the_void_with_normals_into_it(carved, tmp_path):
    """rest.stl of a carved body: closed, its volume the solid's less the void's (so the
    void's triangles face into the void), the void's normals pointing away from the solid."""
    _, body = carved
    faces = boundary_faces(body.mesh.tets)
    write_surface(tmp_path / "rest.stl", body.mesh.vertices, faces)
    stl = trimesh.load(tmp_path / "rest.stl", process=True)
    assert stl.is_watertight
    assert stl.volume == pytest.approx(body.mesh.volumes().sum(), rel=1e-6)
    inner = faces[~np.all(body.outer[faces], axis=1)]
    v = body.mesh.vertices
    normal = np.cross(v[inner[:, 1]] - v[inner[:, 0]], v[inner[:, 2]] - v[inner[:, 0]])
    # The kept tet owning each void face lies behind it.
    key = {tuple(sorted(f)): t for t, tet in enumerate(body.mesh.tets)
           for f in itertools.combinations(tet, 3)}
    owner = np.array([key[tuple(sorted(f))] for f in inner])
    behind = v[body.mesh.tets[owner]].mean(axis=1) - v[inner].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", normal, behind) < 0)


def test_too_thin_point_support_and_upright_say_why():
    thin = bent_column(8.4, width=0.003, n=3)
    body, why = carve(thin.tets, thin.vertices, RHO, CONTACT_TOL, 1e-3, SIZE, CarveSettings())
    assert body is None and "too thin" in why
    tip = TetMesh.oriented(np.array([[0, 0, 0], [1, 0, 1], [0, 1, 1], [-1, -1, 1]]) * 0.02,
                           np.array([[0, 1, 2, 3]]))
    body, why = carve(tip.tets, tip.vertices, RHO, CONTACT_TOL, 1e-3, SIZE, CarveSettings())
    assert body is None and "a point" in why
    upright = bent_column(2.0)                       # centre of mass 4.3 mm inside
    body, why = carve(upright.tets, upright.vertices, RHO, CONTACT_TOL, 1e-3, SIZE,
                      CarveSettings())
    assert body is None and "no carving is needed" in why


def test_bent_column_stands_by_carving_alone(tmp_path):
    """A bent column whose centre of mass lies 0.5 mm inside its base (below the 1 mm safe
    margin) stands by carving alone, resting on the floor: its static shape lands on the
    target, outer surface unchanged, the rest shape hollow; the evaluate stage, simulating
    rest.vtu (voids included) on its own, measures its landing against the target carried in
    rest.vtu (carved_target) and finds it standing with the target's own image."""
    from pipelines.evaluate import BASELINE, OURS, ShapeInputs, evaluate_shape, ours_inputs
    from pipelines.optimize import optimize_file
    from physcomp.mesh.io import read_tetmesh, write_vtu
    from physcomp.metrics.evaluation import Conditions

    mesh = bent_column(6.5)
    write_vtu(tmp_path / "column.vtu", mesh)
    scene, material = Scene(), Material(E=1e8)       # the default scene: resting on a floor
    s = optimize_file(tmp_path / "column.vtu", tmp_path / "opt", material=material,
                      scene=scene, settings=OptimizeSettings(task="both"))
    assert s["lever"] == "carve" and s["optimize_status"] == "converged", s["optimize_reason"]
    assert s["target_margin_m"] < s["safe_margin_m"] <= s["stand_margin_m"]
    assert s["standable_dynamic"]
    assert s["change_max_m"] == 0.0
    assert s["final_rms_m"] <= OptimizeSettings().verify_rms_tol * SIZE
    assert s["carved_volume_fraction"] > 0 and s["mass_after_kg"] < s["mass_before_kg"]
    assert s["min_wall_m"] >= CarveSettings().min_wall * SIZE * (1 - 1e-3)
    rest_path = tmp_path / "opt" / "rest.vtu"
    ours = read_tetmesh(rest_path)
    assert ours.n_tets > mesh.n_tets                  # the refilled, carved body
    rows = {v.row["variant"]: v.row for v in evaluate_shape(
        ShapeInputs("column", "made", mesh, ours, **ours_inputs(rest_path)),
        Conditions(material, scene)).variants}
    row, base = rows[OURS], rows[BASELINE]
    assert row["status"] == "ok" and row["standable"] and row["standable_dynamic"]
    assert row["change_max_m"] < 1e-4 * SIZE and row["target_gap_max_m"] < 1e-4 * SIZE
    assert row["image_l1"] <= base["image_l1"] + 1e-4


def test_plane_sections_cover_the_cut():
    """The cross-sections of a 2 x 1 x 3 box's tets with a plane y = const tile its 2 x 3
    rectangle (section.png's cut)."""
    from pipelines.section import plane_sections

    box = box_mesh(4, 3, 5, (2.0, 1.0, 3.0))
    polygons = plane_sections(box.vertices, box.tets, 0.4)
    area = sum(0.5 * abs(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(q[:, 1], np.roll(q[:, 0], -1)))
               for q in polygons)
    assert area == pytest.approx(6.0, rel=1e-12)
