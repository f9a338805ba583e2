"""The settings of a whole run: one frozen dataclass holding each stage's section.

Resolution order (later wins): the dataclass defaults (the documented defaults of
each section), the profile of ``configs/profiles.yaml`` (``fast``, ``paper``,
``accurate``), the manifest's ``defaults`` (size_m, camera), then explicit
overrides (the command line).  Every run records the resolved settings
(:func:`physcomp.settings.to_dict`) in ``run.json`` and, through the cache keys,
in each stage record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from physcomp.errors import ConfigError
from physcomp.metrics.settings import EvaluateSettings
from physcomp.inverse import OptimizeSettings
from physcomp.fem.scene import Scene
from physcomp.settings import config_dir, from_mapping, load_yaml, merge, replace
from physcomp.fem.static import SolverSettings
from physcomp.mesh.tetrahedralize import TetrahedralizeSettings, load_profile

#: The profile used when neither the command line nor the manifest names one.
DEFAULT_PROFILE = "paper"


@dataclass(frozen=True)
class PipelineSettings:
    """Everything that determines a run's results, one section per stage."""

    profile: str = DEFAULT_PROFILE
    """Name of the profile these settings were resolved from (recorded, not used)."""
    size_m: float = 1.0
    """Longest side of a shape after normalization [m] (SPEC section 2); entries may override."""
    tetrahedralize: TetrahedralizeSettings = field(default_factory=TetrahedralizeSettings)
    """Mesh repair and fTetWild settings (physcomp.mesh.tetrahedralize)."""
    solver: SolverSettings = field(default_factory=SolverSettings)
    """Newton static solver (physcomp.fem.static), used by optimize and evaluate."""
    optimize: OptimizeSettings = field(default_factory=OptimizeSettings)
    """Rest-shape optimization (physcomp.inverse)."""
    evaluate: EvaluateSettings = field(default_factory=EvaluateSettings)
    """Metric settings and camera (physcomp.metrics)."""
    scene: Scene = field(default_factory=Scene)
    """Gravity and attachments; manifest entries may override fields."""

    def __post_init__(self):
        if not self.size_m > 0:
            raise ValueError(f"size_m must be positive [m], got {self.size_m}")


def _profiles() -> dict:
    path = config_dir() / "profiles.yaml"
    profiles = load_yaml(path).get("profiles")
    if not isinstance(profiles, Mapping) or not profiles:
        raise ConfigError(f"{path}: expected a non-empty 'profiles' mapping")
    return dict(profiles)


def profile_names() -> list[str]:
    """The profiles of ``configs/profiles.yaml``."""
    return list(_profiles())


def load_settings(profile: str | None = None,
                  overrides: Mapping[str, Any] | None = None) -> PipelineSettings:
    """PipelineSettings of ``profile`` (default :data:`DEFAULT_PROFILE`) with ``overrides``.

    ``overrides`` is a nested mapping of fields, e.g. ``{"size_m": 0.5, "solver":
    {"tol": 1e-8}}``; unknown fields or wrong types raise ConfigError.  The key
    ``resolution`` (in a profile or the overrides) names the resolution profile of
    ``configs/tetrahedralize.yaml`` that the ``tetrahedralize`` section starts from.
    """
    profile = profile or DEFAULT_PROFILE
    profiles = _profiles()
    if profile not in profiles:
        raise ConfigError(f"profile {profile!r} is not one of {', '.join(profiles)} "
                          f"({config_dir() / 'profiles.yaml'})")
    data = merge(profiles[profile] or {}, overrides or {})
    resolution = data.pop("resolution", None)
    if resolution is not None:
        base = load_profile(resolution)
        data["tetrahedralize"] = replace(base, data.get("tetrahedralize"),
                                         f"profile {profile}: tetrahedralize")
    data["profile"] = profile
    return from_mapping(PipelineSettings, data, f"profile {profile}")
