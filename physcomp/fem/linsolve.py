"""Sparse symmetric solves: CHOLMOD (scikit-sparse) when installed, scipy otherwise.

The symbolic analysis (fill-reducing ordering) is done once per sparsity pattern and reused
for every numeric factorization of the Newton loop and for the adjoint solves.  CHOLMOD reads
the lower triangle of a CSC matrix (scikit-sparse passes it with stype -1), so it is given
just that triangle, filled in place, and factorizes it supernodally: measured on the e547
Newton matrix (12,135 DOFs, 389k nonzeros; 120 Mflop, 0.95M entries in L) a numeric
factorization takes 27.5 ms, the same as the bare CHOLMOD call on a prepared matrix, with
AMD, METIS or nested-dissection orderings within 1 ms of each other and the simplicial
mode at 45 ms.
"""

from __future__ import annotations

import contextlib

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from physcomp.errors import ConfigError, NotPositiveDefinite

try:  # optional: ~10x faster factorization on large meshes
    from sksparse import cholmod as _cholmod
except ImportError:  # pragma: no cover - depends on the installation
    _cholmod = None


def available_backends() -> list[str]:
    """Backends usable here, best first."""
    return (["cholmod"] if _cholmod is not None else []) + ["scipy"]


def resolve_backend(name: str) -> str:
    """'auto' -> the best available backend; an explicit name must be available (else a
    one-line ConfigError)."""
    if name == "auto":
        return available_backends()[0]
    if name not in available_backends():
        hint = " (it needs scikit-sparse: pip install scikit-sparse)" if name == "cholmod" else ""
        raise ConfigError(f"linear solver {name!r} is not available here{hint}; available: "
                          f"{', '.join(available_backends())}, or 'auto'")
    return name


class SymmetricSolver:
    """Factorize-and-solve for a fixed sparsity pattern: the symbolic analysis is made on the
    first factorization and reused; ``factorize`` raises NotPositiveDefinite."""

    def __init__(self, backend: str = "auto"):
        self.backend = resolve_backend(backend)
        self._symbolic = None
        self._lu = None

    @property
    def lower(self) -> bool:
        """Whether the lower triangle of the matrix (CSC) is all ``factorize`` reads."""
        return self.backend == "cholmod"

    def factorize(self, A: sp.spmatrix) -> None:
        """Numeric factorization of the symmetric matrix A (the full matrix; for CHOLMOD its
        lower triangle suffices, :attr:`lower`); raises NotPositiveDefinite when A is not
        positive definite (the last good factorization is then not kept)."""
        if not sp.isspmatrix_csc(A):
            A = sp.csc_matrix(A)
        if self.backend == "cholmod":
            try:
                if self._symbolic is None:
                    self._symbolic = _cholmod.analyze(A, mode="supernodal")
                self._symbolic.cholesky_inplace(A)
            except _cholmod.CholmodNotPositiveDefiniteError:
                raise NotPositiveDefinite("stiffness matrix is not positive definite") from None
            return
        # heavy (scipy.sparse.linalg, about 0.1 s to import): the scipy backend's alone
        import scipy.sparse.linalg as spla

        self._lu = None
        try:
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        except RuntimeError:  # scipy's SuperLU: "Factor is exactly singular"
            raise NotPositiveDefinite("stiffness matrix is singular") from None
        if not np.all(lu.U.diagonal() > 0):
            raise NotPositiveDefinite("stiffness matrix is not positive definite")
        self._lu = lu

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with A x = b for the last factorized A."""
        if self.backend == "cholmod":
            return self._symbolic(b)
        return self._lu.solve(b)


def blas_threads(n: int | None):
    """Context capping the BLAS threads (None: no cap).

    Measured on the e547 Newton loop (12k DOFs, 2 cores): with 2 OpenBLAS threads each
    CHOLMOD factorization took 99 ms (median) against 32 ms with 1, because the threads are
    woken for every one of the many small factorizations.  The cap is set once around a whole
    loop: switching it per call costs more than it saves.
    """
    return contextlib.nullcontext() if n is None else threadpool_limits(limits=n, user_api="blas")
