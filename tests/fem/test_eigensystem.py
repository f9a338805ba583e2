"""FEM core, the closed-form eigensystem of dP/dF and the PSD projection."""

from __future__ import annotations

import numpy as np

from physcomp.fem import neohookean as nh
from physcomp.fem.elements import element_hessians

from fem_cases import LAM, MU, RNG, element_state, random_elements, random_F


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
    rest, F = element_state(X, x)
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
