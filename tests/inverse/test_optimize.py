"""Rest-shape optimization: implicit gradients against finite differences, and outcomes."""

from __future__ import annotations

import dataclasses
import json

import time

import numpy as np
import pytest
from typer.testing import CliRunner

from physcomp.errors import NotPositiveDefinite
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.mesh.io import read_tetmesh, write_vtu
from physcomp.inverse import OptimizeSettings, optimize_rest_shape
from physcomp.inverse import parameters as fp
from physcomp.inverse.adjoint import (adjoint_solve, rest_matrix_sensitivity, rest_position_gradient,
                                      rest_position_jacobian)
from physcomp.inverse.objective import FpEquilibria, FpObjective
from physcomp.inverse.losses import StandTarget, match_loss
from physcomp.inverse.scene_rule import holding
from physcomp.fem.energy import residual
from physcomp.fem.newton import NewtonSolver, solve_static
from physcomp.fem.problem import StaticProblem
from physcomp.fem.static import SolverSettings
from physcomp_cli.app import app

from conftest import box_mesh

RNG = np.random.default_rng(3)
TIGHT = SolverSettings(tol=1e-13)


def soft_beam():
    mesh = box_mesh(4, 1, 1, size=(0.4, 0.1, 0.1))
    return mesh, mesh.vertices[:, 0] < 1e-9, Material(E=2e4, nu=0.4)


@pytest.mark.parametrize("task", ["match", "stand", "both"])
def test_fp_gradient_matches_central_differences(task):
    mesh, fixed, material = soft_beam()
    settings = OptimizeSettings(task=task, w_reg=1e-3, w_stand=10.0)
    problem = StaticProblem.create(mesh, material, fixed)
    target = mesh.vertices + 0.01 * RNG.standard_normal(mesh.vertices.shape)
    # A support polygon the centre of mass lies outside of: the standing penalty is active.
    polygon = np.array([[0.3, 0.0], [0.4, 0.0], [0.4, 0.1], [0.3, 0.1]])
    stand = StandTarget(polygon, safe_margin=0.02) if task != "match" else None
    obj = FpObjective(FpEquilibria(NewtonSolver.for_problem(problem, TIGHT), problem, 40), target,
                      settings, fp.element_laplacian(mesh.tets), stand)
    p = fp.identity_params(mesh.n_tets) + 0.05 * RNG.standard_normal((mesh.n_tets, 6))
    J, g = obj(p)
    d = RNG.standard_normal(p.shape)
    h = 1e-6
    Jp, _ = obj(p + h * d)
    Jm, _ = obj(p - h * d)
    fd = (Jp - Jm) / (2 * h)
    assert abs(float(np.sum(g * d)) - fd) < 1e-4 * abs(fd)


def test_rest_position_gradient_and_jacobian_by_finite_differences():
    mesh, fixed, material = soft_beam()
    base = StaticProblem.create(mesh, material, fixed)
    solver = NewtonSolver.for_problem(base, TIGHT)
    X = mesh.vertices + 0.005 * RNG.standard_normal(mesh.vertices.shape) * ~fixed[:, None]
    target = mesh.vertices

    def loss(Xr):
        res = solver.solve(base.with_rest_positions(Xr), mesh.vertices)
        assert res.converged
        val, dx, _ = match_loss(res.x, target)
        return val, dx, res.x

    val, dx, x = loss(X)
    problem = base.with_rest_positions(X)
    adjoint = adjoint_solve(solver, problem, x, dx)
    g = rest_position_gradient(rest_matrix_sensitivity(problem, x, adjoint), mesh.tets, mesh.n_vertices)
    d = RNG.standard_normal(X.shape) * ~fixed[:, None]
    h = 1e-6
    fd = (loss(X + h * d)[0] - loss(X - h * d)[0]) / (2 * h)
    assert abs(float(np.sum(g * d)) - fd) < 1e-4 * abs(fd)
    # The Jacobian blocks of the net force with respect to rest positions, at fixed x.
    N = problem.assemble(rest_position_jacobian(problem, x))
    dfree = problem.gather(d)

    def net_force(Xr):
        return residual(base.with_rest_positions(Xr), x)

    fd_force = (net_force(X + h * d) - net_force(X - h * d)) / (2 * h)
    np.testing.assert_allclose(N @ dfree, fd_force, rtol=1e-5, atol=1e-6 * np.abs(fd_force).max())


