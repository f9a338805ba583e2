"""The settings of a whole run: one frozen dataclass holding each stage's section.

Resolution order (later wins): the dataclass defaults (the documented defaults of each
section, which are the default profile's: :data:`DEFAULT_PROFILE` overrides nothing), the
profile of ``configs/profiles.yaml`` (``fast``, ``paper``, ``accurate``), the manifest's
``defaults`` (size_m, camera), then explicit overrides (the command line).  Every run
records the resolved settings (:func:`physcomp.settings.to_dict`) in ``run.json`` and,
through the cache keys, in each stage record.  The library's functions default to the same
values, so a Python caller gets what ``physcomp run`` uses (tests/test_defaults.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from physcomp.errors import ConfigError
from physcomp.fem.scene_settings import Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse.settings import MaterialRuleSettings, OptimizeSettings
from physcomp.mesh.settings import SIZE_M, TetrahedralizeSettings, load_profile
from physcomp.metrics.settings import EvaluateSettings
from physcomp.settings import config_dir, from_mapping, load_yaml, merge, replace

#: The profile used when neither the command line nor the manifest names one.
DEFAULT_PROFILE = "paper"


@dataclass(frozen=True)
class PipelineSettings:
    """Everything that determines a run's results, one section per stage."""

    profile: str = DEFAULT_PROFILE
    """Name of the profile these settings were resolved from (recorded, not used)."""
    size_m: float = SIZE_M
    """Longest side of a shape after normalization [m] (physcomp.mesh.surface.SIZE_M: 5 cm);
    entries may override."""
    tetrahedralize: TetrahedralizeSettings = field(default_factory=TetrahedralizeSettings)
    """Mesh repair and fTetWild settings (physcomp.mesh.tetrahedralize)."""
    solver: SolverSettings = field(default_factory=SolverSettings)
    """Newton static solver (physcomp.fem.static), used by material, optimize and evaluate."""
    material_rule: MaterialRuleSettings = field(default_factory=MaterialRuleSettings)
    """How a shape's E is chosen among a manifest's candidates (the material stage,
    physcomp.inverse.material_rule)."""
    optimize: OptimizeSettings = field(default_factory=OptimizeSettings)
    """Rest-shape optimization (physcomp.inverse)."""
    evaluate: EvaluateSettings = field(default_factory=EvaluateSettings)
    """Metric settings and camera (physcomp.metrics)."""
    scene: Scene = field(default_factory=Scene)
    """Gravity and attachments; manifest entries may override fields."""

    def __post_init__(self):
        check_size(self.size_m)
        if self.optimize.stand.rigid != self.evaluate.rigid:
            raise ConfigError("optimize.stand.rigid and evaluate.rigid differ: the standing "
                              "search judges its candidates by the evaluation's rigid-body "
                              "test, so set both")


def check_size(value: Any, where: str = "size_m") -> float:
    """A normalized size [m] as a float; ConfigError unless it is a positive finite number."""
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not 0 < value < float("inf")):
        raise ConfigError(f"{where}: expected a positive number [m], got {value!r}")
    return float(value)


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
    settings = from_mapping(PipelineSettings, data, f"profile {profile}")
    check_solver(settings.solver)
    return settings


def check_solver(solver: SolverSettings) -> SolverSettings:
    """``solver`` when its linear solver can run here, else a ConfigError (``cholmod``
    without scikit-sparse installed)."""
    if solver.linear_solver != "auto":   # 'auto' always resolves (scipy's solver is always there)
        # heavy (physcomp.fem.linsolve: scipy.sparse, CHOLMOD): imported when used
        from physcomp.fem.linsolve import resolve_backend
        resolve_backend(solver.linear_solver)
    return solver
