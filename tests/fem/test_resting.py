"""The resting scene (SPEC sections 2-4): an object on a floor, each variant simulated on its
own, standability as the resting equilibrium's verdict (physcomp.fem.resting)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from physcomp.fem.energy import potential
from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.problem import StaticProblem
from physcomp.fem.resting import element_masses, mass_centre, rest_on_floor, settle_rigid
from physcomp.fem.scene import Scene
from physcomp.fem.simulation import simulate
from physcomp.inverse.rest_shape import inverse_rest_positions
from physcomp.inverse.settings import OptimizeSettings
from physcomp.mesh.tetmesh import TetMesh, box_mesh
from physcomp.metrics.change import hausdorff, surface_distance
from physcomp.metrics.settings import EvaluateSettings
from conftest import evaluate_one
from physcomp.metrics.evaluation import evaluate_rest
from pipelines.evaluate import evaluate_variant

SMALL = EvaluateSettings(image_size=32)


def leaning_column(size: float, lean: float) -> TetMesh:
    """A column of square base 0.2 size and height size [m], sheared so that its top moves
    ``lean`` base widths: its centre of mass lies lean/2 widths from the base's centre, so
    over the base edge at lean = 1."""
    w = 0.2 * size
    m = box_mesh(3, 3, 10, size=(w, w, size))
    v = m.vertices.copy()
    v[:, 0] += lean * w * v[:, 2] / size
    return TetMesh(v, m.tets)


# --- each variant on its own: a saddle is no equilibrium ------------------------------------

@pytest.fixture(scope="module")
def saddle():
    """A 1 mm x 5 cm column at E 5e4, glued at its foot, is far above its self-weight buckling
    length (7.84 E I / rho g A)^(1/3) = 15 mm: its straight shape T is an equilibrium of the
    rest shape X that inverse statics finds for it, but a saddle of the potential."""
    T = box_mesh(1, 1, 25, size=(1e-3, 1e-3, 0.05))
    material = Material(E=5e4, nu=0.45, rho=1000)
    problem = StaticProblem.create(T, material, T.vertices[:, 2] < 1e-9)
    newton = NewtonSolver.for_problem(problem)
    ref = inverse_rest_positions(newton, problem, T.vertices, T.vertices,
                                 OptimizeSettings(refine_max_iter=30))
    assert ref.unstable       # inverse statics says so itself
    return T, T.with_vertices(ref.X), material, problem.with_rest_positions(ref.X), newton


def test_a_solve_started_at_a_saddle_is_unstable_not_converged(saddle):
    """Started at the saddle (the target, an equilibrium to 1e-4), Newton stops at once; the
    end-point stability test (exact Hessian) must refuse it rather than call it converged."""
    T, _, _, problem, newton = saddle
    assert not newton.is_stable(problem, T.vertices)
    res = newton.solve(problem, T.vertices)
    assert not res.converged and res.unstable and "unstable equilibrium" in res.message


def test_ours_is_simulated_from_its_rest_shape_not_from_the_target(saddle):
    """The evaluate stage offers no start (no warm start from the target); the ours row of
    the saddle's rest shape, simulated from itself, does not come back as the target: it
    fails (no stable equilibrium near it) instead of reporting the target's metrics."""
    T, X, material, _, _ = saddle
    for f in (evaluate_variant, evaluate_rest):
        assert not {"initial_guess", "x0", "start"} & set(inspect.signature(f).parameters)
    shape = evaluate_one("saddle", "M", T, ours=X, material=material,
                           scene=Scene(kind="glued", fix_below=1e-9), settings=SMALL)
    ours = shape.variants[1].row
    assert ours["variant"] == "ours"
    if ours["status"] == "ok":   # it found another, stable equilibrium: far from the target
        assert ours["target_gap_max_m"] > 1e-3
    else:
        assert ours["converged"] is False and ours["error"]


# --- the resting equilibrium -------------------------------------------------------------------