def test_eigenvalue_floor_keeps_fp_positive_definite():
    p = fp.identity_params(50) + 2.0 * RNG.standard_normal((50, 6))
    q, changed = fp.eigenvalue_floor(p, 1e-5)
    assert changed > 0
    assert np.linalg.eigvalsh(fp.to_matrix(q)).min() >= 1e-5 * (1 - 1e-9)
    np.testing.assert_allclose(fp.to_params(fp.to_matrix(q)), q)


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam", "gd"])
def test_optimizers_lower_the_matching_loss(optimizer):
    mesh, fixed, material = soft_beam()
    settings = OptimizeSettings(task="match", method="fp", optimizer=optimizer, max_iter=15,
                                refine=False, adam_lr=2e-3, gd_step=0.02)
    res = optimize_rest_shape(mesh, material, holding(fixed), settings)
    losses = [h["loss"] for h in res.history]
    assert losses[-1] < 0.8 * losses[0]
    assert np.linalg.eigvalsh(fp.to_matrix(res.p)).min() >= settings.eig_floor * (1 - 1e-9)


def test_soft_cantilever_optimized_to_match_ends_straight():
    """A horizontal beam that sags 10 cm under its own weight, optimized to match its straight
    self: its rest shape, simulated stress-free from scratch, ends straight."""
    mesh = box_mesh(10, 2, 2, size=(0.5, 0.05, 0.05))
    fixed = mesh.vertices[:, 0] < 1e-9
    material = Material(E=5e5)
    res = optimize_rest_shape(mesh, material, holding(fixed),
                              OptimizeSettings(task="match", solve_baseline=True))
    assert res.summary["initial_rms_m"] > 0.05
    assert res.summary["optimize_status"] == "converged" and res.summary["fp_iterations"] == 0
    assert res.summary["verified_cold"]
    assert res.summary["final_max_m"] < 1e-6
    assert res.summary["min_rest_volume_ratio"] > 0.5
    # The rest shape is pre-bent upwards, against gravity.
    tip = mesh.vertices[:, 0] > 0.5 - 1e-9
    assert res.X_rest[tip, 2].mean() > mesh.vertices[tip, 2].mean() + 0.05


def test_a_refinement_stopped_by_the_time_budget_never_reports_its_start_as_its_result():
    """The sagging cantilever with one inverse step and no time left: Gauss-Newton's first
    static solve stops at its start (the target itself), so without a cold verification the
    result would be 0 m from the target and called converged.  Such a shape is solved cold instead, and
    its row says how far it really is (scorpion remeshed at x0.9: "converged", 0 m RMS)."""
    mesh = box_mesh(10, 2, 2, size=(0.5, 0.05, 0.05))
    fixed = mesh.vertices[:, 0] < 1e-9
    settings = OptimizeSettings(task="match", max_seconds=1e-9, verify_cold=False, max_iter=0,
                                refine_max_iter=1)
    res = optimize_rest_shape(mesh, Material(E=5e5), holding(fixed), settings)
    assert res.summary["final_rms_m"] > 0.01 and res.summary["verified_cold"]
    assert res.summary["optimize_status"] == "budget"


def test_inverse_statics_and_gauss_newton_find_the_same_rest_shape():
    """Both refinements of the sagging cantilever reach a rest shape whose stress-free
    equilibrium is the straight target; inverse statics with one forward solve in all."""
    from physcomp.inverse.rest_shape import inverse_rest_positions, refine_rest_positions

    mesh = box_mesh(10, 2, 2, size=(0.5, 0.05, 0.05))
    fixed = mesh.vertices[:, 0] < 1e-9
    T = mesh.vertices
    problem = StaticProblem.create(mesh, Material(E=5e5), fixed)
    inv = inverse_rest_positions(NewtonSolver.for_problem(problem), problem, T, T,
                                 OptimizeSettings(refine_rms_tol=1e-10))
    assert inv.converged and inv.iterations <= 8
    assert np.sqrt(((inv.x - T) ** 2).sum(axis=1)).max() < 1e-9
    gaps = [h["gap_m"] for h in inv.history]
    assert all(b < a for a, b in zip(gaps, gaps[1:])) and gaps[0] > 1e-2
    gn = refine_rest_positions(NewtonSolver.for_problem(problem), problem, T, T, None,
                               OptimizeSettings(refine_rms_tol=1e-10, refine_max_iter=20))
    assert gn.converged
    assert np.abs(inv.X - gn.X).max() < 1e-8
    # Its rest shape, solved forward from scratch, lands on the target.
    cold = solve_static(mesh.with_vertices(inv.X), Material(E=5e5), fixed)
    assert cold.converged and np.abs(cold.x - T).max() < 1e-6


