"""Settings of the optimize stage (SPEC section 3): one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class OptimizeSettings:
    """Rest-shape optimization settings (SPEC section 3; reference values noted)."""

    task: Literal["match", "stand", "both"] = "both"
    """match: static shape = target; stand: centre of mass over the support; both: weighted sum."""
    optimizer: Literal["lbfgs", "adam", "gd"] = "lbfgs"
    """Fp optimizer: L-BFGS (fewest equilibrium solves), Adam, or plain gradient steps (reference)."""
    max_iter: int = 100
    """Fp iteration budget (reference: 2000 for matching, 1000 for standing)."""
    max_seconds: float = 600.0
    """Wall-time budget of the Fp stage [s]."""
    gd_step: float = 0.2
    """Gradient-descent step on Fp (the reference's value)."""
    adam_lr: float = 1.0e-3
    """Adam learning rate [Fp units per step]."""
    adam_beta1: float = 0.9
    """Adam's decay rate of the gradient's running mean [-] (Kingma and Ba 2015)."""
    adam_beta2: float = 0.999
    """Adam's decay rate of the squared gradient's running mean [-]."""
    adam_eps: float = 1.0e-12
    """Adam's guard against division by zero [units of the gradient]."""
    failed_step_halvings: int = 8
    """Gradient descent and Adam: how many times a step whose static solve fails is halved
    before the optimizer gives up."""
    lbfgs_memory: int = 10
    """L-BFGS history length."""
    lbfgs_armijo: float = 1.0e-4
    """Sufficient-decrease constant of the L-BFGS backtracking line search [-]."""
    lbfgs_max_backtracks: int = 12
    """Step halvings of one L-BFGS line search before the memory is reset (or, from steepest
    descent, the optimizer gives up)."""
    lbfgs_curvature_tol: float = 1.0e-12
    """A step's curvature pair (s, y) is kept only when s.y > this * |s| |y| [-] (keeps the
    inverse-Hessian model positive definite)."""
    first_step: float = 3.0e-2
    """Largest Fp entry change of the first L-BFGS step [-]."""
    max_step: float = 0.05
    """Largest Fp entry change of any L-BFGS step [-] (a trust bound: a quasi-Newton step
    that moves the rest shape far costs a long Newton solve and is usually rejected)."""
    trial_newton_cap: int = 40
    """Newton iterations allowed to the static solve of a proposed Fp; a proposal that needs
    more counts as failed and the step is shortened."""
    w_match: float = 1.0
    """Weight of the matching loss 1/2 ||x - X_target||^2 [1/m^2 scaling of J]."""
    w_stand: float = 1000.0
    """Weight of the standing loss (reference: 1000)."""
    w_reg: float = 1.0e-3
    """Weight of the Fp smoothness ||L6 Fp||^2 (reference: 1e-3)."""
    eig_floor: float = 1.0e-5
    """Lower bound of the Fp eigenvalues after every update (reference: 1e-5)."""
    move_tol: float = 1.0e-7
    """Stop when no static vertex moves more than this between iterations [m] (reference)."""
    stand_safety: float = 0.5
    """The standing term is active until the margin reaches this fraction of the support
    polygon centroid's margin [-] (the support polygon takes the scene's contact_tol)."""
    refine: bool = True
    """Refine the rest positions after the Fp stage (match task, or both once standing)."""
    refine_method: Literal["inverse", "gauss-newton"] = "inverse"
    """Refinement: Newton on the rest positions with the target as the equilibrium (inverse
    statics; Gauss-Newton takes over from its result when it does not converge), or only
    Gauss-Newton steps through forward solves (physcomp.inverse.rest_shape)."""
    refine_max_iter: int = 10
    """Refinement iteration budget (of each method)."""
    refine_max_halvings: int = 8
    """Halvings of a refinement step (from the full step) before the refinement gives up."""
    refine_rms_tol: float = 1.0e-9
    """Refinement stops when the stress-free static shape is this close to the target (RMS) [m]."""
    min_volume_ratio: float = 1.0e-3
    """Refinement never shrinks a rest tet below this fraction of its volume [-]."""
    refine_solve_tol: float = 1.0e-9
    """Relative residual tolerance of the refinement's static solves (tighter than the
    solver's, so the equilibrium error stays below the RMS being driven down) [-]."""
    verify_cold: bool = True
    """Judge the result by a cold static solve of the final rest shape taken stress-free
    (started from the rest shape itself, as `physcomp simulate rest.vtu` does) rather than
    by the warm-started equilibrium of the last iteration."""
