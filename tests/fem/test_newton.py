"""FEM core, static equilibrium by Newton: patch test, beam theory, the reference solve, line
searches, chord steps, deadlines."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem.material import Material
from physcomp.fem.energy import stiffness
from physcomp.fem.newton import NewtonSolver, solve_static
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings
from physcomp.fem.stress import von_mises

from conftest import box_mesh
from fem_cases import RNG


def test_patch_test_affine_deformation_gives_uniform_stress():
    """Boundary vertices moved affinely, no gravity: the interior follows, stress is uniform."""
    mesh = box_mesh(3, 3, 3)
    V = mesh.vertices
    A = np.array([[1.05, 0.02, 0.0], [0.0, 0.97, 0.03], [0.01, 0.0, 1.02]])
    target = V @ A.T
    on_boundary = np.zeros(mesh.n_vertices, bool)
    on_boundary[np.unique(mesh.boundary_faces())] = True
    x0 = V.copy()
    x0[on_boundary] = target[on_boundary]
    material = Material(E=1e6, nu=0.3)
    pb = StaticProblem.create(mesh, material, on_boundary)
    res = NewtonSolver.for_problem(pb).solve(pb, x0, with_gravity=False, tol=1e-12)
    assert res.converged
    np.testing.assert_allclose(res.x, target, atol=1e-10)
    vm = von_mises(mesh, res.x, material)
    np.testing.assert_allclose(vm, vm[0], rtol=1e-8)


def test_rigid_motion_of_the_scene_moves_the_solution():
    """Translating the mesh translates the equilibrium; rotating mesh and gravity rotates it."""
    mesh = box_mesh(1, 1, 4, size=(0.2, 0.2, 1.0))
    material = Material(E=2e5, nu=0.3)
    fixed = mesh.vertices[:, 2] < 1e-9
    base = solve_static(mesh, material, fixed)
    assert base.converged
    t = np.array([3.0, -1.0, 2.0])
    moved = solve_static(mesh.with_vertices(mesh.vertices + t), material, fixed)
    np.testing.assert_allclose(moved.x - t, base.x, atol=1e-9)
    Q, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    rot = solve_static(mesh.with_vertices(mesh.vertices @ Q.T), material, fixed,
                       gravity=Q @ np.array([0.0, 0.0, -9.8]))
    np.testing.assert_allclose(rot.x, base.x @ Q.T, atol=1e-9)


def test_column_under_self_weight_matches_bar_theory():
    """nu = 0 column fixed at its base: top settles by rho g L^2 / (2 E) (small strain)."""
    L, E, rho = 1.0, 1.0e7, 1000.0
    mesh = box_mesh(1, 1, 10, size=(0.1, 0.1, L))
    res = solve_static(mesh, Material(E=E, nu=0.0, rho=rho), mesh.vertices[:, 2] < 1e-9)
    assert res.converged
    top = mesh.vertices[:, 2] > L - 1e-9
    settle = (res.x - mesh.vertices)[top, 2].mean()
    assert settle == pytest.approx(-rho * 9.8 * L ** 2 / (2 * E), rel=2e-3)


def test_cantilever_under_self_weight_converges_to_beam_theory():
    """Tip deflection q L^4 / (8 E I) of a square beam (L/h = 20); linear tets lock in bending,
    so the error must shrink with refinement (second order) and be small on the finer mesh."""
    L, h, E, rho = 1.0, 0.05, 1.0e9, 1000.0
    w_beam = -rho * 9.8 * h * h * L ** 4 / (8 * E * h ** 4 / 12)
    errors = []
    for nx, ny in ((20, 1), (40, 2), (80, 4)):
        mesh = box_mesh(nx, ny, ny, size=(L, h, h))
        res = solve_static(mesh, Material(E=E, nu=0.0, rho=rho), mesh.vertices[:, 0] < 1e-9)
        assert res.converged
        tip = mesh.vertices[:, 0] > L - 1e-9
        errors.append(abs((res.x - mesh.vertices)[tip, 2].mean() / w_beam - 1.0))
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] > 2.0
    assert errors[2] < 0.2


def test_reference_forward_solve(shared_data):
    """e547 at E 5e5, nu 0.45, rho 1000 with the default attachment (which selects exactly the
    reference's fixed.txt) reproduces the reference static_eq_debug.veg to 1% of its max
    displacement (SPEC section 6)."""
    from physcomp.mesh.io import read_tetmesh
    from physcomp.fem.scene import Scene, fixed_mask

    folder = shared_data / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"
    mesh = read_tetmesh(folder / "reconstruct_res.veg")
    reference = read_tetmesh(folder / "static_eq_debug.veg").vertices
    fixed = fixed_mask(mesh, Scene(kind="glued"))
    np.testing.assert_array_equal(np.flatnonzero(fixed), np.sort(np.loadtxt(folder / "fixed.txt", dtype=int)))
    res = solve_static(mesh, Material(E=5e5, nu=0.45, rho=1000), fixed)
    assert res.converged and res.iterations <= 200
    dist = np.linalg.norm(res.x - reference, axis=1)
    max_disp = np.linalg.norm(reference - mesh.vertices, axis=1).max()
    assert dist.max() < 0.01 * max_disp
    assert np.abs(res.x[fixed] - mesh.vertices[fixed]).max() == 0.0


@pytest.mark.parametrize("E", [2e4, 1e6])
def test_watchdog_and_monotone_line_search_find_the_same_equilibrium(E):
    """A soft cantilever that swings down through a large rotation (the tip drops 0.5-1 m on
    a 0.8 m beam): the watchdog search reaches the monotone search's equilibrium, in about as
    many iterations here (23 against 20 at E 2e4, 17 against 23 at 1e6) and in fewer on thin
    plant parts (e547: 22 against 57, bench/bench_convergence.py)."""
    mesh = box_mesh(16, 2, 2, size=(0.8, 0.04, 0.04))
    fixed = mesh.vertices[:, 0] < 1e-9
    runs = [solve_static(mesh, Material(E=E, nu=0.45), fixed, SolverSettings(tol=1e-10, watchdog=w))
            for w in (0, 2)]
    assert all(r.converged for r in runs)
    tip = mesh.vertices[:, 0] > 0.8 - 1e-9
    assert -(runs[0].x - mesh.vertices)[tip, 2].mean() > 0.5
    assert np.abs(runs[0].x - runs[1].x).max() < 1e-9
    assert runs[1].iterations <= runs[0].iterations + 5


def test_a_watchdog_solve_ending_on_a_saddle_is_solved_again_monotonically(monkeypatch):
    """When the equilibrium reached with watchdog steps is not stable (here: the stability
    test made to fail once), the monotone search solves again and says so."""
    mesh = box_mesh(16, 2, 2, size=(0.8, 0.04, 0.04))
    fixed = mesh.vertices[:, 0] < 1e-9
    problem = StaticProblem.create(mesh, Material(E=1e6, nu=0.45), fixed)
    straight = SolverSettings(rotation_aware=False)      # takes watchdog steps on this beam
    solver = NewtonSolver.for_problem(problem, straight)
    calls = []
    real = solver._ends_stable

    def fails_once(*a):
        calls.append(1)
        return len(calls) > 1 and real(*a)

    monkeypatch.setattr(solver, "_ends_stable", fails_once)
    res = solver.solve(problem)
    assert calls and res.converged and "unstable equilibrium" in res.message
    monotone = solve_static(mesh, Material(E=1e6, nu=0.45), fixed,
                            SolverSettings(watchdog=0, rotation_aware=False))
    assert np.abs(res.x - monotone.x).max() < 1e-9
    assert res.iterations > monotone.iterations


def test_stability_is_tested_only_where_the_last_step_was_not_exact(monkeypatch):
    """A watchdog solve whose last Newton matrix was the exact one (positive definite) needs
    no factorization at its end point (a factorization there, as for an adjoint solve, then
    serves every solve at that state)."""
    from physcomp.fem import linsolve

    mesh = box_mesh(16, 2, 2, size=(0.8, 0.04, 0.04))
    fixed = mesh.vertices[:, 0] < 1e-9
    problem = StaticProblem.create(mesh, Material(E=1e6, nu=0.45), fixed)
    solver = NewtonSolver.for_problem(problem, SolverSettings(rotation_aware=False))
    factorizations = []
    real = linsolve.SymmetricSolver.factorize
    monkeypatch.setattr(linsolve.SymmetricSolver, "factorize",
                        lambda self, A: factorizations.append(1) or real(self, A))
    stable = []
    monkeypatch.setattr(solver, "is_stable", lambda pb, x: stable.append(1) or True)
    res = solver.solve(problem)
    assert res.converged and res.iterations > 5
    assert not stable and len(factorizations) == res.iterations + res.projected_iterations
    n = len(factorizations)
    monkeypatch.undo()
    rhs = RNG.standard_normal(problem.pattern.n_free)
    solver.solve_tangent(problem, res.x, rhs)            # a new state: one factorization
    monkeypatch.setattr(linsolve.SymmetricSolver, "factorize",
                        lambda self, A: factorizations.append(1) or real(self, A))
    a = solver.solve_tangent(problem, res.x, rhs)        # the same state: none
    assert len(factorizations) == n
    np.testing.assert_allclose(stiffness(problem, res.x) @ a, rhs, rtol=1e-8, atol=1e-10)


def test_chord_steps_reach_the_same_equilibrium_with_fewer_factorizations():
    """On a mildly nonlinear solve (a 1 m cube under its own weight, strains of 2 %) the
    chord steps after the first exact Newton step replace the later factorizations and end
    at the equilibrium of the plain Newton iteration (to the tolerance)."""
    mesh = box_mesh(4, 4, 4)
    fixed = mesh.vertices[:, 2] < 1e-9
    material = Material(E=5e5, nu=0.45)
    chord = solve_static(mesh, material, fixed, SolverSettings(tol=1e-10))
    plain = solve_static(mesh, material, fixed, SolverSettings(tol=1e-10, chord_start=0.0))
    assert chord.converged and plain.converged
    assert chord.chord_steps > 0 and plain.chord_steps == 0
    assert chord.iterations < plain.iterations
    assert len(chord.residual_history) == chord.iterations + chord.chord_steps + 1
    np.testing.assert_allclose(chord.x, plain.x, atol=1e-9 * np.abs(plain.x - mesh.vertices).max())


def test_a_derived_problem_shares_the_pattern_and_one_symbolic_analysis(monkeypatch):
    """with_rest returns a new problem (the original is unchanged) on the same free-DOF
    pattern; one NewtonSolver solves both with a single symbolic analysis, and refuses a
    problem built on another pattern."""
    import dataclasses

    from physcomp.fem import linsolve

    pytest.importorskip("sksparse")
    calls = []
    real = linsolve._cholmod.analyze
    monkeypatch.setattr(linsolve._cholmod, "analyze", lambda *a, **k: calls.append(1) or real(*a, **k))
    mesh = box_mesh(2, 1, 1, size=(0.2, 0.1, 0.1))
    fixed = mesh.vertices[:, 0] < 1e-9
    problem = StaticProblem.create(mesh, Material(E=1e5), fixed)
    W = problem.rest.W.copy()
    plastic = problem.with_rest_positions(1.1 * mesh.vertices)
    assert plastic.pattern is problem.pattern and plastic is not problem
    np.testing.assert_array_equal(problem.rest.W, W)
    np.testing.assert_allclose(plastic.masses.sum(), 1.1 ** 3 * problem.masses.sum())
    with pytest.raises(dataclasses.FrozenInstanceError):
        problem.rest = plastic.rest
    solver = NewtonSolver.for_problem(problem, SolverSettings(linear_solver="cholmod"))
    assert solver.solve(problem).converged and solver.solve(plastic).converged
    assert len(calls) == 1
    with pytest.raises(ValueError, match="another free-DOF pattern"):
        solver.solve(StaticProblem.create(mesh, Material(E=1e5), fixed))


def test_a_solver_past_its_deadline_stops_unconverged_and_says_so():
    """NewtonSolver.deadline (a stage's time budget) stops every solve at the next iteration
    with "time budget reached"; without one the same solve converges."""
    import time

    from physcomp.fem.newton import TIME_BUDGET

    mesh = box_mesh(4, 1, 1, size=(0.2, 0.05, 0.05))
    problem = StaticProblem.create(mesh, Material(E=1e5), mesh.vertices[:, 0] < 1e-9)
    late = NewtonSolver.for_problem(problem, deadline=time.perf_counter() - 1.0).solve(problem)
    assert not late.converged and late.iterations == 0 and TIME_BUDGET in late.message
    assert NewtonSolver.for_problem(problem).solve(problem).converged