def test_optimize_falls_back_to_gauss_newton_when_inverse_statics_fails(monkeypatch):
    """An inverse-statics run that does not converge hands over to Gauss-Newton, whose rows
    follow in the history."""
    from physcomp.inverse import realize

    mesh = box_mesh(6, 1, 1, size=(0.3, 0.05, 0.05))
    fixed = mesh.vertices[:, 0] < 1e-9
    real = realize.inverse_rest_positions
    monkeypatch.setattr(realize, "inverse_rest_positions",
                        lambda *a: real(*a[:-1], dataclasses.replace(a[-1], refine_max_iter=1)))
    res = optimize_rest_shape(mesh, Material(E=5e5), holding(fixed),
                              OptimizeSettings(task="match", max_iter=0, refine_rms_tol=1e-10))
    methods = [h["method"] for h in res.refine_history]
    assert methods[0] == "inverse" and methods[-1] == "gauss-newton"
    assert res.summary["final_max_m"] < 1e-6
    assert res.summary["method"] == "gauss-newton" and res.summary["optimize_status"] == "converged"


def test_an_fp_with_an_unstable_equilibrium_is_rejected(monkeypatch):
    """A trial Fp whose equilibrium is not stable (the adjoint's stiffness does not factor)
    counts as a failed evaluation (J = inf), so the optimizer shortens its step."""
    from physcomp.inverse import objective as module

    mesh, fixed, material = soft_beam()
    problem = StaticProblem.create(mesh, material, fixed)
    equilibria = FpEquilibria(NewtonSolver.for_problem(problem), problem, 40)
    objective = FpObjective(equilibria, mesh.vertices, OptimizeSettings(task="match"),
                            fp.element_laplacian(mesh.tets), None)

    def unstable(*args, **kwargs):
        raise NotPositiveDefinite("stiffness matrix is not positive definite")

    monkeypatch.setattr(module, "adjoint_solve", unstable)
    J, g = objective(fp.identity_params(mesh.n_tets))
    assert J == np.inf and not np.any(g) and equilibria.failed == 1

    def broken(*args, **kwargs):
        raise RuntimeError("an unrelated failure")

    # Anything else is not a rejected trial: it propagates.
    monkeypatch.setattr(module, "adjoint_solve", broken)
    with pytest.raises(RuntimeError, match="unrelated"):
        objective(fp.identity_params(mesh.n_tets) * 1.01)


def test_both_task_keeps_standing_over_an_exact_match(monkeypatch):
    """Method fp, task both: when the refined (exactly matching) static shape would not stand
    but the Fp stage's does, the Fp stage's rest shape is kept, and the summary says why."""
    from physcomp.inverse import paper
    from physcomp.inverse.standing import StandingVerdicts

    mesh, fixed, material = soft_beam()
    target = mesh.vertices
    # Stand-in verdicts: the target itself "does not stand", any sagged shape does.
    monkeypatch.setattr(paper, "rest_verdicts", lambda stage, X, x: StandingVerdicts(
        -1.0 if np.abs(x - target).max() < 1e-6 else 1.0, True, 0.0))
    res = optimize_rest_shape(mesh, material, holding(fixed),
                              OptimizeSettings(task="both", method="fp", max_iter=2))
    assert res.summary["refine"].startswith("refinement dropped")
    assert res.summary["method"] == "fp" and res.summary["final_rms_m"] > 1e-4


def test_a_refinement_that_does_not_get_closer_is_dropped(monkeypatch):
    """Method fp: where the target is out of reach, a refinement ending farther from it than
    the Fp stage's stress-free shape is not used."""
    from physcomp.inverse import realize
    from physcomp.inverse.rest_shape import RefineResult

    mesh, fixed, material = soft_beam()

    def worse(solver, problem, target, X, x, settings):
        return RefineResult(X + 0.01, target + 1.0, False, 1, [{"iteration": 0, "rms_m": 1.0}],
                            "no refinement step lowered the error")

    monkeypatch.setattr(realize, "refine_rest_positions", worse)
    settings = OptimizeSettings(task="match", method="fp", max_iter=2, refine_method="gauss-newton",
                                verify_cold=False)
    res = optimize_rest_shape(mesh, material, holding(fixed), settings)
    assert "did not get closer" in res.summary["refine"]
    assert res.summary["method"] == "fp"
    assert res.summary["final_rms_m"] < 1.0


