"""Compiled (numba) loops for the hot operations of the Newton iteration.

The element Hessians and their scatter into the sparse matrix, the elastic energy (line search),
the element forces (residual) and the vertex rotations of a step run over every element at
every iteration; as plain loops compiled by numba they take a few milliseconds for 15k tets,
against tens of milliseconds as chains of numpy temporaries.  They are the compiled form of
the formulas of :mod:`physcomp.fem.neohookean` and :mod:`physcomp.fem.elements`, which stay
the readable reference (tests/fem/test_kernels.py checks that both agree).

Energy and forces are computed from the displacement u = x - X (N, 3) [m] of reference
positions X and the element offsets H0 = F(X) - I (Z, 3, 3), in terms of the displacement
gradient H = F - I = H0 + sum_a>=1 (u_a - u_0) (x) g_a.  With J - 1 = tr H + i2(H) + det H
(i2 the sum of the principal 2x2 minors) the stable Neo-Hookean density and stress read

    Psi = mu/2 |H|^2 + lam'/2 (J - 1)^2 - mu (i2(H) + det H),
    P   = mu (H - C) + lam' (J - 1) (I + C),    C = tr(H) I - H^T + cof H = cof F - I,

which is the form of :mod:`physcomp.fem.neohookean` with the constant and linear terms
cancelled analytically: every term is of the order of the strain or its square, so both keep
their relative precision at strains of 1e-12 (a rigid material), where the form in F loses
all digits to cancellation.
"""

from __future__ import annotations

import numba
import numpy as np

from physcomp.fem.eigensystem import projected_hessian, workspace


# 3x3 matrices inside the loops are row-major 9-tuples of scalars (m00, m01, ..., m22): numba
# keeps them in registers, where small arrays would cost memory traffic (measured: the energy
# of 14k tets takes 0.2 ms this way against 1.6 ms with (3, 3) scratch arrays).

@numba.njit(cache=True)
def _cof(m):
    """cof m (the matrix of cofactors, d det m / dm) of a 9-tuple, as a 9-tuple."""
    a, b, c, d, e, f, g, h, i = m
    return (e * i - f * h, f * g - d * i, d * h - e * g,
            c * h - b * i, a * i - c * g, b * g - a * h,
            b * f - c * e, c * d - a * f, a * e - b * d)


@numba.njit(cache=True)
def _gradient(v, t, g, m0):
    """m0 + sum_a>=1 (v_a - v_0) (x) g_a of one element, as a 9-tuple: the displacement
    gradient H of displacements v with m0 = H0, or F of positions v with m0 = 0."""
    h00, h01, h02, h10, h11, h12, h20, h21, h22 = m0
    i0 = t[0]
    for a in range(1, 4):
        ia = t[a]
        d0, d1, d2 = v[ia, 0] - v[i0, 0], v[ia, 1] - v[i0, 1], v[ia, 2] - v[i0, 2]
        g0, g1, g2 = g[a, 0], g[a, 1], g[a, 2]
        h00 += d0 * g0
        h01 += d0 * g1
        h02 += d0 * g2
        h10 += d1 * g0
        h11 += d1 * g1
        h12 += d1 * g2
        h20 += d2 * g0
        h21 += d2 * g1
        h22 += d2 * g2
    return (h00, h01, h02, h10, h11, h12, h20, h21, h22)


@numba.njit(cache=True)
def _offset(H0, z):
    """H0[z] as a 9-tuple."""
    m = H0[z]
    return (m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2])


@numba.njit(cache=True)
def _invariants(h):
    """(J - 1, i2(H) + det H, C) of H (9-tuple), C = tr(H) I - H^T + cof H = cof F - I."""
    c = _cof(h)
    tr = h[0] + h[4] + h[8]
    i2 = c[0] + c[4] + c[8]                          # the principal 2x2 minors of H
    det = h[0] * c[0] + h[1] * c[1] + h[2] * c[2]
    C = (c[0] + tr - h[0], c[1] - h[3], c[2] - h[6],
         c[3] - h[1], c[4] + tr - h[4], c[5] - h[7],
         c[6] - h[2], c[7] - h[5], c[8] + tr - h[8])
    return tr + i2 + det, i2 + det, C


