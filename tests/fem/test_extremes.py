"""Numerics at the extremes: each case ends in correct physics or a clear failure, never a
hang, a NaN or a silent wrong answer.  Also the scene-driven terms (contact, linear model)."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.errors import ConfigError
from physcomp.fem.material import Material
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse.scene_rule import holding
from physcomp.inverse import parameters as fp
from physcomp.mesh.quality import min_dihedral_deg
from physcomp.fem.scene import Scene, build_constraints
from physcomp.fem.newton import NewtonSolver, solve_static
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings
from physcomp.mesh.tetmesh import TetMesh

from conftest import box_mesh


def column(scale=1.0, n=6):
    return box_mesh(1, 1, n, size=(0.2 * scale, 0.2 * scale, 1.0 * scale))


def base(mesh):
    return mesh.vertices[:, 2] < mesh.vertices[:, 2].min() + 1e-9


def assert_clear_outcome(res):
    assert np.all(np.isfinite(res.x))
    if res.converged:
        assert res.rel_residual <= 1e-6
    else:
        assert res.message and "converged" not in res.message


@pytest.mark.parametrize("E", [1e2, 1e3, 5e3, 5e4, 5e5, 1e7, 1e9, 1e11])
def test_youngs_modulus_range(E):
    """A 1 m column: stiff ones converge with the bar-theory settlement; a soft one (E 1e2 Pa
    cannot carry 1 m of its own weight) either converges to a crushed state or says it did
    not converge, within the iteration cap.  Below E = 3.8e5 Pa the 1 m column is longer than
    its self-weight buckling length (7.84 E I / (rho g A))^(1/3): its straight equilibrium is
    a saddle, which the solve reports as unstable (not converged) unless it finds a stable
    bent one."""
    mesh = column()
    res = solve_static(mesh, Material(E=E, nu=0.3), base(mesh), SolverSettings(max_iter=100))
    assert_clear_outcome(res)
    if E >= 1e7:
        assert res.converged
        top = mesh.vertices[:, 2] > 1 - 1e-9
        settle = -(res.x - mesh.vertices)[top, 2].mean()
        bar = 1000 * 9.8 / (2 * E)
        assert 0.8 * bar < settle < 1.05 * bar  # lateral constraint at the base stiffens it a bit
    if E >= 5e5:
        assert res.converged
    elif E >= 5e3:
        assert res.converged or res.unstable


@pytest.mark.parametrize("E", [1e9, 1e11, 1e12])
@pytest.mark.parametrize("L", [1e-3, 0.05, 100.0])
def test_stiff_to_rigid_columns_converge_to_bar_theory(E, L):
    """Stiff to rigid materials at any size (issue 12 item 8): a nu = 0 column of height L
    [m] under its own weight converges with the nonlinear model and settles by
    rho g L^2 / (2 E), down to 5e-15 m (1 mm at 1e12 Pa, a strain of 1e-11).  Before the
    energy and forces were computed from the displacement, the residual of such a solve
    stalled at 1e-5 to 1e-4 of gravity (the rounding of the positions) and the potential's
    changes were below its rounding."""
    mesh = column(L, n=10)
    res = solve_static(mesh, Material(E=E, nu=0.0), base(mesh))
    assert res.converged and res.iterations <= 3, res.message
    top = mesh.vertices[:, 2] > mesh.vertices[:, 2].max() - 1e-9 * L
    settle = -(res.x - mesh.vertices)[top, 2].mean()
    assert settle == pytest.approx(1000 * 9.8 * L ** 2 / (2 * E), rel=2e-3)


@pytest.mark.parametrize("E, max_iter, soft", [(1e2, 5, True), (1e3, 3, True), (1e9, 1, False),
                                                (5e5, 2, False)])
def test_the_too_soft_hint_only_where_the_material_is_soft(E, max_iter, soft):
    """A solve that stops short names the largest strain of its last iterate and says the
    material may be too soft only where that strain is large (a crushed 1 m column at E 1e2
    or 1e3 Pa), not where it is small (stiff materials stopped by the iteration cap)."""
    mesh = column()
    settings = SolverSettings(max_iter=max_iter, chord_start=0.0)
    res = solve_static(mesh, Material(E=E, nu=0.3), base(mesh), settings)
    assert not res.converged and "largest strain" in res.message
    assert ("too soft" in res.message) == soft
    assert (res.max_strain > SolverSettings().soft_strain) == soft


def test_solver_settings_are_range_checked():
    """Out-of-range solver settings are refused when built, and as one-line ConfigErrors
    naming the source from a mapping (YAML, --set)."""
    from physcomp.settings import from_mapping

    for bad in ({"tol": -1.0}, {"tol": 0.0}, {"tol": float("nan")}, {"max_iter": -1},
                {"armijo": 1.5}, {"backtrack": 0.0}, {"min_step": 0.0}, {"watchdog": -2},
                {"linear_strain_limit": 0.0}, {"max_step_ratio": -0.1}, {"psd_shift": 0.0},
                {"soft_strain": 0.0}, {"rotation_smoothing": -1}, {"blas_threads": 0},
                {"tiny_slope": -1e-3}, {"max_extend": -1}):
        with pytest.raises(ValueError):
            SolverSettings(**bad)
        with pytest.raises(ConfigError) as info:
            from_mapping(SolverSettings, bad, "run.yaml: solver")
        message = str(info.value)
        assert message.startswith("run.yaml: solver") and next(iter(bad)) in message
        assert "\n" not in message
    assert SolverSettings(max_iter=0, blas_threads=None).max_iter == 0


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.49, 0.499])
def test_poisson_ratio_range(nu):
    """Converges up to nu = 0.499; near incompressibility the volume is kept."""
    mesh = column()
    res = solve_static(mesh, Material(E=1e6, nu=nu), base(mesh))   # below its buckling E
    assert res.converged, res.message
    from physcomp.fem.elements import deformation_gradient, rest_data, rest_matrices
    from physcomp.fem.neohookean import det3

    J = det3(deformation_gradient(res.x[mesh.tets], rest_data(rest_matrices(mesh.vertices, mesh.tets)).G))
    if nu >= 0.49:
        assert np.abs(J - 1).max() < 0.02


def test_tiny_and_huge_scales_agree_in_normalized_units():
    """u / L depends only on rho g L / E: a 1 mm and a 100 m column give the same shape."""
    small, large = column(1e-3), column(1e2)
    rs = solve_static(small, Material(E=5e5 * 1e-3), base(small))
    rl = solve_static(large, Material(E=5e5 * 1e2), base(large))
    assert rs.converged and rl.converged
    np.testing.assert_allclose((rs.x - small.vertices) / 1e-3, (rl.x - large.vertices) / 1e2,
                               atol=1e-7)


def test_sliver_tets():
    mesh = box_mesh(2, 2, 2)
    V = mesh.vertices.copy()
    centre = np.flatnonzero(np.all(np.isclose(V, 0.5), axis=1))[0]
    V[centre] = [0.5, 0.5, 0.9995]  # the centre nearly on the z = 1 grid plane: slivers
    mesh = TetMesh.oriented(V, mesh.tets)
    assert mesh.volumes().min() > 0
    assert min_dihedral_deg(mesh.vertices, mesh.tets) < 1.0
    res = solve_static(mesh, Material(E=1e5), base(mesh))
    assert res.converged, res.message


def test_initially_inverted_element_recovers():
    """A start with an inverted element (det F < 0) converges to the same equilibrium."""
    mesh = column(n=4)
    fixed = base(mesh)
    ref = solve_static(mesh, Material(E=2e5), fixed)
    x0 = mesh.vertices.copy()
    free_top = np.flatnonzero(mesh.vertices[:, 2] > 1 - 1e-9)[0]
    x0[free_top, 2] -= 0.6  # pushes the top vertex through its tets
    from physcomp.fem.elements import deformation_gradient, rest_data, rest_matrices
    from physcomp.fem.neohookean import det3

    G = rest_data(rest_matrices(mesh.vertices, mesh.tets)).G
    assert det3(deformation_gradient(x0[mesh.tets], G)).min() < 0
    res = solve_static(mesh, Material(E=2e5), fixed, x0=x0)
    assert res.converged, res.message
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)


def test_single_tet():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 1.0]])
    mesh = TetMesh.oriented(V, np.array([[0, 1, 2, 3]]))
    res = solve_static(mesh, Material(E=1e5), mesh.vertices[:, 2] < 1e-9)
    assert res.converged
    assert res.x[3, 2] < 1.0  # the apex sinks


def test_float32_coordinates():
    mesh = column()
    m32 = TetMesh(mesh.vertices.astype(np.float32), mesh.tets.astype(np.int32))
    assert m32.vertices.dtype == np.float64 and m32.tets.dtype == np.int64
    a = solve_static(m32, Material(E=1e5), base(m32))
    b = solve_static(TetMesh(m32.vertices.astype(np.float64), mesh.tets), Material(E=1e5), base(m32))
    assert a.converged
    np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize("refine", [True, False])
def test_rest_far_from_target_keeps_elements_valid(refine):
    """Huge gradient steps on a very soft beam (a rest shape far from the target): the
    eigenvalue floor keeps det Fp > 0, steps whose equilibrium fails are halved, and the
    result is a valid rest shape or a clear failure, never an inverted one."""
    from physcomp.errors import NotConvergedError

    mesh = box_mesh(6, 1, 1, size=(0.6, 0.1, 0.1))
    settings = OptimizeSettings(task="match", method="fp", optimizer="gd", gd_step=5.0, max_iter=6,
                                refine=refine)
    try:
        res = optimize_rest_shape(mesh, Material(E=3e4), holding(mesh.vertices[:, 0] < 1e-9),
                                  settings)
    except NotConvergedError as exc:
        # A clear failure is an allowed outcome: which one is reached depends on the last digits
        # of steps this large (an inversion refused, or, every solve now ending on a stable
        # equilibrium, "no rest shape was found ..." as on an AMD EPYC with numpy 2.4.6 /
        # scipy 1.17.1).
        message = str(exc)
        assert message and "\n" not in message
        assert "invert" in message or "no rest shape was found" in message
        return
    assert np.linalg.eigvalsh(fp.to_matrix(res.p)).min() >= settings.eig_floor * (1 - 1e-9)
    assert all(np.isfinite(h["loss"]) for h in res.history)
    assert np.all(np.isfinite(res.X_rest))
    assert TetMesh(res.X_rest, mesh.tets).volumes().min() > 0
    # This beam sags half its length: its outcome is judged, honestly, by a cold re-simulation.
    assert res.summary["verified_cold"] and np.isfinite(res.summary["final_rms_m"])


def test_free_floating_scene_is_refused():
    mesh = column()
    with pytest.raises(ConfigError, match="free-floating"):
        build_constraints(mesh, Scene(kind="glued", fix_below=None, contact=False), 5e5)


def test_fixed_vertices_are_indices_and_the_file_is_read_outside_the_library(tmp_path):
    """Scene.fixed_vertices holds indices (the library opens no file); the CLI's --fixed file
    is read by pipelines.scenes; bad files and out-of-range indices are one-line errors."""
    from typer.testing import CliRunner

    from physcomp.fem.scene import fixed_mask
    from physcomp.mesh.io import write_vtu
    from physcomp_cli.app import app
    from pipelines.scenes import read_vertex_list, scene_with_overrides

    mesh = column()
    mask = fixed_mask(mesh, Scene(fixed_vertices=(0, 3)))
    np.testing.assert_array_equal(np.flatnonzero(mask), [0, 3])
    with pytest.raises(ConfigError, match=f"mesh.vtu: fixed vertex index {mesh.n_vertices} is out of range"):
        build_constraints(mesh, Scene(fixed_vertices=(0, mesh.n_vertices)), 5e5, "mesh.vtu")
    (tmp_path / "fixed.txt").write_text("0\n3\n")
    assert read_vertex_list(tmp_path / "fixed.txt") == (0, 3)
    scene = scene_with_overrides(Scene(), {"fixed_vertices": str(tmp_path / "fixed.txt")}, "entry")
    assert scene.fixed_vertices == (0, 3) and scene.fix_below == Scene().fix_below
    write_vtu(tmp_path / "mesh.vtu", mesh)
    runner = CliRunner()
    for text, problem in (("0\n1.5\n", "integers >= 0"), ("0\nx\n", "one integer index per line"),
                          (f"0\n{mesh.n_vertices}\n", "out of range")):
        (tmp_path / "bad.txt").write_text(text)
        r = runner.invoke(app, ["simulate", str(tmp_path / "mesh.vtu"), "-o", str(tmp_path / "s.vtu"),
                                "--fixed", str(tmp_path / "bad.txt")])
        lines = [line for line in r.output.splitlines() if line.strip()]
        assert r.exit_code == 1 and len(lines) == 1 and problem in lines[0], r.output
    r = runner.invoke(app, ["simulate", str(tmp_path / "mesh.vtu"), "-o", str(tmp_path / "s.vtu"),
                            "--fixed", str(tmp_path / "fixed.txt")])
    assert r.exit_code == 0, r.output


def test_ground_contact_scene_stands_without_attachment():
    """No fixed vertex, penalty ground contact: the column settles onto the ground like the
    attached one (within the penalty's sink), with the ground force equal to its weight."""
    mesh = column()
    material = Material(E=1e7, nu=0.0)
    fixed, ground = build_constraints(mesh, Scene(kind="glued", fix_below=None, contact=True), material.E)
    assert not fixed.any() and ground is not None and len(ground.stick) == 4
    pb = StaticProblem.create(mesh, material, fixed, ground=ground)
    res = NewtonSolver.for_problem(pb).solve(pb)
    assert res.converged, res.message
    push = -ground.gradient(res.x)[:, 2].sum()
    weight = -pb.f_ext[:, 2].sum()
    assert push == pytest.approx(weight, rel=1e-6)
    attached = solve_static(mesh, material, base(mesh))
    top = mesh.vertices[:, 2] > 1 - 1e-9
    sink = -(res.x[ground.stick, 2] - mesh.vertices[ground.stick, 2]).mean()
    assert sink < 1e-3
    np.testing.assert_allclose(res.x[top, 2] + sink, attached.x[top, 2], atol=2e-5)


@pytest.mark.parametrize("E", [1e9, 1e6])
def test_automatic_linear_model(E):
    """'auto' keeps the one-factorization linear solution only in the small-strain range; its
    error against the nonlinear solve is then of the order of the strain limit."""
    mesh = column()
    settings = SolverSettings(model="auto", linear_strain_limit=1e-3)
    res = solve_static(mesh, Material(E=E, nu=0.3), base(mesh), settings)
    nonlinear = solve_static(mesh, Material(E=E, nu=0.3), base(mesh))
    assert res.converged and nonlinear.converged
    if E >= 1e9:
        assert res.model == "linear" and res.max_strain < 1e-3
        disp = np.abs(nonlinear.x - mesh.vertices).max()
        assert np.abs(res.x - nonlinear.x).max() < 1e-3 * disp
    else:
        assert res.model == "nonlinear"
        np.testing.assert_allclose(res.x, nonlinear.x, atol=1e-9)


@pytest.mark.parametrize("contact", [False, True])
def test_a_piece_nothing_holds_is_said_at_once(contact):
    """A tet mesh in two pieces, the second floating 0.5 above the first's attached base (a
    mesher that broke a thin part off): no equilibrium exists, and the solve says so without
    iterating (before: 200 projected Newton steps at a residual near 1)."""
    a = column()
    b = TetMesh(a.vertices + [0.5, 0.0, 0.5], a.tets)
    mesh = TetMesh(np.concatenate([a.vertices, b.vertices]),
                   np.concatenate([a.tets, b.tets + a.n_vertices]))
    fixed, ground = build_constraints(mesh, Scene(kind="glued", contact=contact), 1e6)
    res = solve_static(mesh, Material(E=1e6), fixed, ground=ground)
    assert not res.converged and res.iterations == 0
    assert "1 of the mesh's 2 pieces" in res.message and "no static equilibrium" in res.message
    fixed, ground = build_constraints(a, Scene(kind="glued", contact=contact), 1e6)
    assert solve_static(a, Material(E=1e6), fixed, ground=ground).converged  # one piece alone
