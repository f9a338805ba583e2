"""Compiled (numba) loops for the hot operations of the Newton iteration.

The element Hessians, their scatter into the sparse matrix, the elastic energy (line search)
and the element forces (residual) run over every element at every iteration; as plain loops
compiled by numba they take a few milliseconds for 15k tets, against tens of milliseconds as
chains of numpy temporaries.  They are the compiled form of the formulas of
:mod:`physcomp.fem.neohookean` and :mod:`physcomp.fem.elements`, which stay the readable reference
(tests/test_fem.py checks that both agree).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def hessian_blocks(F, G, W, GG, cross, mu, lam_s, alpha, out):
    """Fill out (Z, 12, 12) with the stable Neo-Hookean element Hessians.

    F (Z, 3, 3) deformation gradients; G (Z, 4, 3) shape-function gradients; W (Z,) rest
    volumes; GG (Z, 4, 4) = G G^T; cross (Z, 16, 3) = g_a x g_b; mu, lam_s = lam + mu [Pa];
    alpha = 1 + mu / lam_s.  K = W [mu GG (x) I + lam_s v v^T + lam_s (J - alpha) H_J] with
    v = dJ/dx_e and H_J the contraction of d^2J/dF^2: -[F (g_a x g_b)]_x per vertex pair.
    """
    v = np.empty(12)
    for z in range(F.shape[0]):
        f = F[z]
        c00 = f[1, 1] * f[2, 2] - f[2, 1] * f[1, 2]
        c10 = f[2, 1] * f[0, 2] - f[0, 1] * f[2, 2]
        c20 = f[0, 1] * f[1, 2] - f[1, 1] * f[0, 2]
        c01 = f[1, 2] * f[2, 0] - f[2, 2] * f[1, 0]
        c11 = f[2, 2] * f[0, 0] - f[0, 2] * f[2, 0]
        c21 = f[0, 2] * f[1, 0] - f[1, 2] * f[0, 0]
        c02 = f[1, 0] * f[2, 1] - f[2, 0] * f[1, 1]
        c12 = f[2, 0] * f[0, 1] - f[0, 0] * f[2, 1]
        c22 = f[0, 0] * f[1, 1] - f[1, 0] * f[0, 1]
        J = f[0, 0] * c00 + f[1, 0] * c10 + f[2, 0] * c20
        g = G[z]
        for a in range(4):
            v[3 * a] = c00 * g[a, 0] + c01 * g[a, 1] + c02 * g[a, 2]
            v[3 * a + 1] = c10 * g[a, 0] + c11 * g[a, 1] + c12 * g[a, 2]
            v[3 * a + 2] = c20 * g[a, 0] + c21 * g[a, 1] + c22 * g[a, 2]
        w = W[z]
        vol = lam_s * w
        cj = lam_s * w * (J - alpha)
        mw = mu * w
        K = out[z]
        for i in range(12):
            for j in range(12):
                K[i, j] = vol * v[i] * v[j]
        for a in range(4):
            for b in range(4):
                m = mw * GG[z, a, b]
                cr = cross[z, 4 * a + b]
                u0 = cj * (f[0, 0] * cr[0] + f[0, 1] * cr[1] + f[0, 2] * cr[2])
                u1 = cj * (f[1, 0] * cr[0] + f[1, 1] * cr[1] + f[1, 2] * cr[2])
                u2 = cj * (f[2, 0] * cr[0] + f[2, 1] * cr[1] + f[2, 2] * cr[2])
                i = 3 * a
                j = 3 * b
                K[i, j] += m
                K[i + 1, j + 1] += m
                K[i + 2, j + 2] += m
                K[i, j + 1] += u2
                K[i + 1, j] -= u2
                K[i, j + 2] -= u1
                K[i + 2, j] += u1
                K[i + 1, j + 2] += u0
                K[i + 2, j + 1] -= u0
    return out


@numba.njit(cache=True)
def scatter_blocks(blocks, slots, nnz):
    """Sum element blocks (Z, 12, 12) into a CSR data array (nnz,) at slots (Z, 144)
    (-1 where the entry couples a fixed DOF)."""
    data = np.zeros(nnz)
    Z = blocks.shape[0]
    for z in range(Z):
        b = blocks[z]
        s = slots[z]
        for i in range(12):
            for j in range(12):
                k = s[12 * i + j]
                if k >= 0:
                    data[k] += b[i, j]
    return data


@numba.njit(cache=True)
def _gradient(x, t, g):
    """F = sum_a x[t_a] (x) g_a (3, 3) of one element."""
    F = np.zeros((3, 3))
    for a in range(4):
        v = t[a]
        for r in range(3):
            for c in range(3):
                F[r, c] += x[v, r] * g[a, c]
    return F


@numba.njit(cache=True)
def elastic_energy(x, tets, G, W, mu, lam_s, alpha):
    """sum_e W_e Psi(F_e) [J] of positions x (N, 3), in one pass (no F array)."""
    total = 0.0
    shift = (1.0 - alpha) ** 2
    for z in range(tets.shape[0]):
        f = _gradient(x, tets[z], G[z])
        J = (f[0, 0] * (f[1, 1] * f[2, 2] - f[2, 1] * f[1, 2])
             - f[0, 1] * (f[1, 0] * f[2, 2] - f[2, 0] * f[1, 2])
             + f[0, 2] * (f[1, 0] * f[2, 1] - f[2, 0] * f[1, 1]))
        ic = 0.0
        for r in range(3):
            for c in range(3):
                ic += f[r, c] * f[r, c]
        total += W[z] * (0.5 * mu * (ic - 3.0) + 0.5 * lam_s * ((J - alpha) ** 2 - shift))
    return total


@numba.njit(cache=True)
def element_forces(x, tets, G, W, mu, lam_s, alpha, out):
    """Fill out (Z, 4, 3) with W P G^T, P = mu F + lam_s (J - alpha) cof F [N]."""
    for z in range(tets.shape[0]):
        f = _gradient(x, tets[z], G[z])
        cof = np.empty((3, 3))
        cof[0, 0] = f[1, 1] * f[2, 2] - f[2, 1] * f[1, 2]
        cof[1, 0] = f[2, 1] * f[0, 2] - f[0, 1] * f[2, 2]
        cof[2, 0] = f[0, 1] * f[1, 2] - f[1, 1] * f[0, 2]
        cof[0, 1] = f[1, 2] * f[2, 0] - f[2, 2] * f[1, 0]
        cof[1, 1] = f[2, 2] * f[0, 0] - f[0, 2] * f[2, 0]
        cof[2, 1] = f[0, 2] * f[1, 0] - f[1, 2] * f[0, 0]
        cof[0, 2] = f[1, 0] * f[2, 1] - f[2, 0] * f[1, 1]
        cof[1, 2] = f[2, 0] * f[0, 1] - f[0, 0] * f[2, 1]
        cof[2, 2] = f[0, 0] * f[1, 1] - f[1, 0] * f[0, 1]
        J = f[0, 0] * cof[0, 0] + f[1, 0] * cof[1, 0] + f[2, 0] * cof[2, 0]
        s = lam_s * (J - alpha)
        g = G[z]
        w = W[z]
        for a in range(4):
            for r in range(3):
                acc = 0.0
                for c in range(3):
                    acc += (mu * f[r, c] + s * cof[r, c]) * g[a, c]
                out[z, a, r] = w * acc
    return out
