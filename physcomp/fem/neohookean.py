"""Stable Neo-Hookean material (Smith, de Goes and Kim 2018), in the reference code's form.

With Lame parameters mu, lam and lam' = lam + mu, alpha = 1 + mu / lam', the energy per
unit rest volume is

    Psi(F) = mu/2 (tr(F^T F) - 3) + lam'/2 (J - alpha)^2 - lam'/2 (1 - alpha)^2,   J = det F,

so that Psi(I) = 0 and P(I) = 0.  The first Piola stress is P = mu F + lam' (J - alpha) cof F
with cof F = dJ/dF = J F^-T, defined for inverted elements too (J <= 0).

All functions act on stacks of matrices F (Z, 3, 3) [-] and return per-element arrays;
stresses are in Pa, energy densities in J/m^3.
"""

from __future__ import annotations

import numpy as np


def stable_params(mu: float, lam: float) -> tuple[float, float]:
    """(lam', alpha) of the stable Neo-Hookean model from the Lame parameters [Pa]."""
    lam_s = lam + mu
    return lam_s, 1.0 + mu / lam_s


def det3(F: np.ndarray) -> np.ndarray:
    """Determinants (Z,) of (Z, 3, 3), closed form."""
    return (F[:, 0, 0] * (F[:, 1, 1] * F[:, 2, 2] - F[:, 1, 2] * F[:, 2, 1])
            - F[:, 0, 1] * (F[:, 1, 0] * F[:, 2, 2] - F[:, 1, 2] * F[:, 2, 0])
            + F[:, 0, 2] * (F[:, 1, 0] * F[:, 2, 1] - F[:, 1, 1] * F[:, 2, 0]))


def cofactor(F: np.ndarray) -> np.ndarray:
    """Cofactor matrices dJ/dF (Z, 3, 3): columns f1 x f2, f2 x f0, f0 x f1."""
    f0, f1, f2 = F[:, :, 0], F[:, :, 1], F[:, :, 2]
    return np.stack([np.cross(f1, f2), np.cross(f2, f0), np.cross(f0, f1)], axis=2)


def energy_density(F: np.ndarray, mu: float, lam: float) -> np.ndarray:
    """Psi(F) (Z,) [J/m^3]."""
    lam_s, alpha = stable_params(mu, lam)
    J = det3(F)
    return (0.5 * mu * (np.einsum("zij,zij->z", F, F) - 3.0)
            + 0.5 * lam_s * ((J - alpha) ** 2 - (1.0 - alpha) ** 2))


def first_piola(F: np.ndarray, mu: float, lam: float) -> np.ndarray:
    """P(F) = dPsi/dF (Z, 3, 3) [Pa]."""
    lam_s, alpha = stable_params(mu, lam)
    return mu * F + (lam_s * (det3(F) - alpha))[:, None, None] * cofactor(F)


def piola_differential(F: np.ndarray, dF: np.ndarray, mu: float, lam: float) -> np.ndarray:
    """dP = (dP/dF) : dF (Z, 3, 3) [Pa], the directional derivative of P along dF."""
    lam_s, alpha = stable_params(mu, lam)
    cof = cofactor(F)
    f0, f1, f2 = F[:, :, 0], F[:, :, 1], F[:, :, 2]
    d0, d1, d2 = dF[:, :, 0], dF[:, :, 1], dF[:, :, 2]
    dcof = np.stack([np.cross(d1, f2) + np.cross(f1, d2),
                     np.cross(d2, f0) + np.cross(f2, d0),
                     np.cross(d0, f1) + np.cross(f0, d1)], axis=2)
    dJ = np.einsum("zij,zij->z", cof, dF)
    Jm = det3(F) - alpha
    return mu * dF + lam_s * (dJ[:, None, None] * cof + Jm[:, None, None] * dcof)
