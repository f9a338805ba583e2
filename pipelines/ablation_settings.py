"""The settings of ``physcomp ablation`` (:mod:`pipelines.ablation`), in a module of their own
so that the command line builds its help from them without importing the pipeline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from physcomp.errors import ConfigError
from physcomp.mesh.settings import UP_ROTATION_ROWS
from physcomp.settings import check_choice
from pipelines.config import DEFAULT_PROFILE, check_size

#: Tasks the ablation runs: both ask for a static shape at the target (match) or at its
#: nearest standing deformation (both); ``stand`` allows sag, so it has no place here.
ABLATION_TASKS = ("match", "both")

def _pascal(E: float) -> str:
    """E [Pa] as the runs' label, short scientific notation to 3 significant digits:
    10000 -> '1e4', 250000 -> '2.5e5'."""
    mantissa, exponent = f"{E:.2e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


@dataclass(frozen=True)
class AblationSettings:
    """The values of E, the task and settings of every run, and the figure."""

    E_values: tuple[float, ...] = (1.0e4, 3.0e4, 1.0e5, 3.0e5, 1.0e6, 1.0e7)
    """Young's moduli of the runs [Pa], drawn in this order (the paper shows six)."""
    task: str = "match"
    """Optimization task of every run: match (the static shape is the target) or both (the
    shape nearest the target that stands)."""
    profile: str = DEFAULT_PROFILE
    """Profile of configs/profiles.yaml: mesh resolution, scene, solver, optimizer, camera."""
    size_m: float | None = None
    """Longest side of the shape after normalization [m]; None: the profile's size_m."""
    up: str = "z"
    """Up axis of the input file (a key of physcomp.mesh.surface.UP_ROTATIONS: x, y, z, -x,
    -y, -z)."""
    overrides: dict = field(default_factory=dict)
    """Settings applied on top of the profile (nested fields of
    physcomp.profiles.PipelineSettings, e.g. {"optimize": {"max_seconds": 60}})."""
    panel_px: int = 320
    """Side of each rendered panel of ablation.png [pixels]."""
    panel_inches: float = 2.6
    """Width of one column of ablation.png [inches]."""
    dpi: int = 120
    """Resolution of ablation.png [dots per inch]."""
    outline_color: str = "tab:red"
    """Matplotlib colour of the target silhouette's outline in every panel."""

    def __post_init__(self):
        values = tuple(self.E_values)
        if not values:
            raise ConfigError("ablation: E_values is empty: give at least one Young's modulus")
        bad = [v for v in values if isinstance(v, bool) or not isinstance(v, (int, float))
               or not 0 < v < math.inf]
        if bad:
            raise ConfigError(f"ablation: E values must be positive finite numbers [Pa], "
                              f"got {bad[0]!r}")
        if len({_pascal(v) for v in values}) != len(values):
            raise ConfigError("ablation: E values repeat (to 3 significant digits): give each "
                              "Young's modulus once")
        check_choice(self.task, ABLATION_TASKS, "ablation: task")
        check_choice(self.up, UP_ROTATION_ROWS, "ablation: up")
        if self.size_m is not None:
            check_size(self.size_m, "ablation: size_m")
        if not (self.panel_px >= 16 and self.panel_inches > 0 and self.dpi > 0):
            raise ConfigError("ablation: panel_px must be >= 16, panel_inches and dpi > 0")
