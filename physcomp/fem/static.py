"""What a static solve is asked and what it answers: :class:`SolverSettings`, :class:`StaticResult`.

The solve itself: the problem (:mod:`physcomp.fem.problem`), its potential and derivatives
(:mod:`physcomp.fem.energy`) and the Newton iteration (:mod:`physcomp.fem.newton`, whose
:func:`~physcomp.fem.newton.solve_static` is the one-call entry point).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from physcomp.settings import check_ranges

if TYPE_CHECKING:       # light module (the command line's help reads SolverSettings)
    import numpy as np


@dataclass(frozen=True)
class SolverSettings:
    """Newton solver settings."""

    tol: float = 1.0e-6
    """Converged when the free-DOF residual norm < tol * norm of the gravity force [-]."""
    max_iter: int = 200
    """Newton iteration cap."""
    linear_solver: Literal["auto", "cholmod", "scipy"] = "auto"
    """Sparse factorization: CHOLMOD when installed ('auto'), else scipy's SuperLU."""
    blas_threads: int | None = 1
    """BLAS threads during a Newton solve; 1 is fastest for the many small factorizations of
    a Newton loop on few cores (physcomp.fem.linsolve.blas_threads); null: no cap."""
    armijo: float = 1.0e-4
    """Sufficient-decrease constant of the backtracking line search [-]."""
    backtrack: float = 0.5
    """Step shrink factor per backtracking trial [-]."""
    min_step: float = 1.0e-8
    """Smallest line-search step, relative to the first trial step, before the iteration is
    declared stuck [-]."""
    max_extend: int = 4
    """How many times an accepted full step may be doubled while the potential falls."""
    watchdog: int = 2
    """Full Newton steps allowed in a row without the potential falling below that of the
    last monotone point before the solve returns there for a backtracking step; 0 is a
    plain monotone line search."""
    model: Literal["nonlinear", "linear", "auto"] = "nonlinear"
    """Material model: stable Neo-Hookean by Newton ('nonlinear'); linear elasticity about the
    rest state, one factorization ('linear'); or 'auto': linear when its largest strain stays
    below ``linear_strain_limit``, else Newton."""
    linear_strain_limit: float = 1.0e-3
    """Largest principal Green strain [-] of the linear solution for 'auto' to keep it; the
    displacement error of linear elasticity against the nonlinear solve is of the order of
    the strain (tests/fem/test_extremes.py measures it)."""
    max_step_ratio: float = 0.25
    """Largest vertex move of one Newton step, as a fraction of the mesh bounding-box
    diagonal [-]; longer directions are scaled down first (keeps the first steps of soft,
    thin shapes from flinging elements through each other)."""
    tiny_slope: float = 1.0e-10
    """A step whose predicted decrease |r . d| is below this fraction of |Pi| is accepted
    without the sufficient-decrease test [-]: near convergence the change of the potential
    drops below its rounding error, while the full Newton step still converges
    quadratically."""
    psd_shift: float = 1.0e-8
    """Diagonal shift of a PSD-projected Newton matrix that is still singular (a floppy part
    or a mechanism), relative to its largest diagonal entry [-]."""
    soft_strain: float = 0.2
    """A solve that does not converge says the material may be too soft to hold its own
    weight only where its last iterate strains some element by more than this (largest
    principal Green strain) [-]; a stiff material that fails is not called soft."""
    chord_start: float = 0.25
    """Chord steps (Newton steps that reuse the last factorization: physcomp.fem.newton) follow
    an exact Newton step that cut the relative residual to this fraction of the previous one
    or less [-]; 0 disables them."""
    chord_contraction: float = 0.5
    """Chord steps go on while each cuts the residual to this fraction of the previous one or
    less [-]; then the next Newton iteration factorizes anew."""
    rotation_aware: bool = True
    """Newton steps may follow the local rotation of each vertex's neighbourhood instead of
    its tangent (physcomp.fem.linesearch.Direction), where that gives the lower potential at
    the first trial; false: straight steps only.  e547: 11 Newton iterations instead of 22
    (docs/physics.md)."""
    rotation_smoothing: int = 1
    """Passes of vertex -> element -> vertex averaging of the local rotations of a step
    (physcomp.fem.kernels.vertex_rotations) [-]."""

    def __post_init__(self):
        check_ranges(self, {
            "tol": "positive", "max_iter": "int >= 0", "armijo": "(0, 1)",
            "backtrack": "(0, 1)", "min_step": "(0, 1]", "max_extend": "int >= 0",
            "watchdog": "int >= 0", "linear_strain_limit": "positive",
            "max_step_ratio": "positive", "tiny_slope": ">= 0", "psd_shift": "positive",
            "soft_strain": "positive", "chord_start": "[0, 1]", "chord_contraction": "(0, 1)",
            "rotation_smoothing": ">= 0", "blas_threads": "int >= 1"})


@dataclass(frozen=True, eq=False)
class StaticResult:
    """Outcome of a static solve."""

    x: np.ndarray
    """Vertex positions (N, 3) [m] at the last iterate."""
    converged: bool
    iterations: int
    rel_residual: float
    """Final |r_free| / |f_gravity|."""
    residual_history: np.ndarray = field(repr=False)
    """Relative residual at the start and after each Newton iteration and chord step
    (iterations + chord_steps + 1,)."""
    linear_solver: str = ""
    projected_iterations: int = 0
    """Iterations that needed the PSD-projected Hessian."""
    chord_steps: int = 0
    """Steps that reused the last factorization (physcomp.fem.newton); not counted in
    ``iterations``, which counts the Newton iterations (one factorization each)."""
    wall_s: float = 0.0
    message: str = ""
    model: str = "nonlinear"
    """The material model the solution comes from: 'nonlinear' or 'linear'."""
    max_strain: float | None = None
    """Largest principal Green strain [-] of a linear solution, or of the last iterate of a
    solve that did not converge; None for a converged Newton solve."""
    unstable: bool = False
    """The iteration reached an equilibrium that is not stable (the exact Newton matrix there
    is not positive definite: a saddle of the potential); ``converged`` is then False."""
    timings: dict = field(default_factory=dict)
    """Seconds spent in 'assembly' (element Hessians and the sparse fill) and in
    'factorization' (every numeric factorization, the PSD fallbacks included) [s]."""


def max_green_strain(F: np.ndarray) -> float:
    """Largest absolute principal Green strain of deformation gradients F (Z, 3, 3) [-]."""
    import numpy as np  # heavy: numpy (this module stays light for the command line)

    E = 0.5 * (np.swapaxes(F, 1, 2) @ F - np.eye(3))
    return float(np.abs(np.linalg.eigvalsh(E)).max()) if len(F) else 0.0
