"""The analytic eigensystem of the stable Neo-Hookean dP/dF and the projected element Hessian.

With the rotation-variant SVD F = U diag(s) V^T (U, V rotations, s signed) and
c = lam' (J - alpha), the 9x9 matrix dP/dF = mu I + lam' g g^T + c d^2J/dF^2 (g = vec cof F)
has closed-form eigenpairs (Smith, de Goes and Kim 2018, "Stable Neo-Hookean Flesh
Simulation"; the same split in their 2019 "Analytic Eigensystems for Isotropic Distortion
Energies"):

- for each pair (i, j) with k the third index, a twist U (e_i e_j^T - e_j e_i^T) V^T / sqrt 2
  with eigenvalue mu + c s_k, and a flip U (e_i e_j^T + e_j e_i^T) V^T / sqrt 2 with
  mu - c s_k;
- three scaling modes U diag(e) V^T, e the eigenvectors of the 3x3 matrix
  A = mu I + lam' (dJ/ds)(dJ/ds)^T + c d^2J/ds^2 (dJ/ds_i = J / s_i, d^2J/ds_i ds_j = s_k).

The element Hessian W G^T (dP/dF) G is positive semi-definite exactly where dP/dF is (the map
x_e -> F is onto), so clamping these nine eigenvalues at 0 gives a positive semi-definite
element Hessian that equals the exact one wherever that is already semi-definite.  Per element
this costs a 3x3 symmetric eigensolve (Jacobi) and nine rank-one updates, against a 12x12
eigendecomposition for clamping the element Hessian itself (tests/fem/test_eigensystem.py checks the
modes against numpy's eigh of the explicit 9x9 matrix).
"""

from __future__ import annotations

import numba
import numpy as np

_JACOBI_SWEEPS = 30
"""Cap on the cyclic Jacobi sweeps of a 3x3 eigensolve (it converges in 4-6)."""

_PAIRS = ((1, 2, 0), (0, 2, 1), (0, 1, 2))
"""The twist/flip pairs (i, j) with the third index k."""


