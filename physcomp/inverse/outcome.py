"""What the optimize stage chose and the baseline it compares with."""

from __future__ import annotations

from dataclasses import dataclass, field

from physcomp.errors import NotConvergedError
from physcomp.fem.static import StaticResult
from physcomp.inverse.realize import Realized, Stage, rest_verdicts
from physcomp.inverse.rest_shape import rms
from physcomp.inverse.standing import Candidate, StandingChoice, StandingVerdicts


@dataclass(frozen=True, eq=False)
class Outcome:
    """The chosen result and why: what :func:`physcomp.inverse.summary.summarize` reports."""

    final: Realized
    status: str
    reason: str
    chosen: Candidate | None = None
    """The lever candidate realized (standing tasks)."""
    search: StandingChoice | None = None
    attempts: list = field(default_factory=list)
    """One line per candidate realized and rejected."""
    stage: Stage | None = None
    """The stage ``final`` was realized in where it is not the optimize stage's own: a
    carved body's (:meth:`Stage.carved`)."""

    def where(self, stage: Stage) -> Stage:
        """The stage of ``final``: ``stage``, or the carved body's."""
        return self.stage or stage


class Baseline:
    """The baseline: X_init taken as the rest shape, solved (once, when first asked) under the
    scene built on it, as the evaluate stage solves it."""

    def __init__(self, stage: Stage, given: StaticResult | None):
        self.stage = stage
        self.result = given

    def get(self) -> StaticResult:
        if self.result is None:
            with self.stage.timed("baseline"):
                X = self.stage.mesh.vertices
                problem = self.stage.rule.problem(X)
                self.result = self.stage.rule.solver(problem, budgeted=False).solve(problem, X)
        if not self.result.converged:
            raise NotConvergedError(f"the baseline static solve did not converge "
                                    f"({self.result.message})")
        return self.result

    def holds(self) -> bool:
        """Whether the material holds the shape: the baseline's RMS sag at most
        ``fp_max_sag`` of the size, its solve converged (where it does not, the Fp fallback
        is not tried)."""
        try:
            sag = rms(self.get().x, self.stage.mesh.vertices)
        except NotConvergedError:
            return False
        return sag <= self.stage.settings.fp_max_sag * self.stage.size

    def realized(self) -> Realized:
        x = self.get().x
        return Realized(x, self.stage.mesh.vertices, x, True, "baseline",
                        "the initial shape, unchanged", self.result)

    def verdicts(self) -> StandingVerdicts:
        return rest_verdicts(self.stage, self.stage.mesh.vertices, self.get().x)

    def landing(self):
        """Where X_init comes to rest as the evaluate stage solves it (N, 3) [m]: resting, its
        resting equilibrium (the static shape where it has none); glued, its static shape."""
        x = None if self.stage.scene.glued else self.verdicts().x
        return self.get().x if x is None else x

