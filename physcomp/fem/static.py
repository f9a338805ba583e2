"""Static equilibrium under gravity: Newton-Raphson with a line search on the total potential.

Solves f_int(x; R) = f_ext for the free vertices of a tet mesh, where the rest matrices R come
from the mesh (and an optional plastic Fp, R = Fp Dm) and f_ext = m g on lumped masses.  The
total potential Pi(x) = sum_e W_e Psi(F_e) - sum_i m_i g . x_i is minimized: each Newton
direction solves K d = -r with the exact Hessian K (positive definite at almost every iterate,
which keeps quadratic convergence); where K does not factor as positive definite the
element Hessians are projected to positive semi-definite for that iteration (SPEC section 3).
Converged when |r_free| < tol * |f_gravity| (norm over all DOFs).

Globalization is a watchdog (nonmonotone) line search: full Newton steps are taken even when
the potential rises, as long as it falls below that of the last monotone point within
``watchdog`` steps; otherwise the solve returns to that point and takes one backtracking
step.  Thin parts that swing through large rotations need it: the full step moves them along
the tangent and stretches them (the potential jumps up), the next step pulls them back onto
the arc.  On the e547 example this halves the Newton iterations (57 monotone, 22 watchdog).
A solve that took watchdog steps checks that it ended on a stable equilibrium (the exact
matrix factors as positive definite); one that ended on a saddle is solved again with the
monotone search.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from physcomp.fem import kernels
from physcomp.fem.assembly import FreeDofPattern, lumped_masses
from physcomp.fem.contact import GroundContact
from physcomp.fem.elements import (ElementRest, deformation_gradient, element_hessians, project_psd,
                                   rest_data, rest_matrices)
from physcomp.errors import NotPositiveDefinite
from physcomp.fem.linsolve import SymmetricSolver, blas_threads
from physcomp.fem.material import Material, lame
from physcomp.fem.neohookean import stable_params
from physcomp.mesh.tetmesh import TetMesh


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
    the strain (tests/test_extremes.py measures it)."""
    max_step_ratio: float = 0.25
    """Largest vertex move of one Newton step, as a fraction of the mesh bounding-box
    diagonal [-]; longer directions are scaled down first (keeps the first steps of soft,
    thin shapes from flinging elements through each other)."""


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
    """Relative residual before each iteration and at the end (iterations + 1,)."""
    linear_solver: str = ""
    projected_iterations: int = 0
    """Iterations that needed the PSD-projected Hessian."""
    wall_s: float = 0.0
    message: str = ""
    model: str = "nonlinear"
    """The material model the solution comes from: 'nonlinear' or 'linear'."""
    max_strain: float | None = None
    """Largest principal Green strain of a linear solution [-] (None for Newton)."""
    timings: dict = field(default_factory=dict)
    """Seconds spent in 'assembly' (element Hessians and scatter) and 'factorization'."""