@numba.njit(cache=True)
def elastic_energy(u, tets, G, W, H0, mu, lam_s):
    """sum_e W_e Psi(F_e) [J] of displacements u (N, 3) (module docstring), in one pass."""
    total = 0.0
    for z in range(tets.shape[0]):
        h = _gradient(u, tets[z], G[z], _offset(H0, z))
        jm1, higher, _ = _invariants(h)
        hh = 0.0
        for k in range(9):
            hh += h[k] * h[k]
        total += W[z] * (0.5 * mu * hh + 0.5 * lam_s * jm1 * jm1 - mu * higher)
    return total


@numba.njit(cache=True)
def element_forces(u, tets, G, W, H0, mu, lam_s, out):
    """Fill out (Z, 4, 3) with the element forces W P G^T [N] at displacements u (N, 3)."""
    for z in range(tets.shape[0]):
        h = _gradient(u, tets[z], G[z], _offset(H0, z))
        jm1, _, C = _invariants(h)
        s = lam_s * jm1
        P = (mu * (h[0] - C[0]) + s * (1.0 + C[0]), mu * (h[1] - C[1]) + s * C[1],
             mu * (h[2] - C[2]) + s * C[2], mu * (h[3] - C[3]) + s * C[3],
             mu * (h[4] - C[4]) + s * (1.0 + C[4]), mu * (h[5] - C[5]) + s * C[5],
             mu * (h[6] - C[6]) + s * C[6], mu * (h[7] - C[7]) + s * C[7],
             mu * (h[8] - C[8]) + s * (1.0 + C[8]))
        g = G[z]
        w = W[z]
        for a in range(4):
            g0, g1, g2 = g[a, 0], g[a, 1], g[a, 2]
            out[z, a, 0] = w * (P[0] * g0 + P[1] * g1 + P[2] * g2)
            out[z, a, 1] = w * (P[3] * g0 + P[4] * g1 + P[5] * g2)
            out[z, a, 2] = w * (P[6] * g0 + P[7] * g1 + P[8] * g2)
    return out


@numba.njit(cache=True)
def _element_hessian(f, g, w, gg, cross, mu, lam_s, alpha, K, v):
    """Fill K (12, 12) with the exact stable Neo-Hookean element Hessian at F = f (9-tuple).

    K = W [mu GG (x) I + lam_s v v^T + lam_s (J - alpha) H_J] with v = dJ/dx_e and H_J the
    contraction of d^2J/dF^2: -[F (g_a x g_b)]_x per vertex pair (a, b); g (4, 3), gg = G G^T
    (4, 4), cross (16, 3) = g_a x g_b; v: (12,) scratch.
    """
    c = _cof(f)
    J = f[0] * c[0] + f[1] * c[1] + f[2] * c[2]
    for a in range(4):
        g0, g1, g2 = g[a, 0], g[a, 1], g[a, 2]
        v[3 * a] = c[0] * g0 + c[1] * g1 + c[2] * g2
        v[3 * a + 1] = c[3] * g0 + c[4] * g1 + c[5] * g2
        v[3 * a + 2] = c[6] * g0 + c[7] * g1 + c[8] * g2
    vol = lam_s * w
    cj = lam_s * w * (J - alpha)
    for i in range(12):
        vi = vol * v[i]
        for j in range(12):
            K[i, j] = vi * v[j]
    for a in range(4):
        for b in range(4):
            m = mu * w * gg[a, b]
            cr = cross[4 * a + b]
            u0 = cj * (f[0] * cr[0] + f[1] * cr[1] + f[2] * cr[2])
            u1 = cj * (f[3] * cr[0] + f[4] * cr[1] + f[5] * cr[2])
            u2 = cj * (f[6] * cr[0] + f[7] * cr[1] + f[8] * cr[2])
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


