"""Globalization of the Newton iteration: a backtracking line search and the watchdog.

The line search backtracks (Armijo) from a direction's first trial length, then extends an
accepted full step by doubling while the potential keeps falling (thin parts swinging
through large rotations accept longer steps than the quadratic model predicts).

A direction may carry the local rotation of its step (:class:`Direction`): its points then
lie on the rotation-aware path, which turns each vertex's move about its local rotation axis
instead of pushing it along the tangent, and :meth:`LineSearch.first_trial` keeps that path
or the straight one, whichever has the lower potential at the first trial length.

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
    """A Newton iterate: displacements u (N, 3) [m] from the problem's reference positions,
    potential pi [J], free residual r (n_free,) [N]."""

    u: np.ndarray
    pi: float
    r: np.ndarray


@dataclass(frozen=True, eq=False)
class Direction:
    """A search direction: the vertex move ``step`` (N, 3) [m] at unit length, its first trial
    length ``t`` [-], the slope r . d [J] of the potential along it, and optionally the local
    rotation ``omega`` (N, 3) [rad] of the step at each vertex.

    Without ``omega`` the point at length t is u + t step.  With it, each vertex moves as if
    its neighbourhood turned rigidly by the rotation vector t omega about an axis through the
    point p with step = omega x (v - p):  t step -> sin(t theta)/theta step
    + (1 - cos(t theta))/theta^2 omega x step, theta = |omega|.  The path agrees with the
    straight one to first order in t (same slope), is exact for a rigid rotation of the
    step's size, and keeps the length of a rotating part where the straight step
    stretches it.
    """

    step: np.ndarray
    t: float
    slope: float
    omega: np.ndarray | None = None

    def at(self, u: np.ndarray, t: float) -> np.ndarray:
        """The displacements (N, 3) at length t along this direction from u."""
        if self.omega is None:
            return u + t * self.step
        theta = np.sqrt(np.einsum("ij,ij->i", self.omega, self.omega))[:, None]
        small = theta < 1e-6                            # series to keep full precision
        th = np.where(small, 1.0, theta)
        a = np.where(small, t * (1.0 - (t * theta) ** 2 / 6.0), np.sin(t * theta) / th)
        b = np.where(small, t * t * (0.5 - (t * theta) ** 2 / 24.0),
                     (1.0 - np.cos(t * theta)) / th ** 2)
        return u + a * self.step + b * np.cross(self.omega, self.step)

    def straight(self) -> "Direction":
        """The same direction without its rotation (the straight path)."""
        return Direction(self.step, self.t, self.slope)


Point = tuple[np.ndarray, float]
"""A point of the search: displacements (N, 3) [m] and their potential [J]."""


class LineSearch:
    """Backtracking (Armijo) line search on ``potential(x) -> Pi [J]``."""

    def __init__(self, potential: Callable[[np.ndarray], float], settings: SolverSettings):
        self.potential = potential
        self.settings = settings

    def first_trial(self, cur: Iterate, d: Direction) -> tuple[Direction, float]:
        """The path to search along and its potential at the first trial length: a direction
        with a rotation is kept where its point there has a lower potential than the straight
        one's (one more energy evaluation), else it is straightened."""
        pi = self.potential(d.at(cur.u, d.t))
        if d.omega is None:
            return d, pi
        flat = d.straight()
        pi_flat = self.potential(flat.at(cur.u, flat.t))
        return (d, pi) if pi <= pi_flat else (flat, pi_flat)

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
            u_try = d.at(cur.u, t)
            pi_try = self.potential(u_try) if pi_first is None else pi_first
            pi_first = None
            if np.isfinite(pi_try) and (self.armijo(cur, d, t, pi_try) or tiny):
                return t, (u_try, pi_try)
            t *= s.backtrack
        return None

    def _extend(self, cur, d, t, point: Point) -> Point:
        for _ in range(self.settings.max_extend):
            u_ext = d.at(cur.u, 2.0 * t)
            pi_ext = self.potential(u_ext)
            if not (np.isfinite(pi_ext) and pi_ext < point[1]):
                break
            t, point = 2.0 * t, (u_ext, pi_ext)
        return point


class Watchdog:
    """The nonmonotone step rule of one solve (``limit`` relaxed steps in a row; 0: plain
    monotone line search).  ``used`` tells whether any relaxed step was taken."""

    def __init__(self, limit: int):
        self.limit = limit
        self.used = False
        self._base: tuple[Iterate, Direction] | None = None   # the last monotone point
        self._relaxed = 0                                      # relaxed steps since it

    def step(self, cur: Iterate, d: Direction, search: LineSearch,
             pi_first: float | None = None) -> tuple[Iterate, Point | None]:
        """One step along d from cur: (the iterate the step was taken from, which is cur or
        the monotone point the watchdog returned to; the new point, or None when the line
        search failed).  ``pi_first``: the potential at d's first trial, when known."""
        if self.limit > 0:
            u_try = d.at(cur.u, d.t)
            pi_first = search.potential(u_try) if pi_first is None else pi_first
            verdict, base = self._judge(cur, d, pi_first, search.armijo(cur, d, d.t, pi_first))
            if verdict == "accept":
                return cur, (u_try, pi_first)
            if verdict == "return":
                cur, d, pi_first = base[0], base[1], None
        return cur, search(cur, d, pi_first=pi_first)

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