def leaning_column():
    mesh = box_mesh(2, 2, 8, size=(0.2, 0.2, 1.0))
    V = mesh.vertices - np.array([0.1, 0.1, 0.0])
    V[:, 0] += 0.4 * V[:, 2] ** 2
    return mesh.with_vertices(V)


def test_fp_method_makes_a_leaning_column_standable():
    """Method fp (the paper's), task stand: the standing penalty moves the centre of mass
    inside the support polygon."""
    from physcomp.metrics.stand import stand_margin, support_polygon

    mesh = leaning_column()
    fixed = mesh.vertices[:, 2] < 1e-9
    res = optimize_rest_shape(mesh, Material(E=1e8), holding(fixed),
                              OptimizeSettings(task="stand", method="fp", max_iter=50))
    margins = [h["stand_margin_m"] for h in res.history]
    assert margins[0] < 0 < margins[-1]
    masses = StaticProblem.create(mesh.with_vertices(res.X_rest), Material(E=1e8), fixed).masses
    com = masses @ res.x_static / masses.sum()
    assert stand_margin(com[:2], support_polygon(res.x_static, 1e-3)) > 0
    assert res.summary["optimize_status"] == "converged"


def test_the_standing_penalty_keeps_one_optimizer(monkeypatch):
    """Method fp, task both: the standing term is a penalty that vanishes once the shape
    stands safely, so the objective never changes and the optimizer is built once (no
    restart per switch: the term used to be switched on and off, and chattered)."""
    from physcomp.inverse import fp_stage

    built = []
    real = fp_stage.make_optimizer
    monkeypatch.setattr(fp_stage, "make_optimizer",
                        lambda settings, objective, project, p: built.append(objective)
                        or real(settings, objective, project, p))
    mesh = leaning_column()
    res = optimize_rest_shape(mesh, Material(E=1e8), holding(mesh.vertices[:, 2] < 1e-9),
                              OptimizeSettings(task="both", method="fp", max_iter=6, refine=False))
    margins = [h["stand_margin_m"] for h in res.history]
    assert margins[-1] > margins[0]
    assert len(built) == 1 + res.summary["fp_restarts"]