class StaticProblem:
    """Everything about one mesh + material + attachment that does not change between solves.

    Holds the free-DOF sparse pattern and the symbolic factorization, so repeated solves
    (Newton iterations, optimization steps, adjoints) reuse them.  ``rest`` may be replaced
    (plastic Fp, rest-shape refinement) without rebuilding the pattern.
    """

    def __init__(self, mesh: TetMesh, material: Material, fixed: np.ndarray,
                 settings: SolverSettings = SolverSettings(), *, gravity=(0.0, 0.0, -9.8),
                 Fp: np.ndarray | None = None, rest_vertices: np.ndarray | None = None,
                 ground: GroundContact | None = None):
        fixed = np.asarray(fixed, dtype=bool)
        if fixed.shape != (mesh.n_vertices,):
            raise ValueError(f"fixed mask must have shape ({mesh.n_vertices},)")
        self.mesh = mesh
        self.material = material
        self.settings = settings
        self.fixed = fixed
        self.gravity = np.asarray(gravity, dtype=np.float64)
        self.ground = ground
        self.mu, self.lam = lame(material)
        self.lam_s, self.alpha = stable_params(self.mu, self.lam)
        self.pattern = FreeDofPattern(mesh.tets, np.repeat(~fixed, 3))
        self.solver = SymmetricSolver(settings.linear_solver)
        self.scale = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))) or 1.0
        self.timings = {"assembly": 0.0, "factorization": 0.0}
        self.set_rest(rest_data(rest_matrices(
            mesh.vertices if rest_vertices is None else rest_vertices, mesh.tets, Fp)))

    def set_rest(self, rest: ElementRest) -> None:
        """Use new element rest data (masses follow the rest volumes)."""
        self.rest = rest
        self.masses = lumped_masses(self.mesh.tets, rest.W, self.material.rho, self.mesh.n_vertices)
        self.f_ext = self.masses[:, None] * self.gravity                   # (N, 3) [N]
        self.f_ext_free = self.f_ext.reshape(-1)[self.pattern.free_dofs]
        self.gravity_norm = float(np.linalg.norm(self.f_ext)) or 1.0

    # -- energy and its derivatives over the free DOFs -------------------------------------
    def _F(self, x):
        return deformation_gradient(x[self.mesh.tets], self.rest.G)

    def potential(self, x: np.ndarray, with_gravity: bool = True) -> float:
        """Total potential Pi(x) [J]: elastic, minus gravity's work, plus contact penalty."""
        e = kernels.elastic_energy(x, self.mesh.tets, self.rest.G, self.rest.W, self.mu,
                                   self.lam_s, self.alpha)
        if self.ground is not None:
            e += self.ground.energy(x)
        return e - float(np.sum(self.f_ext * x)) if with_gravity else e

    def residual(self, x: np.ndarray, with_gravity: bool = True) -> np.ndarray:
        """Free-DOF net force f_int - f_ext (n_free,) [N] (contact forces included)."""
        fe = kernels.element_forces(x, self.mesh.tets, self.rest.G, self.rest.W, self.mu,
                                    self.lam_s, self.alpha, np.empty((self.mesh.n_tets, 4, 3)))
        r = self.pattern.vector(fe)
        if self.ground is not None:
            r += self.ground.gradient(x).reshape(-1)[self.pattern.free_dofs]
        return r - self.f_ext_free if with_gravity else r

    def element_hessians(self, x: np.ndarray) -> np.ndarray:
        return element_hessians(self._F(x), self.rest, self.mu, self.lam)

    def stiffness(self, x: np.ndarray, Ke: np.ndarray | None = None, shift: float = 0.0):
        """The free-DOF Newton matrix at x (element blocks Ke, default the exact Hessians),
        with the contact terms and an optional diagonal ``shift`` [N/m]."""
        d = None
        if self.ground is not None or shift:
            d = np.full(self.pattern.n_free, shift)
            if self.ground is not None:
                d += self.ground.hessian_diagonal(x).reshape(-1)[self.pattern.free_dofs]
        return self.pattern.matrix(self.element_hessians(x) if Ke is None else Ke, d)

    def factorize(self, x: np.ndarray, allow_projection: bool = True) -> bool:
        """Factorize the Newton matrix at x; returns True if the exact Hessian was used.

        Falls back to per-element PSD projection where the exact matrix is not positive
        definite; raises NotPositiveDefinite if even that fails to factor (or, with
        ``allow_projection=False``, if the exact matrix does not).
        """
        t0 = time.perf_counter()
        Ke = self.element_hessians(x)
        A = self.stiffness(x, Ke)
        t1 = time.perf_counter()
        try:
            self.solver.factorize(A)
            return True
        except NotPositiveDefinite:
            if not allow_projection:
                raise
        finally:
            self.timings["assembly"] += t1 - t0
            self.timings["factorization"] += time.perf_counter() - t1
        Kp = project_psd(Ke)
        A = self.stiffness(x, Kp)
        try:
            self.solver.factorize(A)
            return False
        except NotPositiveDefinite:
            pass
        # A floppy part (or a mechanism) leaves the projected matrix singular: regularize.
        A = self.stiffness(x, Kp, shift=1e-8 * float(np.abs(A.diagonal()).max()))
        try:
            self.solver.factorize(A)
        except NotPositiveDefinite:
            raise NotPositiveDefinite("stiffness matrix could not be factorized") from None
        return False

    # -- the Newton loop --------------------------------------------------------------------
    def solve(self, x0: np.ndarray | None = None, *, with_gravity: bool = True,
              tol: float | None = None, max_iter: int | None = None) -> StaticResult:
        """Static equilibrium starting from x0 (N, 3) (default: the mesh vertices).

        Fixed vertices stay where x0 has them.  ``with_gravity=False`` solves f_int = 0 (the
        rest shape of a plastic Fp); its tolerance is then relative to the gravity force all
        the same, so both solves stop at the same force accuracy.
        """
        with blas_threads(self.settings.blas_threads):
            res, unstable = self._newton(x0, with_gravity, tol, max_iter, self.settings.watchdog)
            if not unstable:
                return res
            # Watchdog steps can end on a saddle of the potential (an equilibrium that
            # does not hold): solve again with the monotone search, which descends to a
            # minimum.
            again, _ = self._newton(x0, with_gravity, tol, max_iter, 0)
            return dataclasses.replace(
                again, iterations=res.iterations + again.iterations,
                wall_s=res.wall_s + again.wall_s,
                message=f"{again.message} (monotone search: the watchdog run ended on an "
                        "unstable equilibrium)")

    def _newton(self, x0, with_gravity, tol, max_iter, watchdog) -> tuple[StaticResult, bool]:
        """The Newton loop; returns the result and whether it ended on an unstable
        equilibrium (only tested after watchdog steps)."""
        s = self.settings
        tol = s.tol if tol is None else tol
        max_iter = s.max_iter if max_iter is None else max_iter
        t0 = time.perf_counter()
        self.timings = {"assembly": 0.0, "factorization": 0.0}
        x = np.array(self.mesh.vertices if x0 is None else x0, dtype=np.float64, copy=True)
        r = self.residual(x, with_gravity)
        history = [np.linalg.norm(r) / self.gravity_norm]
        projected = 0
        message = ""
        it = 0
        if not np.all(np.isfinite(r)):
            return self._result(x, False, 0, history, projected, t0,
                                "non-finite forces at the start"), False
        pi = self.potential(x, with_gravity)
        if s.model != "nonlinear" and history[-1] > tol:
            linear = self._linear_solution(x, r, t0, history, with_gravity)
            if linear is not None:
                return linear, False
        base = None      # the last monotone point (x, pi, r, direction) under watchdog steps
        relaxed = 0      # watchdog steps taken since it
        nonmonotone = False  # whether any watchdog step was taken
        while history[-1] > tol:
            if it >= max_iter:
                message = f"no convergence in {max_iter} iterations"
                break
            try:
                projected += not self.factorize(x)
            except NotPositiveDefinite as exc:
                message = str(exc)
                break
            direction = self._direction(r)
            step, alpha, slope = direction
            it += 1
            x_new = None
            if watchdog > 0:
                x_try = x + alpha * step
                pi_try = self.potential(x_try, with_gravity)
                finite = bool(np.isfinite(pi_try))
                if base is None and finite and pi_try <= pi + s.armijo * alpha * slope:
                    # an ordinary full step (extended as the monotone search does)
                    x_new, pi_new = self._line_search(x, step, pi, slope, alpha, with_gravity,
                                                      pi_first=pi_try)
                elif base is not None and finite and pi_try < base[1]:
                    x_new, pi_new, base = x_try, pi_try, None      # the watchdog steps paid off
                elif finite and relaxed < watchdog:
                    if base is None:
                        base, relaxed = (x, pi, r, direction), 0
                    x_new, pi_new, relaxed = x_try, pi_try, relaxed + 1
                    nonmonotone = True
                elif base is not None:
                    # They did not: back to the monotone point for a backtracking step there.
                    (x, pi, r, (step, alpha, slope)), base = base, None
                if base is None:
                    relaxed = 0
            if x_new is None:
                x_new, pi_new = self._line_search(x, step, pi, slope, alpha, with_gravity)
            if x_new is None:
                message = "line search failed to decrease the potential"
                break
            x, pi = x_new, pi_new
            r = self.residual(x, with_gravity)
            history.append(np.linalg.norm(r) / self.gravity_norm)
            if not np.isfinite(history[-1]):
                message = "the solve produced non-finite forces"
                break
        converged = history[-1] <= tol and np.isfinite(history[-1])
        unstable = converged and nonmonotone and not self._stable(x)
        if unstable:
            converged, message = False, "unstable equilibrium (saddle of the potential)"
        elif converged:
            message = f"converged in {it} iterations"
        return self._result(x, converged, it, history, projected, t0, message), unstable

    def _stable(self, x) -> bool:
        """Whether the exact Newton matrix at x is positive definite (a stable equilibrium)."""
        try:
            self.factorize(x, allow_projection=False)
        except NotPositiveDefinite:
            return False
        return True

    def _direction(self, r):
        """Newton step (N, 3) from the current factorization, its first trial length (capped
        at ``max_step_ratio`` of the size) and the slope r . d; steepest descent where the
        direction is not one of descent (numerically indefinite)."""
        s = self.settings
        d = -self.solver.solve(r)
        slope = float(r @ d)
        if slope >= 0:
            d, slope = -r, -float(r @ r)
        step = self.pattern.scatter(d)
        longest = float(np.sqrt((step ** 2).sum(axis=1)).max())
        alpha = min(1.0, s.max_step_ratio * self.scale / longest) if longest > 0 else 1.0
        return step, alpha, slope

    def _line_search(self, x, step, pi, slope, alpha, with_gravity, pi_first=None):
        """Backtracking (Armijo) from ``alpha``; a full step that succeeds is then extended by
        doubling while the potential keeps falling (thin parts swinging through large
        rotations accept longer steps than the quadratic model predicts).  ``pi_first``: the
        potential at the first trial, when already known."""
        s = self.settings
        # Near convergence the potential's change drops below its rounding error; then accept
        # the (quadratically convergent) full step whenever the decrease predicted is tiny.
        tiny = abs(slope) < 1e-10 * max(abs(pi), 1e-300)
        full = alpha
        while alpha >= full * s.min_step:
            x_try = x + alpha * step
            pi_try = self.potential(x_try, with_gravity) if pi_first is None else pi_first
            pi_first = None
            if np.isfinite(pi_try) and (pi_try <= pi + s.armijo * alpha * slope or tiny):
                break
            alpha *= s.backtrack
        else:
            return None, pi
        if alpha == full and not tiny:
            for _ in range(s.max_extend):
                x_ext = x + 2.0 * alpha * step
                pi_ext = self.potential(x_ext, with_gravity)
                if not (np.isfinite(pi_ext) and pi_ext < pi_try):
                    break
                alpha, x_try, pi_try = 2.0 * alpha, x_ext, pi_ext
        return x_try, pi_try

    def _linear_solution(self, x, r, t0, history, with_gravity):
        """Linear elasticity about x (one factorization): the full first Newton step.

        Returned for model 'linear', and for 'auto' when its largest strain stays below the
        limit; None means 'auto' falls back to Newton.
        """
        try:
            self.factorize(x, allow_projection=False)
        except NotPositiveDefinite:
            return None
        x_lin = x + self.pattern.scatter(-self.solver.solve(r))
        strain = max_green_strain(self._F(x_lin))
        if self.settings.model == "auto" and strain > self.settings.linear_strain_limit:
            return None
        res = np.linalg.norm(self.residual(x_lin, with_gravity)) / self.gravity_norm
        return StaticResult(x=x_lin, converged=True, iterations=1, rel_residual=float(res),
                            residual_history=np.array(history + [res]),
                            linear_solver=self.solver.backend, wall_s=time.perf_counter() - t0,
                            message=f"linear elasticity (largest strain {strain:.1e})",
                            model="linear", max_strain=strain, timings=dict(self.timings))

    def _result(self, x, converged, it, history, projected, t0, message):
        return StaticResult(x=x, converged=bool(converged), iterations=it,
                            rel_residual=float(history[-1]), residual_history=np.array(history),
                            linear_solver=self.solver.backend, projected_iterations=projected,
                            wall_s=time.perf_counter() - t0, message=message,
                            timings=dict(self.timings))


def max_green_strain(F: np.ndarray) -> float:
    """Largest absolute principal Green strain of deformation gradients F (Z, 3, 3) [-]."""
    E = 0.5 * (np.swapaxes(F, 1, 2) @ F - np.eye(3))
    return float(np.abs(np.linalg.eigvalsh(E)).max()) if len(F) else 0.0


def solve_static(mesh: TetMesh, material: Material, fixed: np.ndarray,
                 settings: SolverSettings = SolverSettings(), *, Fp: np.ndarray | None = None,
                 x0: np.ndarray | None = None, gravity=(0.0, 0.0, -9.8),
                 ground: GroundContact | None = None) -> StaticResult:
    """Static equilibrium of ``mesh`` (its vertices are the rest shape, or X_init under Fp).

    fixed (N,) bool; Fp (Z, 3, 3) symmetric positive definite or None; x0 (N, 3) warm start;
    ground: penalty ground contact (physcomp.fem.contact) or None.
    A non-converged solve returns converged=False with a message; it never raises for it.
    """
    return StaticProblem(mesh, material, fixed, settings, gravity=gravity, Fp=Fp,
                         ground=ground).solve(x0)
