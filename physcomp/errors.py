"""Exceptions that reach the user as one clear line.

Every error a user can cause (bad file, bad setting, a shape that cannot reach
equilibrium) is a :class:`PhyscompError`; the CLI prints ``str(err)`` and exits
with ``err.exit_code`` instead of a traceback.
"""

from __future__ import annotations


class PhyscompError(Exception):
    """Base class: a user-facing failure with a one-line message."""

    exit_code = 1


class InputError(PhyscompError):
    """A file or argument that cannot be used; the message names it."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ConfigError(PhyscompError):
    """A setting, profile or manifest entry that is invalid."""


class InvalidValue(ConfigError, ValueError):
    """A value given to the library (a setting, an argument, an array) outside what it may
    be.  A ConfigError, so it reaches the user as its one line; also a ValueError, for callers
    that catch bad values by that type."""


class MeshingError(PhyscompError):
    """The tetrahedral mesher failed, crashed or ran out of time."""


class NotConvergedError(PhyscompError):
    """A static solve that did not reach its tolerance (exit code 3)."""

    exit_code = 3


class NotPositiveDefinite(NotConvergedError):
    """A Newton (stiffness) matrix that does not factor as positive definite.

    Raised by :meth:`physcomp.fem.linsolve.SymmetricSolver.factorize` and by the static
    solver's factorization where no fallback applies (an exact factorization was asked for:
    stability tests, adjoint solves).  The library catches it by type where an unstable or
    singular matrix has a meaning (the Newton loop stops with a message, an optimizer rejects
    the trial); should one escape, it is a non-converged solve (exit code 3).
    """