@numba.njit(cache=True)
def hessian_blocks(F, G, W, GG, cross, mu, lam_s, alpha, project, out):
    """Fill out (Z, 12, 12) with the element Hessians at F (Z, 3, 3): exact, or with dP/dF
    projected to positive semi-definite (``project``, :mod:`physcomp.fem.eigensystem`)."""
    ws, lam, modes, v = workspace(), np.empty(9), np.empty((9, 3, 3)), np.empty(12)
    for z in range(F.shape[0]):
        if project:
            projected_hessian(F[z], G[z], W[z], mu, lam_s, alpha, out[z], ws, lam, modes)
        else:
            _element_hessian(_offset(F, z), G[z], W[z], GG[z], cross[z], mu, lam_s, alpha,
                             out[z], v)
    return out


@numba.njit(cache=True)
def scatter_blocks(blocks, slots, nnz):
    """Sum element blocks (Z, 12, 12) into a sparse data array (nnz,) at slots (Z, 144)
    (-1 where an entry is not stored: it couples a fixed DOF, or lies in the other triangle)."""
    data = np.zeros(nnz)
    for z in range(blocks.shape[0]):
        _add_block(data, blocks[z], slots[z])
    return data


@numba.njit(cache=True)
def _add_block(data, K, s):
    """data[s[12 i + j]] += K[i, j] for the stored entries (s >= 0) of one element block."""
    for i in range(12):
        for j in range(12):
            k = s[12 * i + j]
            if k >= 0:
                data[k] += K[i, j]


