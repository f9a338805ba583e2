"""Sparse assembly over the free degrees of freedom with a pattern built once per mesh.

Degrees of freedom are numbered 3 v + r (vertex v, coordinate r).  Fixed (Dirichlet) DOFs are
eliminated: the pattern holds only free-free couplings, and vectors are gathered to the free
DOFs.  Building the pattern (compiled: per vertex, the sorted free DOFs of its tets) happens
once; every refill is one pass of a compiled scatter over the stored positions.

The matrix is symmetric, so its CSR arrays are also its CSC arrays, and a Cholesky solver
needs one triangle only: the pattern also keeps the lower triangle in CSC form (the entries
of CSR row j from column j on are CSC column j of the lower triangle), which CHOLMOD takes
as it is, with half the entries to fill.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from physcomp.fem.compiled import scatter_blocks, sparsity_pattern


def element_dofs(tets: np.ndarray) -> np.ndarray:
    """Global DOF indices (Z, 12) of each element's (vertex, coordinate) pairs."""
    return (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 12)


class FreeDofPattern:
    """CSR pattern of the free-DOF stiffness matrix and the maps to fill it.

    tets (Z, 4); free (3N,) bool mask of the DOFs that move.
    """

    def __init__(self, tets: np.ndarray, free: np.ndarray):
        free = np.asarray(free, dtype=bool)
        self.n_dofs = len(free)
        self.free = free
        self.free_dofs = np.flatnonzero(free)
        self.n_free = len(self.free_dofs)
        local = np.full(self.n_dofs, -1, dtype=np.int64)
        local[self.free_dofs] = np.arange(self.n_free)
        self.elem_local = local[element_dofs(tets)]                    # (Z, 12), -1 if fixed
        indptr, indices, self._slots = sparsity_pattern(np.ascontiguousarray(tets, np.int64),
                                                        self.elem_local, self.n_free)
        self.nnz = len(indices)
        # the index type scipy and CHOLMOD use for this size (no conversion at every wrap)
        self._index = np.int32 if self.nnz < 2 ** 31 - 1 else np.int64
        self.indptr = indptr.astype(self._index)
        self.indices = indices.astype(self._index)
        # data index of each diagonal entry (every free DOF has one, from its own element)
        row = np.repeat(np.arange(self.n_free), np.diff(indptr))
        self._diag = np.flatnonzero(indices == row)
        self._lower = self._lower_triangle()
        vkeep = self.elem_local.ravel() >= 0
        self._vkeep = np.flatnonzero(vkeep)
        self._vslot = self.elem_local.ravel()[self._vkeep]

    def matrix(self, Ke: np.ndarray, diagonal: np.ndarray | None = None) -> sp.csr_matrix:
        """The assembled free-DOF matrix (n_free, n_free) of element blocks Ke (Z, 12, 12),
        plus ``diagonal`` (n_free,) if given.  The sparsity pattern is always the same (zeros
        are kept), as the symbolic factorization requires."""
        data = scatter_blocks(np.ascontiguousarray(Ke), self._slots, self.nnz)
        if diagonal is not None:
            data[self._diag] += diagonal
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n_free, self.n_free))

    def _lower_triangle(self) -> dict:
        """Index arrays of the lower triangle in CSC form, and its slots (Z, 144)."""
        row = np.repeat(np.arange(self.n_free), np.diff(self.indptr))
        keep = self.indices >= row                  # CSR row j, columns >= j
        where = np.full(self.nnz, -1, dtype=np.int64)
        where[keep] = np.arange(int(keep.sum()))
        slots = (np.where(self._slots >= 0, where[np.maximum(self._slots, 0)], -1) if self.nnz
                 else np.full_like(self._slots, -1))         # no free DOF: nothing stored
        indptr = np.concatenate([[0], np.cumsum(np.bincount(row[keep], minlength=self.n_free))])
        return {"indptr": indptr.astype(self._index), "indices": self.indices[keep].copy(),
                "slots": slots, "nnz": int(keep.sum()), "diag": where[self._diag]}

    def slots(self, lower: bool = False) -> tuple[np.ndarray, int]:
        """(slots (Z, 144), nnz) of the full matrix, or of its lower triangle: where each
        element-block entry is summed in the data array (-1: not stored)."""
        return ((self._lower["slots"], self._lower["nnz"]) if lower
                else (self._slots, self.nnz))

    def wrap(self, data: np.ndarray, diagonal: np.ndarray | None = None,
             lower: bool = False) -> sp.csc_matrix:
        """The free-DOF matrix (n_free, n_free) of a data array filled at :meth:`slots`
        (+ ``diagonal`` (n_free,), added in place), as CSC: the full symmetric matrix, or its
        lower triangle.  No copy, no conversion."""
        if diagonal is not None:
            data[self._lower["diag"] if lower else self._diag] += diagonal
        if lower:
            return sp.csc_matrix((data, self._lower["indices"], self._lower["indptr"]),
                                 shape=(self.n_free, self.n_free))
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n_free, self.n_free))

    def vector(self, fe: np.ndarray) -> np.ndarray:
        """Element vectors fe (Z, 4, 3) summed into the free DOFs (n_free,)."""
        return np.bincount(self._vslot, weights=fe.reshape(-1)[self._vkeep], minlength=self.n_free)

    def scatter(self, u_free: np.ndarray) -> np.ndarray:
        """A free-DOF vector (n_free,) as a full (N, 3) array with zeros on fixed DOFs."""
        out = np.zeros(self.n_dofs)
        out[self.free_dofs] = u_free
        return out.reshape(-1, 3)


def lumped_masses(tets: np.ndarray, W: np.ndarray, rho: float, n_vertices: int) -> np.ndarray:
    """Vertex masses (N,) [kg]: each tet gives rho W / 4 to each of its vertices."""
    return np.bincount(tets.ravel(), weights=np.repeat(rho * W / 4.0, 4), minlength=n_vertices)
