"""The material rule's target-stability check costs no more than it must: where inverse
statics reaches the target and the exact Newton matrix there factors (the stable case), no
static solve from the target runs and no extra factorization is made; only where that
Cholesky factorization fails does the confirming solve run, with the verdict as before.

The case is test_standing's slender column (1 mm x 1 mm x 5 cm): stable at 5e6, its target
buckles at 5e4 (Greenhill's self-weight buckling height 15 mm at 5e4, 29 cm at 5e6), in
the glued scene (resting, a stable target's rest shape is also put on the floor: a resting
solve, by design).
"""

from __future__ import annotations

import pytest

import physcomp.inverse.material_rule as material_rule
from physcomp.fem.linsolve import SymmetricSolver
from physcomp.fem.material import Material
from physcomp.fem.newton import NewtonSolver
from physcomp.fem.scene import Scene
from physcomp.mesh.tetmesh import box_mesh

COLUMN = dict(nx=1, ny=1, nz=20, size=(0.001, 0.001, 0.05))


@pytest.fixture
def counted(monkeypatch):
    """Counts of the static (Newton) solves and of the numeric factorizations."""
    counts = {"confirm": 0, "factorize": 0}
    solve, factorize = NewtonSolver.solve, SymmetricSolver.factorize

    def counted_solve(*args, **kwargs):
        counts["confirm"] += 1
        return solve(*args, **kwargs)

    def counted_factorize(self, A):
        counts["factorize"] += 1
        return factorize(self, A)

    monkeypatch.setattr(NewtonSolver, "solve", counted_solve)
    monkeypatch.setattr(SymmetricSolver, "factorize", counted_factorize)
    return counts


def _column():
    return box_mesh(COLUMN["nx"], COLUMN["ny"], COLUMN["nz"], size=COLUMN["size"])


def test_a_stable_target_is_judged_from_the_factorization_at_hand(counted):
    mesh, scene = _column(), Scene(kind="glued", contact=False)
    problem = material_rule.baseline_problem(mesh, Material(E=5e6), scene)
    newton = NewtonSolver.for_problem(problem)
    steps = material_rule.inverse_steps(newton, problem, mesh.vertices, mesh.vertices,
                                        material_rule.OptimizeSettings())
    made = counted["factorize"]
    assert newton.is_stable(steps.problem, mesh.vertices)
    assert counted["factorize"] == made             # the last gap's factorization is reused
    assert material_rule.unstable_target(mesh, Material(E=5e6), scene) == ""
    assert counted["confirm"] == 0


def test_a_buckling_target_still_gets_its_confirming_solve_and_verdict(counted):
    mesh, scene = _column(), Scene(kind="glued", contact=False)
    assert "not a stable one" in material_rule.unstable_target(mesh, Material(E=5e4), scene)
    assert counted["confirm"] == 1