@numba.njit(cache=True)
def assemble(u, tets, G, W, GG, cross, H0, mu, lam_s, alpha, project, slots, nnz):
    """The sparse data array (nnz,) of the element Hessians at displacements u (N, 3) (exact
    or ``project``-ed), summed at slots (Z, 144) as in :func:`scatter_blocks`, without
    storing the (Z, 12, 12) blocks."""
    data = np.zeros(nnz)
    F = np.empty((3, 3))
    K = np.empty((12, 12))
    ws, lam, modes, v = workspace(), np.empty(9), np.empty((9, 3, 3)), np.empty(12)
    for z in range(tets.shape[0]):
        h = _gradient(u, tets[z], G[z], _offset(H0, z))
        f = (h[0] + 1.0, h[1], h[2], h[3], h[4] + 1.0, h[5], h[6], h[7], h[8] + 1.0)
        if project:
            for k in range(9):
                F[k // 3, k % 3] = f[k]
            projected_hessian(F, G[z], W[z], mu, lam_s, alpha, K, ws, lam, modes)
        else:
            _element_hessian(f, G[z], W[z], GG[z], cross[z], mu, lam_s, alpha, K, v)
        _add_block(data, K, slots[z])
    return data


@numba.njit(cache=True)
def _element_rotations(x, d, tets):
    """Per element: the axial vector (Z, 3) of the skew part of the spatial gradient of a
    step d (N, 3) at positions x (N, 3), and |det Ds| (Z,) as its weight."""
    Z = tets.shape[0]
    omega = np.zeros((Z, 3))
    weight = np.zeros(Z)
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    edges = np.zeros((4, 3))                 # "gradients" that make _gradient the edge matrix
    for a in range(3):
        edges[a + 1, a] = 1.0
    for z in range(Z):
        ds = _gradient(x, tets[z], edges, zero)          # Ds: columns x_a - x_0
        dd = _gradient(d, tets[z], edges, zero)          # the same of the step
        c = _cof(ds)
        det = ds[0] * c[0] + ds[1] * c[1] + ds[2] * c[2]
        if det == 0.0:
            continue
        # grad d = Dd Ds^-1 = Dd cof(Ds)^T / det; only its skew part is needed
        g10 = dd[3] * c[0] + dd[4] * c[1] + dd[5] * c[2]
        g20 = dd[6] * c[0] + dd[7] * c[1] + dd[8] * c[2]
        g01 = dd[0] * c[3] + dd[1] * c[4] + dd[2] * c[5]
        g21 = dd[6] * c[3] + dd[7] * c[4] + dd[8] * c[5]
        g02 = dd[0] * c[6] + dd[1] * c[7] + dd[2] * c[8]
        g12 = dd[3] * c[6] + dd[4] * c[7] + dd[5] * c[8]
        omega[z, 0] = 0.5 * (g21 - g12) / det
        omega[z, 1] = 0.5 * (g02 - g20) / det
        omega[z, 2] = 0.5 * (g10 - g01) / det
        weight[z] = abs(det)
    return omega, weight


@numba.njit(cache=True)
def _to_vertices(values, weight, tets, n_vertices):
    """Weighted mean (N, 3) over the tets of each vertex of per-tet values (Z, 3)."""
    num = np.zeros((n_vertices, 3))
    den = np.zeros(n_vertices)
    for z in range(tets.shape[0]):
        for a in range(4):
            v = tets[z, a]
            den[v] += weight[z]
            for r in range(3):
                num[v, r] += weight[z] * values[z, r]
    for v in range(n_vertices):
        if den[v] > 0:
            for r in range(3):
                num[v, r] /= den[v]
    return num


@numba.njit(cache=True)
def vertex_rotations(x, d, tets, smoothing):
    """The local infinitesimal rotation (N, 3) [rad] of a step d (N, 3) at positions x (N, 3):
    per element the axial vector of skew(grad d), volume-weighted at the vertices, then
    ``smoothing`` passes of vertex -> element (mean of its 4) -> vertex averaging, which gives
    a vertex of a few sliver tets the rotation of its surroundings."""
    omega_e, weight = _element_rotations(x, d, tets)
    n = x.shape[0]
    omega = _to_vertices(omega_e, weight, tets, n)
    for _ in range(smoothing):
        for z in range(tets.shape[0]):
            for r in range(3):
                omega_e[z, r] = 0.25 * (omega[tets[z, 0], r] + omega[tets[z, 1], r]
                                        + omega[tets[z, 2], r] + omega[tets[z, 3], r])
        omega = _to_vertices(omega_e, weight, tets, n)
    return omega


@numba.njit(cache=True)
def _incident(tets, n_vertices):
    """Vertex -> tets incidence as CSR: (indptr (N+1,), tet indices)."""
    ptr = np.zeros(n_vertices + 1, dtype=np.int64)
    for z in range(tets.shape[0]):
        for a in range(4):
            ptr[tets[z, a] + 1] += 1
    for v in range(n_vertices):
        ptr[v + 1] += ptr[v]
    fill = ptr[:-1].copy()
    out = np.empty(ptr[-1], dtype=np.int64)
    for z in range(tets.shape[0]):
        for a in range(4):
            out[fill[tets[z, a]]] = z
            fill[tets[z, a]] += 1
    return ptr, out


@numba.njit(cache=True)
def _pattern_rows(tets, elem_local, n_free):
    """(indptr, indices, col_start, cols) of the free-DOF CSR pattern: per vertex, its
    columns cols[col_start[v]:col_start[v + 1]] (the sorted free DOFs of its tets) shared by
    the rows of its free DOFs (see :func:`sparsity_pattern`)."""
    n_vertices = tets.max() + 1
    vptr, vtets = _incident(tets, n_vertices)
    local = np.full(3 * n_vertices, -1, dtype=np.int64)    # free-DOF index of each DOF
    for z in range(tets.shape[0]):
        for j in range(12):
            local[3 * tets[z, j // 3] + j % 3] = elem_local[z, j]
    indptr = np.zeros(n_free + 1, dtype=np.int64)
    col_start = np.zeros(n_vertices + 1, dtype=np.int64)   # each vertex's columns in cols
    cols = np.empty(12 * len(vtets), dtype=np.int64)
    near = np.empty(4 * (vptr[1:] - vptr[:-1]).max(), dtype=np.int64)
    for v in range(n_vertices):
        n = 0
        for k in range(vptr[v], vptr[v + 1]):
            for a in range(4):
                near[n] = tets[vtets[k], a]
                n += 1
        m = col_start[v]
        for w in np.unique(near[:n]):                       # sorted neighbour vertices
            for c in range(3):
                if local[3 * w + c] >= 0:
                    cols[m] = local[3 * w + c]
                    m += 1
        col_start[v + 1] = m
        for c in range(3):
            if local[3 * v + c] >= 0:
                indptr[local[3 * v + c] + 1] = m - col_start[v]
    for i in range(n_free):
        indptr[i + 1] += indptr[i]
    indices = np.empty(indptr[-1], dtype=np.int64)
    for v in range(n_vertices):
        for c in range(3):
            i = local[3 * v + c]
            if i >= 0:
                indices[indptr[i]:indptr[i + 1]] = cols[col_start[v]:col_start[v + 1]]
    return indptr, indices, col_start, cols


@numba.njit(cache=True)
def _pattern_slots(tets, elem_local, indptr, col_start, cols):
    """The data index (Z, 144) of each element entry (i, j) = 12 i + j in the pattern of
    :func:`_pattern_rows` (-1 where either DOF is fixed)."""
    slots = np.full((tets.shape[0], 144), -1, dtype=np.int64)
    for z in range(tets.shape[0]):
        for a in range(4):
            v = tets[z, a]
            lo0, hi0 = col_start[v], col_start[v + 1]
            for b in range(4):
                first = -1                       # b's first free DOF: its place in v's row
                for c in range(3):
                    if elem_local[z, 3 * b + c] >= 0:
                        first = elem_local[z, 3 * b + c]
                        break
                if first < 0:
                    continue
                lo, hi = lo0, hi0
                while lo < hi:                   # binary search in the sorted columns
                    mid = (lo + hi) // 2
                    if cols[mid] < first:
                        lo = mid + 1
                    else:
                        hi = mid
                p = lo - lo0
                for r in range(3):
                    ri = elem_local[z, 3 * a + r]
                    if ri < 0:
                        continue
                    rank = 0                     # b's free DOFs are consecutive columns
                    for c in range(3):
                        if elem_local[z, 3 * b + c] >= 0:
                            slots[z, 12 * (3 * a + r) + 3 * b + c] = indptr[ri] + p + rank
                            rank += 1
    return slots


@numba.njit(cache=True)
def sparsity_pattern(tets, elem_local, n_free):
    """The free-DOF CSR pattern of the element couplings and where each element entry goes.

    tets (Z, 4); elem_local (Z, 12) the free-DOF index of each element DOF (-1: fixed), free
    DOFs numbered in vertex order.  Returns (indptr (n_free+1,), indices (nnz,) sorted per
    row, slots (Z, 144): the data index of element entry (i, j) = 12 i + j, -1 where either
    DOF is fixed).  Per vertex, the columns are the sorted free DOFs of its tets, shared by
    the rows of its free DOFs: O(Z) work with small sorts, against a sort of all Z * 144
    couplings."""
    indptr, indices, col_start, cols = _pattern_rows(tets, elem_local, n_free)
    return indptr, indices, _pattern_slots(tets, elem_local, indptr, col_start, cols)



#: The loops every Newton solve calls (physcomp.fem.energy, physcomp.fem.steps): what a first
#: run compiles before its first solve (with the eigensystem loops they call).
SOLVE_KERNELS = ("sparsity_pattern", "assemble", "elastic_energy", "element_forces",
                 "vertex_rotations")


def kernels_cached() -> bool:
    """Whether numba's on-disk cache (``cache=True``: ``__pycache__`` beside the source, else
    the user's cache folder) holds a fresh compiled form of every loop of
    :data:`SOLVE_KERNELS`, so that this process loads them instead of compiling them (15-30 s
    of CPU on the first run after an install or a change of this file)."""
    # numba's cache has no public query: a dispatcher's index is empty when missing or stale
    try:
        return all(globals()[name]._cache._cache_file._load_index() for name in SOLVE_KERNELS)
    except (AttributeError, OSError):     # another numba's internals, an unreadable cache
        return True                       # (unknown: say nothing rather than something wrong)
