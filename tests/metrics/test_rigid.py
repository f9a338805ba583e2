"""Dynamic standability with MuJoCo: mass properties, analytic leaning boxes at 5 cm and 1 m,
determinism, agreement with the support polygon."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import box_mesh
from physcomp.metrics import standability, tet_masses
from physcomp.metrics.rigid import (RigidSettings, dynamic_standability, rigid_body,
                                    simulate_standing)


def leaning_box(size: float, com_offset: float, n: int = 2, aspect: int = 3):
    """A w x w x (aspect w) box (longest side ``size``) sheared along x so that its centre of
    mass projects ``com_offset`` half widths from the base centre (> 1: outside the base).
    (x, tets, masses)."""
    w = size / aspect
    box = box_mesh(n, n, aspect * n, size=(w, w, aspect * w))
    x = box.vertices - [w / 2, w / 2, 0.0]
    x[:, 0] += com_offset * (w / 2) / (aspect * w / 2) * x[:, 2]  # the centroid's height
    return x, box.tets, tet_masses(box.vertices, box.tets, 1000.0)


def test_mass_properties_of_a_box_are_exact():
    a, b, c = 0.02, 0.03, 0.05
    box = box_mesh(2, 3, 4, size=(a, b, c))
    rotation = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    x = box.vertices @ rotation.T + [0.1, -0.2, 0.3]
    body = rigid_body(x, box.tets, tet_masses(box.vertices, box.tets, 1000.0))
    mass = 1000.0 * a * b * c
    assert body.mass == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(body.com, rotation @ [a / 2, b / 2, c / 2] + [0.1, -0.2, 0.3],
                               atol=1e-15)
    principal = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(body.inertia, rotation @ principal @ rotation.T,
                               atol=1e-12 * principal.max())
    assert len(body.hull) == 8  # the box's corners only


@pytest.mark.parametrize("size", [0.05, 1.0])
@pytest.mark.parametrize("com_offset", [0.9, 0.98, 1.02, 1.1])
def test_leaning_box_stands_exactly_when_its_centre_of_mass_is_over_its_base(size, com_offset):
    """Analytic verdict: stands iff the CoM projects inside the base (|offset| < 1), at the 5 cm
    default size as at 1 m; 2 % of the half width is 0.17 mm at 5 cm."""
    x, tets, masses = leaning_box(size, com_offset)
    assert (standability(x, tets, masses)["stand_margin_m"] > 0) == (com_offset < 1)
    result = dynamic_standability(x, tets, masses)
    assert result["standable_dynamic"] == (com_offset < 1)
    if com_offset < 1:
        assert result["dynamic_tilt_deg"] < 0.5 and result["dynamic_slide_m"] < 1e-3 * size
    else:  # it falls onto its long side: the sheared box rests tilted by ~70 degrees
        assert 45.0 < result["dynamic_tilt_deg"] < 95.0


@pytest.mark.parametrize("size", [0.06, 1.2])
@pytest.mark.parametrize("com_offset", [0.98, 1.02])
def test_tall_column_near_its_edge_gets_the_same_verdict_and_tilt_at_both_sizes(size, com_offset):
    """A 1 x 6 column, centre of mass 2 % of the half width (0.1 mm at 6 cm) inside or outside
    its base: with MuJoCo's default contact impedance the inside one fell at 6 cm only."""
    result = dynamic_standability(*leaning_box(size, com_offset, n=1, aspect=6))
    assert result["standable_dynamic"] == (com_offset < 1)
    reference = dynamic_standability(*leaning_box(0.06, com_offset, n=1, aspect=6))
    assert result["dynamic_tilt_deg"] == pytest.approx(reference["dynamic_tilt_deg"], abs=0.05)


def test_the_verdict_uses_the_final_tilt_and_its_threshold():
    x, tets, masses = leaning_box(0.05, 1.1)
    body = rigid_body(x, tets, masses)
    short = simulate_standing(body, RigidSettings(duration_s=0.02))  # still upright at 20 ms
    assert short["standable_dynamic"] and short["dynamic_tilt_deg"] < 20.0
    lenient = simulate_standing(body, RigidSettings(tilt_tol_deg=89.0))
    assert lenient["standable_dynamic"]  # lying at ~70 degrees counts with a 89 degree threshold
    assert lenient["dynamic_max_tilt_deg"] >= lenient["dynamic_tilt_deg"]


def test_two_runs_give_the_same_tilt_bit_for_bit():
    x, tets, masses = leaning_box(0.05, 1.02)
    first = dynamic_standability(x, tets, masses)
    second = dynamic_standability(x.copy(), tets, masses)
    assert first == second


def test_gravity_direction_is_the_scene_s():
    """With gravity along +x the upright box (CoM over its base) tips over towards +x."""
    x, tets, masses = leaning_box(0.05, 0.0)
    assert dynamic_standability(x, tets, masses)["standable_dynamic"]
    assert not dynamic_standability(x, tets, masses, gravity=(5.0, 0.0, -9.8))["standable_dynamic"]


def test_settings_are_checked():
    with pytest.raises(ValueError, match="2 time steps"):
        RigidSettings(contact_timeconst_s=1e-3, time_step_s=1e-3)
    with pytest.raises(ValueError):
        RigidSettings(duration_s=0.0)


def test_flat_shape_without_volume_is_a_clear_error():
    x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    with pytest.raises(ValueError, match="no 3-D convex hull"):
        rigid_body(x, np.array([[0, 1, 2, 3]]), np.array([1.0]))


def test_unicorn_reference_verdicts(shared_data):
    """The reference's Make-It-Stand example (5 cm): its flattened input tips over, its optimized
    rest and static shapes stand, as the support polygon says (test_metrics)."""
    from physcomp.mesh.io import read_tetmesh

    folder = shared_data / "physcomp_examples" / "unicorn"
    for name, stands in (("make_it_stand_init_flattened", False), ("stand_opt_rest", True),
                         ("stand_opt", True)):
        mesh = read_tetmesh(folder / f"{name}.veg")
        result = dynamic_standability(mesh.vertices, mesh.tets,
                                      tet_masses(mesh.vertices, mesh.tets, 1000.0))
        assert result["standable_dynamic"] == stands, (name, result)
