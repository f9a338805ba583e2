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
                 max_halvings: int = 8):
    """Evaluate P(p + step), halving the step while the objective is not finite (the static
    solve of a proposed rest shape failed).  Returns (p, J, g, evaluations) or None."""
    for n in range(1, max_halvings + 1):
        q = project(p + step)
        J, g = evaluate(q)
        if np.isfinite(J):
            return q, J, g, n
        step = 0.5 * step
    return None


def gradient_descent(evaluate: Evaluate, project: Project, p: np.ndarray, step: float) -> Iterator[Step]:
    """Plain projected gradient steps p <- P(p - step * g) (the reference code's optimizer)."""
    J, g = evaluate(p)
    n = 1
    while True:
        out = _safeguarded(evaluate, project, p, -step * g)
        if out is None:
            return
        p, J, g, k = out
        n += k
        yield Step(p, J, g, n)


def adam(evaluate: Evaluate, project: Project, p: np.ndarray, lr: float,
         beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-12) -> Iterator[Step]:
    """Projected Adam (Kingma and Ba 2015)."""
    J, g = evaluate(p)
    m = np.zeros_like(p)
    v = np.zeros_like(p)
    n = 1
    t = 0
    while True:
        t += 1
        m = beta1 * m + (1 - beta1) * g
        v = beta2 * v + (1 - beta2) * g * g
        mhat, vhat = m / (1 - beta1 ** t), v / (1 - beta2 ** t)
        out = _safeguarded(evaluate, project, p, -lr * mhat / (np.sqrt(vhat) + eps))
        if out is None:
            return
        p, J, g, k = out
        n += k
        yield Step(p, J, g, n)


def lbfgs(evaluate: Evaluate, project: Project, p: np.ndarray, first_step: float,
          memory: int = 10, armijo: float = 1e-4, max_backtracks: int = 12,
          max_step: float = np.inf) -> Iterator[Step]:
    """Projected L-BFGS with a backtracking line search.

    The first direction is steepest descent scaled so that its largest entry is ``first_step``;
    later ones use the two-loop recursion with the usual s.y / y.y initial scaling, and no
    step changes an entry by more than ``max_step``.  A direction that fails to descend, or
    whose line search fails, resets the memory; the generator ends when even a steepest-
    descent step finds no decrease.
    """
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
        alpha = min(1.0 if pairs else first_step / scale, max_step / scale)
        for _ in range(max_backtracks):
            p_try = project(p + alpha * d)
            J_try, g_try = evaluate(p_try)
            n += 1
            if np.isfinite(J_try) and J_try <= J + armijo * float(g.ravel() @ (p_try - p).ravel()):
                break
            alpha *= 0.5
        else:
            if not pairs:
                return
            pairs.clear()  # the quasi-Newton model misled the search: restart from steepest descent
            continue
        s, y = (p_try - p).ravel(), (g_try - g).ravel()
        sy = float(s @ y)
        if sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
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


OPTIMIZERS = {"gd": gradient_descent, "adam": adam, "lbfgs": lbfgs}
