"""FEM core, stable Neo-Hookean energy density: P and dP/dF by finite differences, the
rest state."""

from __future__ import annotations

import numpy as np
import pytest

from physcomp.fem import neohookean as nh

from fem_cases import LAM, MU, RNG, random_F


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
