"""Standing by design: each lever on analytic shapes, the search, the statuses, the material rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from physcomp.fem.material import Material
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse import OptimizeSettings, StandSettings, optimize_rest_shape
from physcomp.inverse.carve import CarveSettings
from physcomp.inverse.losses import StandTarget, margin_gradient, stand_loss
from physcomp.inverse.material_rule import MaterialRuleSettings, choose_material, unstable_target
from physcomp.inverse.standing import StandContext, nearest_inner_point, nearest_standing
from physcomp.mesh.tetmesh import TetMesh, box_mesh
from physcomp.metrics.stand import standability, tet_masses

NO_CARVE = CarveSettings(enabled=False)
SCENE = Scene(kind="glued", contact=True)   # the reference's band with ground contact
MATERIAL = Material(E=5e5, nu=0.45, rho=1000.0)


def carve(mesh: TetMesh, keep) -> TetMesh:
    """The tets of ``mesh`` whose centroid satisfies keep(c (Z, 3)) -> (Z,) bool, with the
    unused vertices dropped."""
    tets = mesh.tets[keep(mesh.vertices[mesh.tets].mean(axis=1))]
    used, inverse = np.unique(tets, return_inverse=True)
    return TetMesh(mesh.vertices[used], inverse.reshape(tets.shape))


def leaning_column(shear: float = 0.3) -> TetMesh:
    """A 1 x 1 x 5 cm column bent over by x += shear z^2 / 5 cm: its centre of mass lies
    outside its 1 cm base.  (11 layers: no vertex on the attachment band's edge.)"""
    mesh = box_mesh(2, 2, 11, size=(0.01, 0.01, 0.05))
    V = mesh.vertices - np.array([0.005, 0.005, 0.0])
    V[:, 0] += shear * V[:, 2] ** 2 / 0.05
    return mesh.with_vertices(V)


def table_with_a_short_leg() -> TetMesh:
    """A 5 x 3 cm table top on four 4 mm legs, its top overhanging past the front right leg
    (centre of mass towards it); that leg is 2 mm short."""
    mesh = box_mesh(25, 15, 10, size=(0.05, 0.03, 0.02))

    def keep(c):
        legs = np.zeros(len(c), bool)
        for x0 in (0.0, 0.03):
            for y0 in (0.0, 0.026):
                leg = (c[:, 0] > x0) & (c[:, 0] < x0 + 0.004) & (c[:, 1] > y0) & (c[:, 1] < y0 + 0.004)
                if (x0, y0) == (0.03, 0.0):
                    leg &= c[:, 2] > 0.002                    # the short one
                legs |= leg
        return (c[:, 2] > 0.016) | legs

    return carve(mesh, keep)


def cube_on_a_corner() -> TetMesh:
    """A 3 cm cube turned so that its main diagonal is vertical: it touches the ground at one
    corner only (a point support)."""
    mesh = box_mesh(8, 8, 8, size=(0.03, 0.03, 0.03))
    d = np.ones(3) / np.sqrt(3)
    e1 = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    R = np.stack([e1, np.cross(d, e1), d])      # rows: new x, y, z axes
    V = mesh.vertices @ R.T
    return mesh.with_vertices(V - np.array([0.0, 0.0, V[:, 2].min()]))


#: An allowed change large enough for the levers' mechanics (the leaning column's lean moves
#: its top 8 % of its size; the default bound, 5 %, is tested on its own below).
WIDE = 0.2


def context(mesh: TetMesh, levers, **stand) -> StandContext:
    """The search with the given levers alone (no carving: tests/inverse/test_carve.py has
    it)."""
    stand = {"max_change": WIDE, **stand}
    return StandContext(mesh, mesh.vertices, MATERIAL, SCENE,
                        StandSettings(levers=levers, **{"carve": NO_CARVE, **stand}),
                        SolverSettings())


def test_the_allowed_change_bounds_the_largest_move_not_the_rms():
    """The cube on its corner stands only once its corner is squashed flat; at the default
    bound (5 % of the size, a maximum) no squash that moves a vertex farther is taken, however
    small its RMS (issue 19: a sole crushed by 10-50x within an RMS bound)."""
    ctx = context(cube_on_a_corner(), ("squash",), max_change=0.05)
    choice = nearest_standing(ctx)
    allowed = 0.05 * ctx.size
    assert all(c.change_max_m <= allowed for c in choice.feasible)
    assert any(c.change_max_m > allowed and c.change_rms_m < allowed for c in choice.tried)


def test_the_lean_makes_a_leaning_column_stand():
    mesh = leaning_column()
    ctx = context(mesh, ("lean",))
    choice = nearest_standing(ctx)
    none = choice.tried[0]
    assert none.verdict.margin < 0 and not none.verdict.dynamic
    assert choice.feasible and choice.feasible[0].deformation.lever == "lean"
    best = choice.feasible[0]
    assert best.verdict.margin >= ctx.safe and best.verdict.dynamic
    # The lean moves the top, not the base, and inverts nothing.
    base = mesh.vertices[:, 2] < 1e-9
    np.testing.assert_allclose(best.deformation.shape[base], mesh.vertices[base])
    assert TetMesh(best.deformation.shape, mesh.tets).volumes().min() > 0


def test_lowering_the_feet_gives_the_short_leg_back_its_ground():
    mesh = table_with_a_short_leg()
    ctx = context(mesh, ("feet",))
    choice = nearest_standing(ctx)
    assert choice.tried[0].verdict.margin < 0
    assert choice.feasible and choice.feasible[0].deformation.lever == "feet"
    best = choice.feasible[0]
    assert best.verdict.margin >= ctx.safe and best.verdict.dynamic
    # All four legs touch the ground: a support of four corners.
    poly = standability(best.deformation.shape, mesh.tets,
                        tet_masses(best.deformation.shape, mesh.tets, 1000.0))["support_polygon"]
    assert len(poly) >= 4


def test_squashing_the_sole_stands_a_cube_on_its_corner():
    mesh = cube_on_a_corner()
    ctx = context(mesh, ("squash",))
    choice = nearest_standing(ctx)
    assert choice.tried[0].verdict.margin <= 0        # one contact point: no area
    best = choice.feasible[0]
    assert best.deformation.lever == "squash" and best.verdict.dynamic
    assert best.verdict.margin >= ctx.safe
    # Squashed within the band only; everything above zmin + squash_zone h stays.
    h = best.deformation.height_m
    above = mesh.vertices[:, 2] > ctx.settings.squash_zone * h
    np.testing.assert_allclose(best.deformation.shape[above], mesh.vertices[above])


def test_a_shape_that_cannot_stand_within_the_allowed_change_says_so():
    mesh = leaning_column()
    settings = OptimizeSettings(task="both", stand=StandSettings(levers=("lean",), max_change=1e-4,
                                                                   carve=NO_CARVE),
                                solve_baseline=True)
    res = optimize_rest_shape(mesh, MATERIAL, SCENE, settings)
    s = res.summary
    assert s["optimize_status"] == "cannot_stand"
    assert s["optimize_reason"].startswith("cannot stand") and "exceeds the allowed" in s["optimize_reason"]
    assert s["stand_margin_m"] < 0 and s["lever"] == ""
    # The best matching result is returned: its static shape is the target.
    assert s["change_rms_m"] == 0 and s["final_rms_m"] < 1e-7
    assert s["final_rms_m"] < s["initial_rms_m"]


def test_both_task_realizes_the_lever_and_the_evaluators_scene_confirms_it():
    """Task both on the leaning column: the lean is chosen, its rest shape found by inverse
    statics, and the cold stress-free solve of that rest shape (scene built on it) stands."""
    from physcomp.fem.newton import solve_static
    from physcomp.fem.scene import build_constraints

    mesh = leaning_column()
    res = optimize_rest_shape(mesh, MATERIAL, SCENE,
                              OptimizeSettings(task="both", stand=StandSettings(max_change=WIDE)))
    s = res.summary
    assert s["optimize_status"] == "converged" and s["lever"] == "lean"
    assert s["standable"] and s["standable_dynamic"] and s["stand_margin_m"] >= s["safe_margin_m"]
    assert s["goal_rms_m"] < 1e-8 and 0 < s["change_rms_m"] <= 0.05 * 0.05
    rest = mesh.with_vertices(res.X_rest)
    fixed, ground = build_constraints(rest, SCENE, MATERIAL.E)
    again = solve_static(rest, MATERIAL, fixed, ground=ground)
    assert np.abs(again.x - res.x_static).max() < 1e-9


def test_a_vertex_on_the_band_edge_is_held_where_the_rest_shape_has_it():
    """A column with a vertex layer exactly on the attachment band's edge (z = 5 mm): the rest
    shape moves some of them into the band, where the evaluate stage holds them, so inverse
    statics is solved again with them held there; the verified static shape then misses the
    target only there, by micrometres."""
    mesh = box_mesh(2, 2, 10, size=(0.01, 0.01, 0.05))
    V = mesh.vertices.copy()
    V[:, 0] += 0.3 * V[:, 2] ** 2 / 0.05
    mesh = mesh.with_vertices(V)
    res = optimize_rest_shape(mesh, MATERIAL, SCENE, OptimizeSettings(task="match"))
    s = res.summary
    assert s["scene_rounds"] == 2 and s["optimize_status"] == "converged"
    assert 0 < s["final_rms_m"] < 1e-6


def test_a_target_that_stands_is_matched_unchanged():
    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    res = optimize_rest_shape(mesh, MATERIAL, SCENE, OptimizeSettings(task="both"))
    s = res.summary
    assert s["optimize_status"] == "converged" and s["lever"] == "none"
    assert s["change_rms_m"] == 0 and s["final_rms_m"] < 1e-9
    assert [c["lever"] for c in s["candidates"]] == ["none"]


def test_the_stand_task_keeps_a_standing_baseline_as_it_is():
    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    res = optimize_rest_shape(mesh, MATERIAL, SCENE, OptimizeSettings(task="stand"))
    assert res.summary["optimize_status"] == "converged" and res.summary["method"] == "baseline"
    np.testing.assert_array_equal(res.X_rest, mesh.vertices)


def test_the_baseline_is_kept_where_only_it_stands(monkeypatch):
    """The target cannot stand, its sagged baseline does: ours is never worse than the
    baseline, so the baseline is returned ('dropped')."""
    from physcomp.inverse import realize

    mesh = leaning_column()
    real = realize.standing_verdicts

    def only_the_baseline(x, tets, masses, settings, tol, gravity):
        v = real(x, tets, masses, settings, tol, gravity)
        sagged = np.abs(x - mesh.vertices).max() > 1e-7
        return dataclasses.replace(v, margin=1.0 if sagged else -1.0, dynamic=sagged)

    monkeypatch.setattr(realize, "standing_verdicts", only_the_baseline)
    settings = OptimizeSettings(task="both", stand=StandSettings(levers=(), max_change=0.0,
                                                                   carve=NO_CARVE))
    res = optimize_rest_shape(mesh, MATERIAL, SCENE, settings)
    assert res.summary["optimize_status"] == "dropped"
    np.testing.assert_array_equal(res.X_rest, mesh.vertices)


def test_nearest_inner_point_of_a_square():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(nearest_inner_point(np.array([0.5, 0.5]), square, 0.1), [0.5, 0.5])
    np.testing.assert_allclose(nearest_inner_point(np.array([2.0, 0.5]), square, 0.1), [0.9, 0.5])
    np.testing.assert_allclose(nearest_inner_point(np.array([2.0, 2.0]), square, 0.1), [0.9, 0.9])
    assert nearest_inner_point(np.array([2.0, 2.0]), square, 0.6) is None
    assert nearest_inner_point(np.array([2.0, 2.0]), square[:2], 0.0) is None


@pytest.mark.parametrize("p", [[0.3, 0.45], [1.7, 0.4], [1.4, 1.6], [-0.2, -0.3]])
def test_margin_gradient_by_finite_differences(p):
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p = np.array(p)
    m, g = margin_gradient(p, square)
    h = 1e-7
    fd = [(margin_gradient(p + h * e, square)[0] - margin_gradient(p - h * e, square)[0]) / (2 * h)
          for e in np.eye(2)]
    np.testing.assert_allclose(g, fd, atol=1e-6)


def test_stand_penalty_derivatives_and_its_zero_inside():
    """dL/dx and dL/dm of the one-sided standing penalty by central differences; zero once
    the centre of mass is safely inside."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal((10, 3))
    tets = np.array([rng.permutation(10)[:4] for _ in range(7)])
    m = rng.uniform(0.5, 2.0, 7)
    poly = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])   # the CoM lies outside
    t = StandTarget(poly, safe_margin=0.2)
    val, dx, dm = stand_loss(x, tets, m, t)
    assert val > 0
    h = 1e-7
    for v in range(10):
        for i in range(3):
            e = np.zeros_like(x)
            e[v, i] = h
            fd = (stand_loss(x + e, tets, m, t)[0] - stand_loss(x - e, tets, m, t)[0]) / (2 * h)
            assert np.isclose(dx[v, i], fd, atol=1e-8)
    for k in range(7):
        em = np.zeros_like(m)
        em[k] = h
        fd = (stand_loss(x, tets, m + em, t)[0] - stand_loss(x, tets, m - em, t)[0]) / (2 * h)
        assert np.isclose(dm[k], fd, atol=1e-8)
    com = (m @ x[tets].mean(axis=1)) / m.sum()
    around = StandTarget(np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]]) + com[:2], 1.0)
    val, dx, dm = stand_loss(x, tets, m, around)
    assert val == 0.0 and not np.any(dx) and not np.any(dm)


def soft_cantilever() -> TetMesh:
    return box_mesh(10, 1, 1, size=(0.05, 0.005, 0.005))


def test_material_rule_takes_the_softest_candidate_that_holds():
    """A short block holds at 5e4: the softest candidate is taken, no other is tried."""
    mesh = box_mesh(2, 2, 2, size=(0.02, 0.02, 0.02))
    choice = choose_material(mesh, Scene(kind="glued"), candidates=[5e5, 5e4])
    assert choice.held and choice.material.E == 5e4 and choice.rejected == ()
    assert choice.baseline.converged and choice.sag_rms_m < 0.15 * 0.02
    assert "softest of" in choice.reason


def test_material_rule_rejects_a_candidate_that_collapses():
    """A thin cantilever held at one end collapses at 1e4 (it sags far over 15 % of its
    length) and holds at 5e8: the rule takes 5e8 and says why 1e4 was rejected."""
    mesh = soft_cantilever()
    scene = Scene(fix_below=None, contact=False,
                  fixed_vertices=tuple(np.flatnonzero(mesh.vertices[:, 0] < 1e-9)))
    choice = choose_material(mesh, scene, candidates=[1e4, 5e8])
    assert choice.held and choice.material.E == 5e8
    (E, why), = choice.rejected
    assert E == 1e4 and ("collapses" in why or "did not converge" in why)
    # The returned baseline solve is the one at the E taken.
    assert np.sqrt(np.mean(np.sum((choice.baseline.x - mesh.vertices) ** 2, axis=1))) == \
        pytest.approx(choice.sag_rms_m)
    none = choose_material(mesh, scene, candidates=[1e4])
    assert not none.held and none.material.E == 1e4 and "no candidate" in none.reason


def test_material_rule_rejects_a_candidate_too_soft_to_hold_the_target():
    """A 1 mm thick, 5 cm column at 5e4 is far above Greenhill's self-weight buckling height
    ((7.837 E I / (rho g A))^(1/3) = 15 mm): its straight shape is the equilibrium of the rest
    shape inverse statics finds, but an unstable one.  With the sag bound lifted so that the
    baseline counts as held, the rule still rejects 5e4 for it and takes 5e6 (29 cm critical
    height); without ``hold_target`` it takes 5e4."""
    mesh = box_mesh(1, 1, 20, size=(0.001, 0.001, 0.05))
    scene = Scene(kind="glued", contact=False)
    assert "not a stable one" in unstable_target(mesh, Material(E=5e4), scene)
    assert unstable_target(mesh, Material(E=5e6), scene) == ""
    lifted = MaterialRuleSettings(max_sag=10.0)
    choice = choose_material(mesh, scene, candidates=[5e4, 5e6], settings=lifted)
    assert choice.held and choice.material.E == 5e6
    (E, why), = choice.rejected
    assert E == 5e4 and "cannot hold its target" in why
    soft = choose_material(mesh, scene, candidates=[5e4, 5e6],
                           settings=MaterialRuleSettings(max_sag=10.0, hold_target=False))
    assert soft.material.E == 5e4


def test_a_shape_that_stands_below_the_safe_margin_is_thin():
    """A block whose support cannot give the (here absurd) safe margin of half its size: it
    stands by both verdicts, below the margin, with no lever to try: 'thin', matched."""
    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    settings = OptimizeSettings(task="both", stand=StandSettings(levers=(), safe_margin=0.5,
                                                                   carve=NO_CARVE))
    s = optimize_rest_shape(mesh, MATERIAL, SCENE, settings).summary
    assert s["optimize_status"] == "thin" and s["optimize_reason"].startswith("stands below")
    assert 0 < s["stand_margin_m"] < s["safe_margin_m"] and s["standable_dynamic"]
    assert s["final_rms_m"] < 1e-9


def test_the_stand_task_changes_the_rest_shape_by_the_lever_only():
    """Task stand on the leaning column: the lean deforms the baseline's static shape (sag
    allowed), and the rest shape found is X_init changed by about as much, not the sag too."""
    mesh = leaning_column()
    res = optimize_rest_shape(mesh, MATERIAL, SCENE,
                              OptimizeSettings(task="stand", stand=StandSettings(max_change=WIDE)))
    s = res.summary
    assert s["optimize_status"] == "converged" and s["lever"] == "lean"
    assert s["standable"] and s["standable_dynamic"]
    lever_change = min(c["change_rms_m"] for c in s["candidates"] if c["lever"] == "lean")
    assert abs(s["rest_change_rms_m"] - lever_change) < 0.2 * lever_change


def test_a_lever_whose_rest_shape_is_not_found_is_an_attempt_not_a_failure(monkeypatch):
    """The stand search goes on past a candidate whose realization raises (octopus's squash
    did: the whole ours row failed); here the only one fails, and the target is matched."""
    from physcomp.errors import NotConvergedError
    from physcomp.inverse import driver

    def not_found(stage, base, cand, progress):
        raise NotConvergedError("no rest shape was found for the goal shape: made up")

    monkeypatch.setattr(driver, "_realize_candidate", not_found)
    settings = OptimizeSettings(task="both", stand=StandSettings(levers=("lean",), max_change=WIDE))
    res = optimize_rest_shape(leaning_column(), MATERIAL, SCENE, settings)
    assert res.summary["optimize_status"] in ("cannot_stand", "dropped", "thin")
    assert "lean: its rest shape was not found (no rest shape was found for the goal shape: " \
           "made up)" in res.summary["optimize_reason"]


@pytest.mark.parametrize("shift, far, rounds, status", [
    (0.0, 2.0, 4, "converged"), (0.005, 2.0, 0, "off_goal"), (0.005, 2.0, 4, "converged"),
    (0.005, 0.0, 0, "dropped")])
def test_a_result_whose_resting_equilibrium_lands_off_the_target_is_not_converged(
        monkeypatch, shift, far, rounds, status):
    """Resting: 'converged' also asks the resting equilibrium the verdicts come from to lie
    within the allowed change of the target (5 % of 4 cm: 2 mm); one 5 mm off is 'off_goal'
    (the holding model's floor pulled, the resting solve let go and the body tilted; the
    baseline lands ``far`` times as far off, so the design is kept), unless the rest shape
    moved against where it lands (``landing_rounds``) brings it back; where the baseline
    lands closer the baseline is returned ('dropped': the shared bunny at 5e4), although the
    design's static shape in the holding model is the target."""
    from physcomp.inverse import realize

    mesh = box_mesh(2, 2, 4, size=(0.02, 0.02, 0.04))
    real = realize.resting_verdict

    def landing(rest, *args, **kwargs):
        v = real(rest, *args, **kwargs)
        k = far if np.array_equal(rest.vertices, mesh.vertices) else 1.0
        return dataclasses.replace(v, x=v.x + np.array([k * shift, 0.0, 0.0]))

    monkeypatch.setattr(realize, "resting_verdict", landing)
    res = optimize_rest_shape(mesh, MATERIAL, Scene(), OptimizeSettings(task="both",
                                                                        landing_rounds=rounds))
    assert res.summary["optimize_status"] == status
    if status == "dropped":
        assert "lands farther from the target than the baseline (0.005 m RMS against " \
               in res.summary["optimize_reason"]
