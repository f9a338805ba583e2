"""First-order optimizers over a flat parameter vector, each step followed by a projection.

``evaluate(p) -> (J, g)`` computes the objective and its gradient (for the rest-shape problem:
a warm-started static solve plus one adjoint solve); ``project(p) -> p`` enforces feasibility
(the Fp eigenvalue floor).  Each optimizer is a generator that yields after every accepted
step, so the driver owns stopping rules, budgets and the history.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from physcomp.inverse.settings import OptimizeSettings

Evaluate = Callable[[np.ndarray], tuple[float, np.ndarray]]
Project = Callable[[np.ndarray], np.ndarray]


@dataclass
class Step:
    """One accepted iterate: parameters, objective, gradient and evaluations spent so far."""

    p: np.ndarray
    J: float
    g: np.ndarray
    evaluations: int


def _safeguarded(evaluate: Evaluate, project: Project, p: np.ndarray, step: np.ndarray,
                 max_halvings: int):
    """Evaluate P(p + step), halving the step while the objective is not finite (the static
    solve of a proposed rest shape failed), at most ``max_halvings`` times.  Returns
    (p, J, g, evaluations) or None."""
    for n in range(1, max_halvings + 1):
        q = project(p + step)
        J, g = evaluate(q)
        if np.isfinite(J):
            return q, J, g, n
        step = 0.5 * step
    return None


def _first_order(evaluate: Evaluate, project: Project, p: np.ndarray,
                 propose: Callable[[np.ndarray], np.ndarray], max_halvings: int) -> Iterator[Step]:
    """Steps p <- P(p + propose(g)), each safeguarded; ends when even the smallest halving of a
    step fails."""
    J, g = evaluate(p)
    n = 1
    while True:
        out = _safeguarded(evaluate, project, p, propose(g), max_halvings)
        if out is None:
            return
        p, J, g, k = out
        n += k
        yield Step(p, J, g, n)


def gradient_descent(evaluate: Evaluate, project: Project, p: np.ndarray, *, step: float,
                     max_halvings: int) -> Iterator[Step]:
    """Plain projected gradient steps p <- P(p - step * g) (the reference code's optimizer)."""
    return _first_order(evaluate, project, p, lambda g: -step * g, max_halvings)


def adam(evaluate: Evaluate, project: Project, p: np.ndarray, *, lr: float, beta1: float,
         beta2: float, eps: float, max_halvings: int) -> Iterator[Step]:
    """Projected Adam (Kingma and Ba 2015): learning rate ``lr``, moment decay rates beta1,
    beta2 [-], division guard eps."""
    moments = {"m": np.zeros_like(p), "v": np.zeros_like(p), "t": 0}

    def propose(g):
        moments["t"] += 1
        m = moments["m"] = beta1 * moments["m"] + (1 - beta1) * g
        v = moments["v"] = beta2 * moments["v"] + (1 - beta2) * g * g
        mhat, vhat = m / (1 - beta1 ** moments["t"]), v / (1 - beta2 ** moments["t"])
        return -lr * mhat / (np.sqrt(vhat) + eps)

    return _first_order(evaluate, project, p, propose, max_halvings)


def lbfgs(evaluate: Evaluate, project: Project, p: np.ndarray,
          settings: OptimizeSettings) -> Iterator[Step]:
    """Projected L-BFGS with a backtracking line search (``settings``: its ``first_step``,
    ``lbfgs_memory``, ``max_step``, ``lbfgs_armijo``, ``lbfgs_max_backtracks``,
    ``lbfgs_curvature_tol``).

    The first direction is steepest descent scaled so that its largest entry is ``first_step``;
    later ones use the two-loop recursion with the usual s.y / y.y initial scaling, and no
    step changes an entry by more than ``max_step``.  A trial is accepted under the Armijo
    condition (constant ``armijo``); after ``max_backtracks`` halvings the memory is reset,
    as it is when a direction fails to descend; the generator ends when even a steepest-
    descent step finds no decrease.  A pair (s, y) is kept when s.y > curvature_tol |s| |y|.
    """
    first_step, memory, max_step = settings.first_step, settings.lbfgs_memory, settings.max_step
    armijo, max_backtracks = settings.lbfgs_armijo, settings.lbfgs_max_backtracks
    curvature_tol = settings.lbfgs_curvature_tol
    J, g = evaluate(p)
    n = 1
    pairs: deque[tuple[np.ndarray, np.ndarray, float]] = deque(maxlen=memory)
    while True:
        d = _two_loop(g, pairs)
        slope = float(g.ravel() @ d.ravel())
        if not pairs or slope >= 0:
            pairs.clear()
            d = -g
        scale = max(float(np.abs(d).max()), 1e-300)
        t = min(1.0 if pairs else first_step / scale, max_step / scale)
        for _ in range(max_backtracks):
            p_try = project(p + t * d)
            J_try, g_try = evaluate(p_try)
            n += 1
            if np.isfinite(J_try) and J_try <= J + armijo * float(g.ravel() @ (p_try - p).ravel()):
                break
            t *= 0.5
        else:
            if not pairs:
                return
            pairs.clear()  # the quasi-Newton model misled the search: restart from steepest descent
            continue
        s, y = (p_try - p).ravel(), (g_try - g).ravel()
        sy = float(s @ y)
        if sy > curvature_tol * float(np.linalg.norm(s) * np.linalg.norm(y)):
            pairs.append((s, y, 1.0 / sy))
        p, J, g = p_try, J_try, g_try
        yield Step(p, J, g, n)


def _two_loop(g: np.ndarray, pairs) -> np.ndarray:
    q = g.ravel().copy()
    alphas = []
    for s, y, rho in reversed(pairs):
        a = rho * float(s @ q)
        alphas.append(a)
        q -= a * y
    if pairs:
        s, y, _ = pairs[-1]
        q *= float(s @ y) / float(y @ y)
    for (s, y, rho), a in zip(pairs, reversed(alphas)):
        b = rho * float(y @ q)
        q += (a - b) * s
    return -q.reshape(g.shape)


def make_optimizer(settings: OptimizeSettings, evaluate: Evaluate, project: Project, p: np.ndarray) -> Iterator[Step]:
    """The optimizer ``settings.optimizer`` ('gd', 'adam' or 'lbfgs') with its settings,
    started at p."""
    s = settings
    if s.optimizer == "gd":
        return gradient_descent(evaluate, project, p, step=s.gd_step,
                                max_halvings=s.failed_step_halvings)
    if s.optimizer == "adam":
        return adam(evaluate, project, p, lr=s.adam_lr, beta1=s.adam_beta1, beta2=s.adam_beta2,
                    eps=s.adam_eps, max_halvings=s.failed_step_halvings)
    return lbfgs(evaluate, project, p, s)