def test_optimize_command_outputs_and_resimulation(tmp_path):
    """`physcomp optimize` writes its files; `physcomp simulate rest.vtu` reproduces static.vtu;
    no rest tet is inverted."""
    mesh = box_mesh(6, 1, 1, size=(0.3, 0.05, 0.05))
    src = tmp_path / "beam.vtu"
    write_vtu(src, mesh)
    fixed = tmp_path / "fixed.txt"
    np.savetxt(fixed, np.flatnonzero(mesh.vertices[:, 0] < 1e-9), fmt="%d")
    out = tmp_path / "opt"
    runner = CliRunner()
    r = runner.invoke(app, ["optimize", str(src), "-o", str(out), "--task", "match", "--E", "3e5",
                            "--fixed", str(fixed), "--max-iter", "10",
                            "--set", "optimize.solve_baseline=true"])
    assert r.exit_code == 0, r.output
    for name in ("rest.vtu", "static.vtu", "rest.stl", "history.csv", "summary.json"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_rms_m"] < 1e-6 < summary["initial_rms_m"]
    rest = read_tetmesh(out / "rest.vtu")
    assert rest.volumes().min() > 0
    r = runner.invoke(app, ["simulate", str(out / "rest.vtu"), "-o", str(tmp_path / "again.vtu"),
                            "--E", "3e5", "--fixed", str(fixed)])
    assert r.exit_code == 0, r.output
    again = read_tetmesh(tmp_path / "again.vtu").vertices
    static = read_tetmesh(out / "static.vtu").vertices
    assert np.abs(again - static).max() < 1e-7
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["phase", "method", "iteration", "loss"] and "grad_norm" in header and "wall_s" in header


def test_optimize_status_budget_stalled_dropped(monkeypatch):
    """A search that runs out of iterations says 'budget'; one whose steps stop lowering the
    error says 'stalled'; one that ends farther from the target than the baseline is dropped
    for the baseline ('dropped')."""
    from physcomp.inverse import realize
    from physcomp.inverse.rest_shape import RefineResult

    mesh = box_mesh(10, 2, 2, size=(0.5, 0.05, 0.05))
    scene = holding(mesh.vertices[:, 0] < 1e-9)
    material = Material(E=5e5)
    tight = OptimizeSettings(task="match", max_iter=0, refine_max_iter=1, solve_baseline=True)
    s = optimize_rest_shape(mesh, material, scene, tight).summary
    assert s["optimize_status"] == "budget" and s["final_rms_m"] < s["initial_rms_m"]
    assert "iteration budget" in s["optimize_reason"]

    real = realize.refine_rest_positions

    def stuck(*args):
        r = real(*args)
        return dataclasses.replace(r, message="no refinement step lowered the error")

    monkeypatch.setattr(realize, "refine_rest_positions", stuck)
    s = optimize_rest_shape(mesh, material, scene, tight).summary
    assert s["optimize_status"] == "stalled"

    def astray(solver, problem, target, X, x, settings):
        return RefineResult(X, target + 1.0, False, 1, [{"iteration": 0, "rms_m": 1.0}],
                            "no refinement step lowered the error")

    from physcomp.inverse import driver
    from physcomp.inverse.standing import StandingVerdicts

    monkeypatch.setattr(realize, "refine_rest_positions", astray)
    monkeypatch.setattr(realize, "verify_rest", lambda stage, X, warm: (warm, None))
    monkeypatch.setattr(driver, "rest_verdicts", lambda stage, X, x: StandingVerdicts(-1.0, False, 90.0))
    res = optimize_rest_shape(mesh, material, scene, tight)
    assert res.summary["optimize_status"] == "dropped" and res.summary["method"] == "baseline"
    np.testing.assert_array_equal(res.X_rest, mesh.vertices)


def test_a_stalled_line_search_restarts_with_shorter_steps():
    """An objective that fails (its static solve, say) for any step longer than 2e-7: L-BFGS
    from its first step of 3e-2 finds no decrease within its 12 halvings (down to 1.5e-5),
    and neither does the first restart (3e-3, down to 1.5e-6); the second (3e-4) does."""
    from physcomp.inverse.fp_stage import FpTask, _Stepper

    start = fp.identity_params(3)                # Fp = I: the eigenvalue floor leaves it
    target = start + 0.5

    def objective(p):
        d = p - target
        if np.abs(p - start).max() > 2e-7:
            return np.inf, np.zeros_like(p)
        return float(np.sum(d * d)), 2 * d

    settings = OptimizeSettings(lbfgs_restarts=2)
    task = FpTask(None, None, None, None, settings, np.inf, 1e-3)
    stepper = _Stepper(task, objective, start)
    step = stepper.next(start)
    assert step is not None and stepper.restarts == 2
    assert np.abs(step.p - start).max() <= 2e-7 and step.J < objective(start)[0]
    none = _Stepper(task.__class__(None, None, None, None, OptimizeSettings(lbfgs_restarts=0),
                                   np.inf, 1e-3), objective, start)
    assert none.next(start) is None and none.restarts == 0


def test_the_fp_stage_takes_over_where_the_refinement_falls_short():
    """Method inverse: where inverse statics and Gauss-Newton run out of steps, the Fp stage
    runs towards the goal (then the same refinement from its rest shape), within max_iter.
    (E 5e6: the cantilever's RMS sag, 2 % of its length, within fp_max_sag.)"""
    mesh = box_mesh(10, 2, 2, size=(0.5, 0.05, 0.05))
    scene = holding(mesh.vertices[:, 0] < 1e-9)
    settings = OptimizeSettings(task="match", max_iter=3, refine_max_iter=1, solve_baseline=True)
    res = optimize_rest_shape(mesh, Material(E=5e6), scene, settings)
    s = res.summary
    assert 1 <= s["fp_iterations"] <= 3 and len(res.history) == s["fp_iterations"] + 1
    assert s["optimize_status"] in ("budget", "converged")
    assert s["final_rms_m"] < s["initial_rms_m"]
    assert s["fp_equilibrium_rms_m"] is not None and s["timings_s"]["fp"] > 0


def test_optimize_file_takes_the_material_rules_choice(tmp_path):
    """The rule's material and baseline solve are used, and its reason recorded."""
    from physcomp.fem.scene import Scene
    from physcomp.inverse.material_rule import choose_material
    from pipelines.optimize import optimize_file

    mesh = box_mesh(2, 2, 3, size=(0.02, 0.02, 0.03))
    write_vtu(tmp_path / "box.vtu", mesh)
    scene = Scene(kind="glued", contact=True)
    choice = choose_material(mesh, scene)
    s = optimize_file(tmp_path / "box.vtu", tmp_path / "opt", scene=scene,
                      settings=OptimizeSettings(task="both"), material=choice)
    assert s["E"] == choice.material.E == 5e4 and s["E_held"] and "softest" in s["E_reason"]
    assert s["optimize_status"] == "converged" and s["lever"] == "none"
    assert "baseline" not in s["timings_s"]          # the rule's solve was reused
    saved = json.loads((tmp_path / "opt" / "summary.json").read_text())
    assert saved["optimize_status"] == "converged"


def test_a_refinement_that_failed_at_its_start_is_never_the_closer():
    """A failed start reports the goal itself as its x (RMS 0): it must not replace a
    refinement that got somewhere (octopus: the Fp fallback's failure replaced it)."""
    from physcomp.inverse.realize import _closer
    from physcomp.inverse.rest_shape import RefineResult

    goal = np.zeros((4, 3))
    failed = RefineResult(goal.copy(), goal.copy(), False, 0, [], "the target has no finite forces",
                          solved=False)
    partial = RefineResult(goal.copy(), goal + 1e-3, False, 2, [{}, {}, {}], "budget")
    assert not _closer(failed, partial, goal)
    assert _closer(partial, failed, goal)


def test_a_design_on_fewer_floor_vertices_says_why_it_is_none():
    """Realized on the floor vertices that push, a rest shape whose let-go sole vertices lie
    below the floor is no design (on a table it would rest on them): the message says how
    deep and how many (the carved bent column at 5e5: 0.1 mm, 3 of 6); otherwise it says how
    far its static shape lands."""
    from physcomp.inverse.realize import Realized, _fewer

    goal = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 1]]) * 0.01
    before = np.array([True, True, True, True, False])
    floor = np.array([True, True, False, False, False])
    X = goal.copy()
    X[2, 2], X[3, 2] = -1e-4, 2e-5                   # one let-go vertex sunk, one above
    r = Realized(goal, X, goal + 1e-4, False, "inverse statics", "")
    assert _fewer(r, goal, floor, before) == ("realized on the 2 that push, its rest shape "
                                              "dips 0.0001 m below the floor at 1 of the 2 let go")
    r = dataclasses.replace(r, X=np.where(X < 0, 0.0, X))
    assert _fewer(r, goal, floor, before).endswith("its static shape lands 0.000173 m RMS from "
                                                   "the goal")