def test_reactions_are_the_energy_gradient_and_carry_the_weight():
    """The reactions (residuals of the held DOFs) equal the finite-difference derivative of
    the total potential at a contact vertex, all push up, and sum to the weight (zero net
    horizontal force)."""
    mesh = box_mesh(3, 3, 3, size=(0.05, 0.04, 0.03))
    material = Material(E=5e4)
    r = rest_on_floor(mesh, material, Scene())
    assert r.converged and r.stable and r.standable
    weight = element_masses(mesh.vertices, mesh.tets, material.rho).sum() * 9.8
    np.testing.assert_allclose(r.reactions.sum(axis=0), [0, 0, weight], atol=1e-6 * weight)
    assert np.all(r.reactions[r.contacts, 2] >= -1e-6 * weight)
    free = StaticProblem.create(mesh.with_vertices(r.rest_pose), material,
                                np.zeros(mesh.n_vertices, bool))
    i = int(np.flatnonzero(r.contacts)[4])
    for axis in range(3):
        h = 1e-9
        e = np.zeros_like(r.x)
        e[i, axis] = h
        fd = (potential(free, r.x + e) - potential(free, r.x - e)) / (2 * h)
        assert fd == pytest.approx(r.reactions[i, axis], rel=1e-4, abs=1e-7 * weight)


@pytest.mark.parametrize("size,E", [(0.05, 5e7), (1.0, 1e9)])
def test_a_column_just_inside_its_base_stands_and_just_outside_topples(size, E):
    """Centre of mass 2 % of the base width inside (lean 0.96) or outside (1.04) its edge,
    stiff (the sag moves it by far less): the resting verdict and the rigid-body verdict
    agree, at 5 cm as at 1 m; the margin is the exact geometric one."""
    for lean, stands in ((0.96, True), (1.04, False)):
        shape = evaluate_one("col", "M", leaning_column(size, lean), material=Material(E=E),
                               settings=SMALL)
        row = shape.variants[0].row
        assert row["status"] == "ok", row["error"]
        assert row["scene"] == "resting"
        assert row["standable"] is stands and row["standable_dynamic"] is stands
        assert row["stand_margin_m"] == pytest.approx((1 - lean) / 2 * 0.2 * size,
                                                      rel=0.01, abs=1e-6 * size)
        if not stands:
            assert row["tilt_deg"] > 20 and row["stand_verdict"] == "topples"


@pytest.mark.parametrize("E,stands", [(3e4, False), (1e7, True)])
def test_a_slender_column_below_its_buckling_modulus_bends_over(E, stands):
    """A 4 mm square, 5 cm column resting on its foot, leaning 0.1 of its width: its
    self-weight buckling modulus (clamped foot, free top) is 12 rho g L^3 / (7.837 a^2) =
    1.2e5 Pa.  Below it (3e4) the resting solve finds it bent over, turned past 20 deg
    (topples, no margin); far above it (1e7) it stands nearly straight: the soft shapes that
    the reference's glued band held up are judged by their own physics."""
    a, L = 4e-3, 0.05
    m = box_mesh(2, 2, 25, size=(a, a, L))
    v = m.vertices.copy()
    v[:, 0] += 0.1 * a * v[:, 2] / L
    r = rest_on_floor(TetMesh(v, m.tets), Material(E=E, nu=0.45, rho=1000.0))
    assert r.standable is stands, r.message
    if stands:
        assert r.tilt_deg < 1.0 and r.margin_m > 0
    else:
        assert r.toppled and r.tilt_deg > 20.0 and "over" in r.message


def test_a_topple_is_said_at_once():
    """A column whose centre of mass lies outside its base has no resting equilibrium: the
    solve says so after its first elastic round (which a soft rest shape made to deform
    into a standing one needs), without churning contact sets; the margin is the base's."""
    r = rest_on_floor(leaning_column(0.05, 1.5), Material(E=5e5), Scene())
    assert r.toppled and not r.standable and r.rounds <= 2 and "topples" in r.message
    assert r.margin_m == pytest.approx(-0.25 * 0.2 * 0.05)


