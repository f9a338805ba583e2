"""FEM core: finite-difference checks of every derivative, patch test, invariances."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem import neohookean as nh
from physcomp.fem.elements import (deformation_gradient, element_forces, element_hessians, elastic_energy,
                                   rest_data, rest_matrices, rest_matrix_gradient)
from physcomp.fem.material import Material, lame
from physcomp.fem.energy import potential, residual, stiffness
from physcomp.fem.newton import NewtonSolver, solve_static
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings
from physcomp.fem.stress import cauchy_stress, von_mises, von_mises_of

from conftest import box_mesh

MU, LAM = lame(Material(E=1.0e5, nu=0.45))
RNG = np.random.default_rng(7)


def random_F(n, inverted=False):
    F = np.eye(3) + 0.4 * RNG.standard_normal((n, 3, 3))
    if inverted:
        F[:, :, 0] *= -1.0
    return F


def random_spd(n, spread=0.3):
    A = RNG.standard_normal((n, 3, 3)) * spread
    S = np.eye(3) + 0.5 * (A + np.swapaxes(A, 1, 2))
    w, Q = np.linalg.eigh(S)
    return np.einsum("zij,zj,zkj->zik", Q, np.maximum(w, 0.3), Q)


def random_elements(n):
    """Rest matrices of random well-shaped tets and random current positions."""
    X = RNG.standard_normal((n, 4, 3)) * 0.1
    D = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    flip = np.linalg.det(D) < 0
    X[flip, 1], X[flip, 2] = X[flip, 2].copy(), X[flip, 1].copy()
    x = X + 0.03 * RNG.standard_normal(X.shape)
    return X, x


@pytest.mark.parametrize("inverted", [False, True])
def test_piola_is_energy_gradient(inverted):
    F = random_F(20, inverted)
    dF = RNG.standard_normal(F.shape)
    h = 1e-6
    fd = (nh.energy_density(F + h * dF, MU, LAM) - nh.energy_density(F - h * dF, MU, LAM)) / (2 * h)
    an = np.einsum("zij,zij->z", nh.first_piola(F, MU, LAM), dF)
    np.testing.assert_allclose(an, fd, rtol=1e-6, atol=1e-6 * MU)


@pytest.mark.parametrize("inverted", [False, True])
def test_piola_differential_is_piola_derivative(inverted):
    F = random_F(20, inverted)
    dF = RNG.standard_normal(F.shape)
    h = 1e-6
    fd = (nh.first_piola(F + h * dF, MU, LAM) - nh.first_piola(F - h * dF, MU, LAM)) / (2 * h)
    np.testing.assert_allclose(nh.piola_differential(F, dF, MU, LAM), fd, rtol=1e-6, atol=1e-5 * MU)


def test_rest_state_is_stress_free():
    F = np.tile(np.eye(3), (3, 1, 1))
    assert np.allclose(nh.energy_density(F, MU, LAM), 0.0)
    assert np.allclose(nh.first_piola(F, MU, LAM), 0.0)


def _element_energy(X, x, Fp=None):
    R = np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    rest = rest_data(R if Fp is None else Fp @ R)
    return rest, deformation_gradient(x, rest.G)


@pytest.mark.parametrize("plastic", [False, True])
def test_element_forces_and_hessians_by_finite_differences(plastic):
    X, x = random_elements(10)
    Fp = random_spd(10) if plastic else None
    rest, F = _element_energy(X, x, Fp)
    forces = element_forces(F, rest, MU, LAM).reshape(10, 12)
    hess = element_hessians(F, rest, MU, LAM)
    h = 1e-7
    for k in range(12):
        dx = np.zeros((10, 12))
        dx[:, k] = h
        xp, xm = x + dx.reshape(10, 4, 3), x - dx.reshape(10, 4, 3)
        Ep = rest.W * nh.energy_density(deformation_gradient(xp, rest.G), MU, LAM)
        Em = rest.W * nh.energy_density(deformation_gradient(xm, rest.G), MU, LAM)
        np.testing.assert_allclose(forces[:, k], (Ep - Em) / (2 * h), rtol=1e-5, atol=1e-9)
        fp = element_forces(deformation_gradient(xp, rest.G), rest, MU, LAM).reshape(10, 12)
        fm = element_forces(deformation_gradient(xm, rest.G), rest, MU, LAM).reshape(10, 12)
        np.testing.assert_allclose(hess[:, :, k], (fp - fm) / (2 * h), rtol=1e-5,
                                   atol=1e-6 * np.abs(hess).max())
    assert np.allclose(hess, np.swapaxes(hess, 1, 2))


def test_hessian_of_inverted_element():
    X, _ = random_elements(5)
    x = X + 0.002 * RNG.standard_normal(X.shape)
    n = np.cross(x[:, 2] - x[:, 1], x[:, 3] - x[:, 1])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    off = np.einsum("zi,zi->z", x[:, 0] - x[:, 1], n)
    x[:, 0] -= 2.0 * off[:, None] * n  # mirror vertex 0 through the opposite face's plane
    rest, F = _element_energy(X, x)
    assert np.all(nh.det3(F) < 0)
    hess = element_hessians(F, rest, MU, LAM)
    h = 1e-7
    dx = RNG.standard_normal((5, 4, 3))
    fp = element_forces(deformation_gradient(x + h * dx, rest.G), rest, MU, LAM)
    fm = element_forces(deformation_gradient(x - h * dx, rest.G), rest, MU, LAM)
    fd = ((fp - fm) / (2 * h)).reshape(5, 12)
    np.testing.assert_allclose(np.einsum("zij,zj->zi", hess, dx.reshape(5, 12)), fd, rtol=1e-5,
                               atol=1e-6 * np.abs(hess).max())


def dP_dF(F):
    """The explicit 9x9 dP/dF (Z, 9, 9) from the numpy directional derivative."""
    M = np.zeros((len(F), 9, 9))
    for k in range(9):
        dF = np.zeros_like(F)
        dF.reshape(len(F), 9)[:, k] = 1.0
        M[:, :, k] = nh.piola_differential(F, dF, MU, LAM).reshape(len(F), 9)
    return M


def test_analytic_eigensystem_of_dP_dF():
    """The closed-form eigenpairs (twist, flip, scaling) rebuild dP/dF to round-off and are
    orthonormal, for ordinary, inverted, flat, collapsed and repeated-singular-value F."""
    from physcomp.fem.eigensystem import eigensystem, workspace

    lam_s, alpha = nh.stable_params(MU, LAM)
    special = np.array([np.eye(3), np.diag([1.0, 1.0, 0.0]), np.zeros((3, 3)),
                        np.diag([2.0, 1.0, -0.5]), np.outer([1.0, 2.0, 3.0], [0.1, 0.3, -1.0])])
    F = np.concatenate([random_F(20), random_F(20, inverted=True), special])
    M = dP_dF(F)
    ws = workspace()
    for z in range(len(F)):
        lam, modes = np.empty(9), np.empty((9, 3, 3))
        eigensystem(F[z], MU, lam_s, alpha, lam, modes, ws)
        Q = modes.reshape(9, 9)
        np.testing.assert_allclose(Q @ Q.T, np.eye(9), atol=1e-12)
        np.testing.assert_allclose(Q.T @ np.diag(lam) @ Q, M[z], atol=1e-12 * np.abs(M[z]).max())


def test_psd_projection():
    """The projected element Hessian is G^T [dP/dF]_+ G W with dP/dF clamped by numpy's eigh
    (the analytic eigensystem gives the same), positive semi-definite, and the exact Hessian
    wherever that already is.  The clamp of the whole 12x12 block by eigh (the projection of
    earlier versions) agrees with it exactly there too; elsewhere both are PSD but differ (they
    clamp in different metrics)."""
    X, x = random_elements(30)
    x[:20] *= 1.8                                   # stretched: indefinite
    Q0, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    x[20:] = X[20:] @ (Q0 * np.sign(np.linalg.det(Q0))).T   # rotated rest: semi-definite
    rest, F = _element_energy(X, x)
    K = element_hessians(F, rest, MU, LAM)
    Kp = element_hessians(F, rest, MU, LAM, project=True)
    w, Q = np.linalg.eigh(dP_dF(F))
    M_plus = np.einsum("zij,zj,zkj->zik", Q, np.maximum(w, 0.0), Q)
    B = np.einsum("rs,zac->zrcas", np.eye(3), rest.G).reshape(len(F), 9, 12)   # vec F = B x_e
    reference = rest.W[:, None, None] * np.einsum("zfi,zfg,zgj->zij", B, M_plus, B)
    scale = np.abs(K).max()
    np.testing.assert_allclose(Kp, reference, atol=1e-10 * scale)
    assert np.linalg.eigvalsh(Kp).min() > -1e-9 * scale
    wK, QK = np.linalg.eigh(K)
    eigh_clamp = np.einsum("zij,zj,zkj->zik", QK, np.maximum(wK, 0.0), QK)
    ok = wK.min(axis=1) >= -1e-12 * scale
    assert 0 < ok.sum() < len(F)
    np.testing.assert_allclose(Kp[ok], K[ok], atol=1e-9 * scale)
    np.testing.assert_allclose(eigh_clamp[ok], K[ok], atol=1e-9 * scale)
    assert np.abs(Kp[~ok] - K[~ok]).max() > 1e-6 * scale


def test_rest_matrix_gradient_by_finite_differences():
    X, x = random_elements(8)
    Fp = random_spd(8)
    R = Fp @ np.swapaxes(X[:, 1:] - X[:, :1], 1, 2)
    lam_e = RNG.standard_normal((8, 4, 3))

    def weighted_force(Rm):
        rest = rest_data(Rm)
        return np.einsum("zar,zar->z", lam_e, element_forces(deformation_gradient(x, rest.G), rest, MU, LAM))

    rest = rest_data(R)
    an = rest_matrix_gradient(deformation_gradient(x, rest.G), rest, lam_e, MU, LAM)
    h = 1e-7 * np.abs(R).max()
    for i in range(3):
        for j in range(3):
            dR = np.zeros_like(R)
            dR[:, i, j] = h
            fd = (weighted_force(R + dR) - weighted_force(R - dR)) / (2 * h)
            np.testing.assert_allclose(an[:, i, j], fd, rtol=1e-5, atol=1e-7 * np.abs(an).max())


def test_plastic_scaling_scales_the_rest_shape():
    """Fp = s I makes s X the stress-free state and scales the volume (and mass) by s^3."""
    mesh = box_mesh(2, 2, 2)
    s = 1.3
    Fp = np.tile(s * np.eye(3), (mesh.n_tets, 1, 1))
    pb = StaticProblem.create(mesh, Material(), np.zeros(mesh.n_vertices, bool), Fp=Fp)
    assert abs(potential(pb, s * mesh.vertices, with_gravity=False)) < 1e-12
    assert np.abs(residual(pb, s * mesh.vertices, with_gravity=False)).max() < 1e-9
    np.testing.assert_allclose(pb.rest.W, s ** 3 * mesh.volumes())
    np.testing.assert_allclose(pb.masses.sum(), s ** 3 * mesh.volumes().sum() * pb.material.rho)
    assert potential(pb, mesh.vertices, with_gravity=False) > 1.0


def test_energy_and_forces_rotation_translation_invariant():
    X, x = random_elements(6)
    rest, F = _element_energy(X, x)
    Q, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    y = x @ Q.T + np.array([0.3, -2.0, 5.0])
    Fy = deformation_gradient(y, rest.G)
    assert np.isclose(elastic_energy(Fy, rest, MU, LAM), elastic_energy(F, rest, MU, LAM), rtol=1e-10)
    np.testing.assert_allclose(element_forces(Fy, rest, MU, LAM),
                               element_forces(F, rest, MU, LAM) @ Q.T, atol=1e-9)
    # stresses are objective: von Mises is unchanged
    np.testing.assert_allclose(von_mises_of(cauchy_stress(Fy, MU, LAM)),
                               von_mises_of(cauchy_stress(F, MU, LAM)), rtol=1e-9)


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


def test_linear_solvers_agree():
    pytest.importorskip("sksparse")
    mesh = box_mesh(1, 1, 4, size=(0.2, 0.2, 1.0))
    fixed = mesh.vertices[:, 2] < 1e-9
    a = solve_static(mesh, Material(E=1e5), fixed, SolverSettings(linear_solver="cholmod"))
    b = solve_static(mesh, Material(E=1e5), fixed, SolverSettings(linear_solver="scipy"))
    assert a.linear_solver == "cholmod" and b.linear_solver == "scipy"
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)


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


def test_the_fixed_pattern_assembles_what_a_dense_sum_does():
    """The compiled pattern build and refills (full matrix, and the lower triangle that
    CHOLMOD reads) equal a dense sum of the element blocks over the free DOFs, for a DOF
    mask that frees single coordinates of some vertices too."""
    from physcomp.fem.assembly import FreeDofPattern, element_dofs

    mesh = box_mesh(2, 2, 1)
    free = RNG.random(3 * mesh.n_vertices) > 0.3
    pattern = FreeDofPattern(mesh.tets, free)
    A = RNG.standard_normal((mesh.n_tets, 12, 12))
    Ke = A + np.swapaxes(A, 1, 2)
    dense = np.zeros((3 * mesh.n_vertices,) * 2)
    dofs = element_dofs(mesh.tets)
    for z in range(mesh.n_tets):
        dense[np.ix_(dofs[z], dofs[z])] += Ke[z]
    dense = dense[np.ix_(free, free)]
    diagonal = RNG.standard_normal(pattern.n_free)
    np.testing.assert_allclose(pattern.matrix(Ke, diagonal).toarray(), dense + np.diag(diagonal),
                               atol=1e-12)
    from physcomp.fem.kernels import scatter_blocks
    slots, nnz = pattern.slots(lower=True)
    lower = pattern.wrap(scatter_blocks(Ke, slots, nnz), diagonal.copy(), lower=True)
    np.testing.assert_allclose(lower.toarray(), np.tril(dense + np.diag(diagonal)), atol=1e-12)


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


def test_compiled_energy_and_forces_match_the_formulas():
    """The Newton loop's compiled energy and forces (physcomp.fem.kernels, in terms of the
    displacement gradient) agree with the formulas of physcomp.fem.neohookean, with and
    without a plastic field."""
    mesh = box_mesh(2, 2, 2)
    x = mesh.vertices + 0.1 * RNG.standard_normal(mesh.vertices.shape)
    free = np.zeros(mesh.n_vertices, bool)
    for Fp in (None, random_spd(mesh.n_tets)):
        pb = StaticProblem.create(mesh, Material(E=1.0e5, nu=0.45), free, Fp=Fp)
        F = deformation_gradient(x[mesh.tets], pb.rest.G)
        assert potential(pb, x, with_gravity=False) == pytest.approx(
            elastic_energy(F, pb.rest, MU, LAM), rel=1e-12)
        fe = element_forces(F, pb.rest, MU, LAM)
        np.testing.assert_allclose(residual(pb, x, with_gravity=False), pb.pattern.vector(fe),
                                   rtol=1e-11, atol=1e-12 * np.abs(fe).max())


def test_energy_and_forces_keep_their_precision_at_tiny_strains():
    """At strains of 1e-12 (E 1e12 Pa under self weight) the energy and forces computed from
    the displacement are those of linear elasticity, mu |sym H|^2 + lam/2 (tr H)^2 and its
    gradient, to 1e-9, while the form in F has lost every digit of them."""
    mesh = box_mesh(2, 2, 2, size=(1e-3, 1e-3, 1e-3))
    free = np.zeros(mesh.n_vertices, bool)
    pb = StaticProblem.create(mesh, Material(E=1.0e5, nu=0.45), free)
    u = 1e-15 * RNG.standard_normal(mesh.vertices.shape)            # strain ~ 1e-12
    H = np.einsum("zar,zac->zrc", u[mesh.tets], pb.rest.G)
    S = 0.5 * (H + np.swapaxes(H, 1, 2))
    tr = np.einsum("zii->z", H)
    linear = float(pb.rest.W @ (MU * np.einsum("zij,zij->z", S, S) + 0.5 * LAM * tr ** 2))
    from physcomp.fem.energy import displacement_potential, displacement_residual

    assert displacement_potential(pb, u, with_gravity=False) == pytest.approx(linear, rel=1e-9)
    stress = 2 * MU * S + LAM * tr[:, None, None] * np.eye(3)
    f_lin = pb.pattern.vector(pb.rest.W[:, None, None] * np.einsum("zrc,zac->zar", stress, pb.rest.G))
    np.testing.assert_allclose(displacement_residual(pb, u, with_gravity=False), f_lin,
                               rtol=0, atol=1e-9 * np.abs(f_lin).max())
    F_form = elastic_energy(deformation_gradient((mesh.vertices + u)[mesh.tets], pb.rest.G),
                            pb.rest, MU, LAM)
    assert abs(F_form - linear) > 10 * abs(linear)


@pytest.mark.parametrize("backend", ["scipy", "cholmod"])
def test_an_indefinite_or_singular_matrix_raises_not_positive_definite(backend):
    """The factorization reports an indefinite or singular matrix by type, not by a flag."""
    import scipy.sparse as sp

    from physcomp.errors import NotPositiveDefinite
    from physcomp.fem.linsolve import SymmetricSolver, available_backends

    if backend not in available_backends():
        pytest.skip(f"{backend} is not installed")
    def matrix(a, b):  # one sparsity pattern, as the solver requires
        return sp.csr_matrix(np.array([[a, b, 0.0], [b, 1.0, 0.0], [0.0, 0.0, 3.0]]))

    solver = SymmetricSolver(backend)
    solver.factorize(matrix(2.0, 0.5))
    np.testing.assert_allclose(solver.solve(np.array([2.5, 1.5, 3.0])), 1.0)
    for a, b in ((-2.0, 0.5), (1.0, 2.0), (1.0, 1.0)):    # indefinite twice, then singular
        with pytest.raises(NotPositiveDefinite):
            solver.factorize(matrix(a, b))
    solver.factorize(matrix(2.0, 0.5))
    np.testing.assert_allclose(solver.solve(np.array([2.5, 1.5, 3.0])), 1.0)


def test_an_unavailable_linear_solver_is_a_one_line_error(tmp_path, monkeypatch):
    """`physcomp simulate --linear-solver cholmod` without scikit-sparse: a ConfigError, printed
    as one line with exit code 1 (no traceback)."""
    from typer.testing import CliRunner

    from physcomp.errors import ConfigError
    from physcomp.fem import linsolve
    from physcomp.mesh.io import write_vtu
    from physcomp_cli.app import app

    monkeypatch.setattr(linsolve, "_cholmod", None)
    with pytest.raises(ConfigError, match="'cholmod' is not available"):
        linsolve.resolve_backend("cholmod")
    write_vtu(tmp_path / "box.vtu", box_mesh(1, 1, 2))
    r = CliRunner().invoke(app, ["simulate", str(tmp_path / "box.vtu"), "-o", str(tmp_path / "s.vtu"),
                                 "--linear-solver", "cholmod"])
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit)
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "cholmod" in lines[0]
    assert not (tmp_path / "s.vtu").exists()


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