def _box_stage(settings: OptimizeSettings = OptimizeSettings(), t0: float = 0.0):
    """The optimize stage of a 2 x 2 x 4 box, 2 x 2 x 4 cm, resting, E 5e5, its target its
    own vertices, its clock started at ``t0`` (0: long out of time)."""
    from physcomp.inverse import realize as rz

    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    return rz.Stage(mesh, Material(E=5e5), Scene(), settings, SolverSettings(), None,
                    mesh.vertices, t0)


@pytest.mark.parametrize("gaps, kept", [((4.4e-5, 5.0e-4), 4), ((5.0e-4, 4.4e-5), 3),
                                        ((4.4e-5, 1e-8), 3)])
def test_the_design_kept_is_the_one_that_lands_closest_resting(monkeypatch, gaps, kept):
    """Of the active-set rounds' designs (held on all four floor vertices, one pulls; held
    on the three that push, none pulls) the one whose resting equilibrium lands closest to
    the goal is returned, also where the later one pushes everywhere (the carved bent
    column at 5e5: 4.4e-5 m held on 17, 5.0e-4 m held on the 11 that push); the last one,
    where it lands on the goal, without solving the others."""
    from physcomp.inverse import realize as rz

    stage = _box_stage(OptimizeSettings(landing_rounds=0))
    goal = stage.target
    designs = {}

    def held(stage, goal, progress, start, floor, fp):
        designs[int(floor.sum())] = r = rz.Realized(goal, goal + floor.sum() * 1e-9, goal,
                                                    True, "inverse statics", "converged")
        return r

    def reactions(stage, X, goal, floor):
        n = np.where(floor, 1.0, 0.0)
        if floor.sum() == 4:
            n[np.flatnonzero(floor)[0]] = -1.0
        return n

    floor4 = np.zeros(len(goal), dtype=bool)
    floor4[np.flatnonzero(goal[:, 2] == 0)[:4]] = True
    monkeypatch.setattr(rz, "floor_vertices", lambda shape, scene: floor4.copy())
    monkeypatch.setattr(rz, "_realize_held", held)
    monkeypatch.setattr(rz, "_floor_reactions", reactions)
    solved = []
    monkeypatch.setattr(rz, "_landing", lambda stage, X, goal: solved.append(1) or (
        gaps[0] if np.allclose(X, designs[4].X, rtol=0, atol=1e-12) else gaps[1]))
    monkeypatch.setattr(rz, "_landing_shape", lambda stage, X: X)
    r = rz.realize(stage, goal)
    assert r.X is designs[kept].X
    if gaps[1] <= OptimizeSettings().verify_rms_tol * 0.04:      # the last lands on the goal
        assert r.message == "converged" and len(solved) == 1
        return
    assert r.message.endswith(f"resting on the floor the designs land {gaps[0]:.3g} m held on 4, "
                              f"{gaps[1]:.3g} m held on 3 (RMS from the goal): the one held on "
                              f"{kept} kept")