def test_rigid_settling_rocks_a_tilted_base_onto_its_hull():
    """A unit box whose one bottom corner is 0.1 lower, its centre of mass pushed towards +x:
    it rocks about that corner onto the box's bottom face tilted by atan(0.1) (the
    rigid-body equilibrium on its hull), and lands with its lowest point on the floor."""
    from itertools import product

    pts = np.array(list(product([0, 1], [0, 1], [0, 2])), float)
    pts[0, 2] = -0.1
    pose, first = settle_rigid(pts, pts.mean(axis=0) + [0.1, 0, 0], 1e-9, 20.0)
    assert first < 0 and not pose.toppled
    assert pose.tilt_deg == pytest.approx(np.degrees(np.arctan(0.1)), abs=1e-9)
    assert pose.apply(pts)[:, 2].min() == pytest.approx(0.0, abs=1e-15)


def stool(short: float, cell: float = 0.05 / 7) -> tuple[TetMesh, np.ndarray]:
    """A stool 5 x 3.6 x 3.6 cm: a seat one cell thick on four legs one cell square and four
    cells tall, the seat overhanging by two cells at -x (its centre of mass inside the
    triangle of the three long legs); the leg at (+x, +y) ``short`` [m] short.  Returns the
    mesh and the mask of that leg's foot vertices."""
    m = box_mesh(7, 5, 5, size=(7 * cell, 5 * cell, 5 * cell))
    i, j, k = np.floor(m.vertices[m.tets].mean(axis=1) / cell).astype(int).T
    keep = (k == 4) | (np.isin(i, (2, 6)) & np.isin(j, (0, 4)))
    used, tets = np.unique(m.tets[keep], return_inverse=True)
    v = m.vertices[used].copy()
    leg = (v[:, 0] >= 6 * cell - 1e-9) & (v[:, 1] >= 4 * cell - 1e-9) & (v[:, 2] < 4 * cell - 1e-9)
    v[leg, 2] += short * (1 - v[leg, 2] / (4 * cell))
    return TetMesh(v, tets.reshape(-1, 4)), leg & (np.abs(v[:, 2] - short) < 1e-12)


@pytest.mark.parametrize("E,four", [(3e4, True), (2e5, False)])
def test_a_stool_with_a_short_leg_rests_on_the_legs_the_physics_says(E, four):
    """One leg 1.5 mm short.  Rigid, the stool stands on its three long legs (the centre of
    mass is inside their triangle: no roll; the sag alone tilts it below 1 deg).  Elastic, the seat corner over the short leg
    sags under its own weight; the short leg reaches the floor exactly where that sag, on
    three legs, exceeds 1.5 mm (measured here with the leg 10 mm short, which never
    touches): at E 3e4 Pa the corner sags 3.5 mm, so the stool rests on all four legs with
    a compressive reaction under the short one; at E 2e5 Pa it sags about 0.5 mm, so it
    rests on three and the short foot stays above the floor."""
    far, far_foot = stool(10e-3)
    free = rest_on_floor(far, Material(E=E), Scene())
    assert free.converged and free.x[far_foot, 2].min() > 0
    sag = 10e-3 - free.x[far_foot, 2].min()
    assert bool(sag > 1.5e-3) == four
    mesh, foot = stool(1.5e-3)
    r = rest_on_floor(mesh, Material(E=E), Scene())
    assert r.converged and r.standable and r.pose.tilt_deg == 0.0 and r.tilt_deg < 2.0
    if four:
        assert r.contacts[foot].any() and r.reactions[foot, 2].sum() > 0
    else:
        assert not r.contacts[foot].any() and r.x[foot, 2].min() > 0


