"""FEM core, the fixed free-DOF sparsity pattern."""

from __future__ import annotations

import numpy as np

from conftest import box_mesh
from fem_cases import RNG


def test_the_fixed_pattern_assembles_what_a_dense_sum_does():
    """The compiled pattern build and refills (full matrix, and the lower triangle that
    CHOLMOD reads) equal a dense sum of the element blocks over the free DOFs, for a DOF
    mask that frees single coordinates of some vertices too."""
    from physcomp.fem.assembly import FreeDofPattern, element_dofs

    mesh = box_mesh(2, 2, 1)
    free = RNG.random(3 * mesh.n_vertices) > 0.3
    pattern = FreeDofPattern(mesh.tets, free)
    A = RNG.standard_normal((mesh.n_tets, 12, 12))
    Ke = A + np.swapaxes(A, 1, 2)
    dense = np.zeros((3 * mesh.n_vertices,) * 2)
    dofs = element_dofs(mesh.tets)
    for z in range(mesh.n_tets):
        dense[np.ix_(dofs[z], dofs[z])] += Ke[z]
    dense = dense[np.ix_(free, free)]
    diagonal = RNG.standard_normal(pattern.n_free)
    np.testing.assert_allclose(pattern.matrix(Ke, diagonal).toarray(), dense + np.diag(diagonal),
                               atol=1e-12)
    from physcomp.fem.kernels import scatter_blocks
    slots, nnz = pattern.slots(lower=True)
    lower = pattern.wrap(scatter_blocks(Ke, slots, nnz), diagonal.copy(), lower=True)
    np.testing.assert_allclose(lower.toarray(), np.tril(dense + np.diag(diagonal)), atol=1e-12)