def test_a_rest_shapes_verdicts_are_solved_once_per_stage(monkeypatch):
    """The lever search, the choice of a design and the summary ask for the same rest
    shapes' verdicts: each is solved once (the resting equilibrium and the rigid-body run)."""
    from physcomp.inverse import realize as rz
    from physcomp.inverse.standing import StandingVerdicts

    calls = []
    monkeypatch.setattr(rz, "resting_verdict", lambda rest, *a: calls.append(rest.vertices.copy())
                        or StandingVerdicts(1.0, True, 0.0, rest.vertices))
    stage = _box_stage()
    mesh = stage.mesh
    X2 = mesh.vertices * 1.01
    for X in (mesh.vertices, X2, mesh.vertices.copy(), X2):
        rz.rest_verdicts(stage, X, None)
    assert len(calls) == 2
    other = dataclasses.replace(stage, memo={})     # another stage: its own
    rz.rest_verdicts(other, mesh.vertices, None)
    assert len(calls) == 3


def test_a_goals_rest_shape_is_realized_once_per_stage(monkeypatch):
    """The target that stands geometrically but whose rest shape is not found (the shared
    human at 5e5: an unstable equilibrium) is realized by the lever search and again by the
    fallback to matching: the second time it is the first one's result."""
    from physcomp.inverse import realize as rz

    calls = []
    monkeypatch.setattr(rz, "_realize", lambda stage, goal, progress, start, fp: calls.append(1)
                        or rz.Realized(goal, goal, goal, False, "inverse statics", "stalled"))
    stage = _box_stage()
    mesh = stage.mesh
    first = rz.realize(stage, mesh.vertices)
    assert rz.realize(stage, mesh.vertices.copy()) is first and len(calls) == 1
    rz.realize(stage, mesh.vertices, start=mesh.vertices * 1.01)     # another start
    rz.realize(stage, mesh.vertices * 1.01)                          # another goal
    assert len(calls) == 3


@pytest.mark.parametrize("sag, tried", [(0.001, True), (0.02, False)])
def test_the_fp_fallback_runs_only_where_the_material_holds_the_shape(monkeypatch, sag, tried):
    """Where inverse statics does not converge, the Fp fallback is tried, unless the
    baseline's RMS sag exceeds fp_max_sag of the size (15 %: 7.5 mm of this 5 cm column):
    at a collapsing material it cost 67-224 s per shared shape for no result."""
    from physcomp.fem.static import StaticResult
    from physcomp.inverse import realize
    from physcomp.inverse.rest_shape import RefineResult

    mesh = box_mesh(2, 2, 10, size=(0.005, 0.005, 0.05))
    T = mesh.vertices

    def stalls(stage, goal, X):
        rows = [{"iteration": 0, "method": "inverse"}, {"iteration": 1, "method": "inverse"}]
        return RefineResult(X, goal + 1e-4, False, 1, rows, "stalled"), "inverse statics", 1

    calls = []
    monkeypatch.setattr(realize, "refine", stalls)
    monkeypatch.setattr(realize, "_fp_fallback", lambda *a: calls.append(1) or (None, None))
    sagged = T - np.array([0.0, 0.0, sag]) * (T[:, 2:] / 0.05)
    baseline = StaticResult(x=sagged, converged=True, iterations=1, rel_residual=0.0,
                            residual_history=np.zeros(1))
    settings = OptimizeSettings(task="match", max_iter=3, verify_cold=False)
    optimize_rest_shape(mesh, Material(E=5e5, nu=0.45, rho=1000.0), Scene(kind="glued"),
                        settings, baseline=baseline)
    assert bool(calls) == tried


