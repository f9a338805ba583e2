"""The settings of ``physcomp tradeoff`` (:mod:`pipelines.tradeoff`), in a module of their own
so that the command line builds its help from them without importing the pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field

from physcomp.errors import ConfigError
from physcomp.mesh.settings import PROFILES
from physcomp.settings import check_choice
from pipelines.config import DEFAULT_PROFILE, profile_names
from pipelines.manifest import TASKS

#: The knobs a grid varies (see :func:`_knob_overrides` for the setting each one sets).
KNOBS = ("resolution", "tol", "iterations")

@dataclass(frozen=True)
class TradeoffSettings:
    """The grid of settings and how errors are measured."""

    base_profile: str = DEFAULT_PROFILE
    """Profile whose settings each knob varies around (configs/profiles.yaml)."""
    reference_profile: str = "accurate"
    """Profile the reference starts from before every knob is set to its finest value."""
    profiles: tuple[str, ...] = field(default_factory=lambda: tuple(profile_names()))
    """Named profiles run as grid points (default: every profile of configs/profiles.yaml)."""
    knobs: tuple[str, ...] = KNOBS
    """Knobs varied one at a time around base_profile."""
    resolutions: tuple[str, ...] = PROFILES
    """Values of the resolution knob, coarse to fine (configs/tetrahedralize.yaml)."""
    tols: tuple[float, ...] = (1e-4, 1e-6, 1e-8)
    """Values of the Newton tolerance knob (relative to the gravity force) [-]."""
    iterations: tuple[int, ...] = (5, 20, 100)
    """Values of the Fp optimization budget knob (optimize.max_iter)."""
    task: str = "match"
    """Optimization task of every grid point (match: opt_rms_m is its loss)."""
    surface_samples: int = 20_000
    """Area-uniform sample points per surface for the static shape distance."""
    seed: int = 0
    """Seed of the surface sampling."""
    overrides: dict = field(default_factory=dict)
    """Settings applied to every grid point, the reference included, before its knob (nested
    fields of physcomp.profiles.PipelineSettings, e.g. {"optimize": {"max_seconds": 60}})."""

    def __post_init__(self):
        unknown = sorted(set(self.knobs) - set(KNOBS))
        if unknown:
            raise ConfigError(f"tradeoff: unknown knob(s) {', '.join(unknown)} "
                              f"(known: {', '.join(KNOBS)})")
        values = {"resolution": self.resolutions, "tol": self.tols, "iterations": self.iterations}
        for knob in self.knobs:
            if not values[knob]:
                raise ConfigError(f"tradeoff: knob {knob} has no values")
        if any(t <= 0 for t in self.tols) or any(i < 0 for i in self.iterations):
            raise ConfigError("tradeoff: tol values must be > 0 and iterations >= 0")
        check_choice(self.task, TASKS, "tradeoff: task")