def rocker(R: float = 0.05) -> TetMesh:
    """A block 4 x 1 x 2 cm whose bottom lies on the sphere of radius R [m] centred R above
    the floor (its lowest point at x = 0), off centre in x (-1.5 to 2.5 cm): a body that
    rolls until its centre of mass is over the sphere's centre.  Fine in x (0.67 mm cells,
    0.76 deg facets), an odd count across y (a facet row on the symmetry plane)."""
    m = box_mesh(60, 5, 3, size=(1.0, 1.0, 1.0))
    u = m.vertices
    x, y = -0.015 + 0.04 * u[:, 0], 0.01 * (u[:, 1] - 0.5)
    v = np.stack([x, y, R - np.sqrt(R * R - x * x - y * y) + 0.02 * u[:, 2]], axis=1)
    return TetMesh.oriented(v, m.tets)


def test_a_rounded_base_settles_at_its_analytic_tilt():
    """On a sphere of radius R the contact lies under the centre O: the rigid equilibrium puts
    the centre of mass c over O, a tilt of atan(c_x / (R - c_z)) (7.4 deg here).  Stiff, the
    resting solve settles there within 1 deg (facets of 0.76 deg), reports it, and stands;
    the rigid-body cross-check (rocking damped) ends at the same tilt."""
    mesh, R = rocker(), 0.05
    c = mass_centre(mesh.vertices, mesh.tets, element_masses(mesh.vertices, mesh.tets, 1000.0))
    analytic = np.degrees(np.arctan2(c[0], R - c[2]))
    shape = evaluate_one("rocker", "M", mesh, material=Material(E=1e8), settings=SMALL)
    row = shape.variants[0].row
    assert row["status"] == "ok", row["error"]
    assert row["standable"] and abs(row["tilt_deg"] - analytic) < 1.0
    assert row["standable_dynamic"] and abs(row["dynamic_tilt_deg"] - analytic) < 1.0
    assert row["dynamic_max_tilt_deg"] >= row["dynamic_tilt_deg"]


def test_simulate_in_a_glued_scene_is_the_reference_solve():
    """The glued scene is one Newton solve with the band held (as the reference): no roll, no
    resting verdict."""
    mesh = leaning_column(0.05, 1.5)                  # topples resting; glued it is held
    sim = simulate(mesh, Material(E=5e5), Scene(kind="glued"))
    assert sim.converged and sim.resting is None and sim.held.sum() == 16


# --- the change as a user sees it ---------------------------------------------------------------

def test_surface_distance_is_exact_on_a_box():
    """Points to a box surface: the closest-point search matches the analytic distance."""
    mesh = box_mesh(3, 3, 3)
    P = np.random.default_rng(0).uniform(-0.5, 1.5, (300, 3))
    inside = np.all((P > 0) & (P < 1), axis=1)
    exact = np.where(inside, np.minimum(P, 1 - P).min(axis=1),
                     np.linalg.norm(np.maximum(0, np.maximum(-P, P - 1)), axis=1))
    np.testing.assert_allclose(surface_distance(P, mesh.vertices, mesh.boundary_faces()), exact,
                               atol=1e-12)


def test_hausdorff_of_a_squashed_sole_is_its_largest_move():
    """Flattening the bottom 2 mm of a box into 0.2 mm moves its sole up by 1.8 mm: the
    symmetric Hausdorff distance sees 1.8 mm where the RMS over all vertices is far less."""
    mesh = box_mesh(4, 4, 10, size=(0.02, 0.02, 0.05))
    v = mesh.vertices.copy()
    low = v[:, 2] <= 0.002 + 1e-12
    v[low, 2] = 0.0018 + v[low, 2] * 0.1
    d = hausdorff(mesh.vertices, v, mesh.boundary_faces())
    assert d == pytest.approx(1.8e-3, rel=1e-9)
    assert np.sqrt(np.mean(np.sum((v - mesh.vertices) ** 2, axis=1))) < 0.5 * d