@numba.njit(cache=True)
def sym_eig3(A, w, V):
    """Eigenvalues into w (3,) and orthonormal eigenvectors into the columns of V (3, 3) of the
    symmetric 3x3 matrix A, by cyclic Jacobi rotations (A is overwritten; unsorted)."""
    V[:] = 0.0
    for k in range(3):
        V[k, k] = 1.0
    scale = np.abs(A).max()
    for _ in range(_JACOBI_SWEEPS):
        if abs(A[0, 1]) + abs(A[0, 2]) + abs(A[1, 2]) <= 1e-16 * scale:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if A[p, q] == 0.0:
                continue
            theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
            t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):           # A <- A J (columns p, q)
                akp, akq = A[k, p], A[k, q]
                A[k, p], A[k, q] = c * akp - s * akq, s * akp + c * akq
            for k in range(3):           # A <- J^T A (rows p, q)
                apk, aqk = A[p, k], A[q, k]
                A[p, k], A[q, k] = c * apk - s * aqk, s * apk + c * aqk
            for k in range(3):
                vkp, vkq = V[k, p], V[k, q]
                V[k, p], V[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    for k in range(3):
        w[k] = A[k, k]


@numba.njit(cache=True)
def _column_cross(A, i, j, out, k):
    """out[:, k] = A[:, i] x A[:, j]."""
    out[0, k] = A[1, i] * A[2, j] - A[2, i] * A[1, j]
    out[1, k] = A[2, i] * A[0, j] - A[0, i] * A[2, j]
    out[2, k] = A[0, i] * A[1, j] - A[1, i] * A[0, j]


@numba.njit(cache=True)
def svd3(F, U, s, V, work):
    """Rotation-variant SVD of a 3x3 matrix into U, s (3,), V: F = U diag(s) V^T, U and V
    rotations, |s_0| >= |s_1| >= |s_2| and only s_2 possibly negative (inverted elements);
    work: (3, 3) scratch.

    V from the eigenvectors of F^T F (sorted), U by Gram-Schmidt on the columns of F V, so
    rank-deficient F (flat or collapsed elements) are handled."""
    for i in range(3):
        for j in range(3):
            work[i, j] = F[0, i] * F[0, j] + F[1, i] * F[1, j] + F[2, i] * F[2, j]
    sym_eig3(work, s, U)                                   # U holds the unsorted V here
    o0, o1, o2 = 0, 1, 2                                   # sort by decreasing eigenvalue
    if s[o1] > s[o0]:
        o0, o1 = o1, o0
    if s[o2] > s[o1]:
        o1, o2 = o2, o1
    if s[o1] > s[o0]:
        o0, o1 = o1, o0
    for r in range(3):
        V[r, 0], V[r, 1], V[r, 2] = U[r, o0], U[r, o1], U[r, o2]
    _column_cross(V, 0, 1, work, 0)
    if work[0, 0] * V[0, 2] + work[1, 0] * V[1, 2] + work[2, 0] * V[2, 2] < 0:
        for r in range(3):
            V[r, 2] = -V[r, 2]
    for i in range(3):                                     # work = B = F V
        for j in range(3):
            work[i, j] = F[i, 0] * V[0, j] + F[i, 1] * V[1, j] + F[i, 2] * V[2, j]
    s[0] = np.sqrt(work[0, 0] ** 2 + work[1, 0] ** 2 + work[2, 0] ** 2)
    for r in range(3):
        U[r, 0] = work[r, 0] / s[0] if s[0] > 0 else (1.0 if r == 0 else 0.0)
    proj = U[0, 0] * work[0, 1] + U[1, 0] * work[1, 1] + U[2, 0] * work[2, 1]
    for r in range(3):
        U[r, 1] = work[r, 1] - proj * U[r, 0]
    s[1] = np.sqrt(U[0, 1] ** 2 + U[1, 1] ** 2 + U[2, 1] ** 2)
    if s[1] > 1e-300:
        for r in range(3):
            U[r, 1] /= s[1]
    else:                                                  # any unit normal of U[:, 0]
        low = np.argmin(np.abs(U[:, 0]))
        for r in range(3):
            U[r, 1] = 1.0 if r == low else 0.0
        _column_cross(U, 0, 1, U, 2)
        n = np.sqrt(U[0, 2] ** 2 + U[1, 2] ** 2 + U[2, 2] ** 2)
        for r in range(3):
            U[r, 1] = U[r, 2] / n
    _column_cross(U, 0, 1, U, 2)
    s[2] = U[0, 2] * work[0, 2] + U[1, 2] * work[1, 2] + U[2, 2] * work[2, 2]


@numba.njit(cache=True)
def workspace():
    """Scratch arrays of :func:`eigensystem` (allocate once per loop, not per element)."""
    return (np.empty((3, 3)), np.empty(3), np.empty((3, 3)), np.empty((3, 3)), np.empty(3),
            np.empty((3, 3)), np.empty(12))


@numba.njit(cache=True)
def eigensystem(F, mu, lam_s, alpha, lam, modes, ws):
    """The nine eigenvalues into lam (9,) and unit eigenvectors into modes (9, 3, 3) of dP/dF
    at F (3, 3): twists, flips (pairs (1, 2), (0, 2), (0, 1)), then scaling modes;
    ws = :func:`workspace`()."""
    U, s, V, work, w3, E = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5]
    svd3(F, U, s, V, work)
    c = lam_s * (s[0] * s[1] * s[2] - alpha)
    r2 = 1.0 / np.sqrt(2.0)
    for m in range(3):
        i, j, k = _PAIRS[m]
        lam[m] = mu + c * s[k]
        lam[3 + m] = mu - c * s[k]
        for r in range(3):
            for q in range(3):
                a, b = U[r, i] * V[q, j], U[r, j] * V[q, i]
                modes[m, r, q] = r2 * (a - b)
                modes[3 + m, r, q] = r2 * (a + b)
    dJ = (s[1] * s[2], s[0] * s[2], s[0] * s[1])
    for i in range(3):
        for j in range(3):
            work[i, j] = lam_s * dJ[i] * dJ[j] + (mu if i == j else c * s[3 - i - j])
    sym_eig3(work, w3, E)
    for m in range(3):
        lam[6 + m] = w3[m]
        for r in range(3):
            for q in range(3):
                modes[6 + m, r, q] = (U[r, 0] * E[0, m] * V[q, 0] + U[r, 1] * E[1, m] * V[q, 1]
                                      + U[r, 2] * E[2, m] * V[q, 2])


@numba.njit(cache=True)
def projected_hessian(F, g, w, mu, lam_s, alpha, K, ws, lam, modes):
    """Fill K (12, 12) with the element Hessian W G^T [dP/dF]_+ G, the negative eigenvalues of
    dP/dF at F (3, 3) clamped to 0; g (4, 3) shape-function gradients, w the rest volume;
    ws = :func:`workspace`(), lam (9,) and modes (9, 3, 3) scratch."""
    eigensystem(F, mu, lam_s, alpha, lam, modes, ws)
    b = ws[6]
    K[:] = 0.0
    for m in range(9):
        if lam[m] <= 0.0:
            continue
        Q = modes[m]
        for a in range(4):                       # the mode as an element displacement
            for r in range(3):
                b[3 * a + r] = Q[r, 0] * g[a, 0] + Q[r, 1] * g[a, 1] + Q[r, 2] * g[a, 2]
        lw = w * lam[m]
        for i in range(12):
            li = lw * b[i]
            for j in range(i, 12):
                K[i, j] += li * b[j]
    for i in range(12):
        for j in range(i):
            K[i, j] = K[j, i]
