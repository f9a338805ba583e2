"""FEM core, the compiled kernels against the formulas."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem.elements import deformation_gradient, element_forces, elastic_energy
from physcomp.fem.material import Material
from physcomp.fem.energy import potential, residual
from physcomp.fem.problem import StaticProblem

from conftest import box_mesh
from fem_cases import LAM, MU, RNG, random_spd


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
