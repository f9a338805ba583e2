"""FEM core, element forces, Hessians and rest-matrix derivatives by finite differences;
invariances."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem import neohookean as nh
from physcomp.fem.elements import (deformation_gradient, element_forces, element_hessians,
                                   elastic_energy, rest_data, rest_matrix_gradient)
from physcomp.fem.material import Material
from physcomp.fem.energy import potential, residual
from physcomp.fem.problem import StaticProblem
from physcomp.fem.stress import cauchy_stress, von_mises_of

from conftest import box_mesh
from fem_cases import LAM, MU, RNG, element_state, random_elements, random_spd


@pytest.mark.parametrize("plastic", [False, True])
def test_element_forces_and_hessians_by_finite_differences(plastic):
    X, x = random_elements(10)
    Fp = random_spd(10) if plastic else None
    rest, F = element_state(X, x, Fp)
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
    rest, F = element_state(X, x)
    assert np.all(nh.det3(F) < 0)
    hess = element_hessians(F, rest, MU, LAM)
    h = 1e-7
    dx = RNG.standard_normal((5, 4, 3))
    fp = element_forces(deformation_gradient(x + h * dx, rest.G), rest, MU, LAM)
    fm = element_forces(deformation_gradient(x - h * dx, rest.G), rest, MU, LAM)
    fd = ((fp - fm) / (2 * h)).reshape(5, 12)
    np.testing.assert_allclose(np.einsum("zij,zj->zi", hess, dx.reshape(5, 12)), fd, rtol=1e-5,
                               atol=1e-6 * np.abs(hess).max())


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
    rest, F = element_state(X, x)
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