@pytest.mark.parametrize("lift", [0.0, 2e-5])
def test_a_design_is_moved_against_where_it_lands(monkeypatch, lift):
    """A design that lands off its goal is moved by minus the landing's error while that
    error falls.  The landing is a fake: the rest shape put on the floor (its lowest point at
    z = 0), sagged by a fixed field, off by 1.1 times its own error (so each step divides the
    error by ten); where a floor vertex lifts off by ``lift`` (the floor would pull it),
    lowering it would make it the lowest point and lift the body by as much: the step keeps
    the floor at the goal's height."""
    from physcomp.inverse import realize as rz

    stage = _box_stage(OptimizeSettings(landing_rounds=3), time.perf_counter())
    goal = stage.target
    sag = np.zeros_like(goal)
    sag[:, 0] = 1e-4 * goal[:, 2] / 0.04
    exact = goal - sag                                  # the rest shape that lands on the goal
    corner = int(np.flatnonzero(np.all(goal == 0.0, axis=1))[0])

    def lands(stage, X):
        Xp = X - [0.0, 0.0, X[:, 2].min()]
        x = Xp + sag + 0.1 * (Xp - exact)
        x[corner, 2] = max(x[corner, 2], lift)
        return x

    monkeypatch.setattr(rz, "_landing_shape", lands)
    design = rz.Realized(goal, goal - 0.9 * sag, goal, True, "inverse statics", "converged")
    r = rz._settled(stage, goal, design)
    first, final = rz.rms(lands(stage, design.X), goal), rz.rms(r.x, goal)
    rounds = 2 if lift == 0 else 3                      # on the goal after two; the lift stays
    assert r.message == (f"converged; moved against its landing {rounds} time(s): it lands "
                         f"{first:.3g} -> {final:.3g} m RMS from the goal")
    assert np.array_equal(r.x, lands(stage, r.X))
    if lift == 0:
        assert final <= OptimizeSettings().verify_rms_tol * 0.04
    else:
        assert final < first / 2 and r.X[corner, 2] == r.X[:, 2].min() == 0.0
    unmoved = rz._settled(stage, goal, dataclasses.replace(design, X=exact))  # nothing to gain
    assert unmoved.message == "converged" and np.array_equal(unmoved.x, lands(stage, exact))


def test_a_design_whose_sole_must_turn_takes_the_whole_step(monkeypatch):
    """Where the step with the goal's floor kept at its height finds no equilibrium (a fake:
    the landing is tilted, and a flat sole has none), the whole step is taken, which turns
    the sole (the shared bunny: 3.1 degrees of tilt)."""
    from physcomp.inverse import realize as rz
    from physcomp.fem.scene import floor_vertices

    stage = _box_stage(t0=time.perf_counter())
    goal = stage.target
    floor = floor_vertices(goal, Scene())
    tilt = np.zeros_like(goal)
    tilt[:, 2] = 1e-5 * goal[:, 0] / 0.02
    design = rz.Realized(goal, goal.copy(), goal, True, "inverse statics", "converged")

    def lands(stage, X):
        if X is not design.X and np.array_equal(X[floor, 2], goal[floor, 2]):
            return None
        return X + tilt

    monkeypatch.setattr(rz, "_landing_shape", lands)
    r = rz._settled(stage, goal, design)
    assert r.message == (f"converged; moved against its landing 1 time(s): it lands "
                         f"{rz.rms(tilt, 0.0):.3g} -> 0 m RMS from the goal")
    assert np.array_equal(r.X, goal - tilt) and np.any(r.X[floor, 2] != goal[floor, 2])


def test_inverse_statics_within_the_verification_tolerance_needs_no_fallback():
    """Inverse statics that stops short of its own aim (1e-9 m) with a confirmed static shape
    within ``verify_rms_tol`` of the size counts as converged (no Gauss-Newton or Fp run for
    the last nanometres); one farther off, unconfirmed or unstable does not."""
    from physcomp.inverse import realize as rz
    from physcomp.inverse.rest_shape import RefineResult

    stage = _box_stage(t0=time.perf_counter())
    goal = stage.target
    tol = OptimizeSettings().verify_rms_tol * 0.04
    stalled = RefineResult(goal.copy(), goal + [0.5 * tol, 0.0, 0.0], False, 2,
                           [{"iteration": 0}, {"iteration": 1, "rms_m": 0.5 * tol}],
                           "no inverse step lowered the gap")
    near = rz._within_verification(stage, stalled, goal)
    assert near.converged and near.message == (f"within the verification tolerance at "
                                               f"{0.5 * tol:.3g} m RMS (no inverse step "
                                               "lowered the gap)")
    far = dataclasses.replace(stalled, x=goal + [2.0 * tol, 0.0, 0.0])
    unconfirmed = dataclasses.replace(stalled, history=[{"iteration": 0}])
    unstable = dataclasses.replace(stalled, unstable=True)
    for ref in (far, unconfirmed, unstable):
        assert rz._within_verification(stage, ref, goal) is ref
