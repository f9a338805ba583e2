"""Globalization of the Newton iteration: a backtracking line search and the watchdog.

The line search backtracks (Armijo) from a direction's first trial length, then extends an
accepted full step by doubling while the potential keeps falling (thin parts swinging
through large rotations accept longer steps than the quadratic model predicts).

The watchdog (nonmonotone search) takes full Newton steps even when the potential rises, as
long as it falls below that of the last monotone point within ``watchdog`` steps; otherwise
the solve returns to that point and takes one backtracking step there.  Thin parts that swing
through large rotations need it: the full step moves them along the tangent and stretches
them (the potential jumps up), the next step pulls them back onto the arc.  On the e547
example this halves the Newton iterations (57 monotone, 22 watchdog).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from physcomp.fem.static import SolverSettings


@dataclass(frozen=True, eq=False)
class Iterate:
    """A Newton iterate: positions x (N, 3) [m], potential pi [J], free residual r (n_free,) [N]."""

    x: np.ndarray
    pi: float
    r: np.ndarray


@dataclass(frozen=True, eq=False)
class Direction:
    """A search direction: the vertex move ``step`` (N, 3) [m] at unit length, its first trial
    length ``t`` [-] and the slope r . d [J] of the potential along it."""

    step: np.ndarray
    t: float
    slope: float


Point = tuple[np.ndarray, float]
"""A point of the search: positions (N, 3) [m] and their potential [J]."""


class LineSearch:
    """Backtracking (Armijo) line search on ``potential(x) -> Pi [J]``."""

    def __init__(self, potential: Callable[[np.ndarray], float], settings: SolverSettings):
        self.potential = potential
        self.settings = settings

    def armijo(self, cur: Iterate, d: Direction, t: float, pi_try: float) -> bool:
        """Whether the step of length t along d decreases the potential sufficiently."""
        return pi_try <= cur.pi + self.settings.armijo * t * d.slope

    def __call__(self, cur: Iterate, d: Direction, pi_first: float | None = None) -> Point | None:
        """The accepted point along d from cur, or None when no trial length down to
        ``min_step`` decreases the potential.  ``pi_first``: the potential at the first
        trial, when already known."""
        # Near convergence the potential's change drops below its rounding error; then accept
        # the (quadratically convergent) full step whenever the decrease predicted is tiny.
        tiny = abs(d.slope) < self.settings.tiny_slope * max(abs(cur.pi), 1e-300)
        found = self._backtrack(cur, d, tiny, pi_first)
        if found is None:
            return None
        t, point = found
        if t == d.t and not tiny:
            point = self._extend(cur, d, t, point)
        return point

    def _backtrack(self, cur, d, tiny, pi_first) -> tuple[float, Point] | None:
        s = self.settings
        t = d.t
        while t >= d.t * s.min_step:
            x_try = cur.x + t * d.step
            pi_try = self.potential(x_try) if pi_first is None else pi_first
            pi_first = None
            if np.isfinite(pi_try) and (self.armijo(cur, d, t, pi_try) or tiny):
                return t, (x_try, pi_try)
            t *= s.backtrack
        return None

    def _extend(self, cur, d, t, point: Point) -> Point:
        for _ in range(self.settings.max_extend):
            x_ext = cur.x + 2.0 * t * d.step
            pi_ext = self.potential(x_ext)
            if not (np.isfinite(pi_ext) and pi_ext < point[1]):
                break
            t, point = 2.0 * t, (x_ext, pi_ext)
        return point


class Watchdog:
    """The nonmonotone step rule of one solve (``limit`` relaxed steps in a row; 0: plain
    monotone line search).  ``used`` tells whether any relaxed step was taken."""

    def __init__(self, limit: int):
        self.limit = limit
        self.used = False
        self._base: tuple[Iterate, Direction] | None = None   # the last monotone point
        self._relaxed = 0                                      # relaxed steps since it

    def step(self, cur: Iterate, d: Direction, search: LineSearch) -> tuple[Iterate, Point | None]:
        """One step along d from cur: (the iterate the step was taken from, which is cur or
        the monotone point the watchdog returned to; the new point, or None when the line
        search failed)."""
        if self.limit > 0:
            x_try = cur.x + d.t * d.step
            pi_try = search.potential(x_try)
            verdict, base = self._judge(cur, d, pi_try, search.armijo(cur, d, d.t, pi_try))
            if verdict == "monotone":
                return cur, search(cur, d, pi_first=pi_try)
            if verdict == "accept":
                return cur, (x_try, pi_try)
            if verdict == "return":
                cur, d = base
        return cur, search(cur, d)

    def _judge(self, cur, d, pi_try, armijo_ok) -> tuple[str, tuple[Iterate, Direction] | None]:
        """The decision on the full step: 'monotone' (an ordinary step: search on from it),
        'accept' (take it as it is), 'return' (back to the monotone point, returned with its
        direction) or 'search' (a plain backtracking search from cur)."""
        finite = bool(np.isfinite(pi_try))
        verdict, base = "search", None
        if self._base is None and finite and armijo_ok:
            verdict = "monotone"
        elif self._base is not None and finite and pi_try < self._base[0].pi:
            self._base, verdict = None, "accept"          # the relaxed steps paid off
        elif finite and self._relaxed < self.limit:
            if self._base is None:
                self._base, self._relaxed = (cur, d), 0
            self._relaxed += 1
            self.used, verdict = True, "accept"
        elif self._base is not None:
            # They did not: back to the monotone point for a backtracking step there.
            verdict, base, self._base = "return", self._base, None
        if self._base is None:
            self._relaxed = 0
        return verdict, base
