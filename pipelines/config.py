"""The settings of a whole run: one frozen dataclass holding each stage's section.

Resolution order (later wins): the dataclass defaults (the documented defaults of
each section), the profile of ``configs/profiles.yaml`` (``fast``, ``paper``,
``accurate``), the manifest's ``defaults`` (size_m, camera), then explicit
overrides (the command line).  Every run records the resolved settings
(:func:`physcomp.settings.to_dict`) in ``run.json`` and, through the cache keys,
in each stage record.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

from physcomp.errors import ConfigError
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse.settings import MaterialRuleSettings, OptimizeSettings
from physcomp.mesh.tetrahedralize import TetrahedralizeSettings, load_profile
from physcomp.metrics.settings import EvaluateSettings
from physcomp.settings import config_dir, from_mapping, load_yaml, merge, replace
from pipelines.scenes import scene_with_overrides

#: The profile used when neither the command line nor the manifest names one.
DEFAULT_PROFILE = "paper"


@dataclass(frozen=True)
class PipelineSettings:
    """Everything that determines a run's results, one section per stage."""

    profile: str = DEFAULT_PROFILE
    """Name of the profile these settings were resolved from (recorded, not used)."""
    size_m: float = 0.05
    """Longest side of a shape after normalization [m] (SPEC section 2: 5 cm, the scale of the
    paper's printed objects and of the reference code's examples); entries may override."""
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


def default_resolution() -> str:
    """The mesh-resolution profile (configs/tetrahedralize.yaml) of :data:`DEFAULT_PROFILE`."""
    resolution = (_profiles()[DEFAULT_PROFILE] or {}).get("resolution")
    if not isinstance(resolution, str):
        raise ConfigError(f"{config_dir() / 'profiles.yaml'}: profile {DEFAULT_PROFILE} names "
                          "no resolution")
    return resolution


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


def shape_settings(settings: PipelineSettings, *, scene: Mapping[str, Any] | None = None,
                   optimize: Mapping[str, Any] | None = None,
                   solver: Mapping[str, Any] | None = None,
                   where: str = "settings") -> PipelineSettings:
    """The settings one shape is simulated, optimized and evaluated with: ``settings`` (a
    profile with its overrides) with the shape's own ``scene`` fields (a manifest entry's
    ``scene``; the command line's --fixed, --fix-below, --contact), ``optimize`` fields
    (the entry's task; the command line's --task, --max-iter, ...) and ``solver`` fields
    (the command line's --tol, --linear-solver, ...).

    ``physcomp run`` (:func:`pipelines.stages.entry_settings`) and the commands on one shape
    (``physcomp simulate``, ``optimize``, ``tradeoff``) build their scene, solver and
    optimize settings here, so a profile means the same scene everywhere.  Bad fields
    raise ConfigError naming ``where``.
    """
    return dataclasses.replace(
        settings, scene=scene_with_overrides(settings.scene, scene or {}, f"{where}: scene"),
        optimize=replace(settings.optimize, optimize, f"{where}: optimize"),
        solver=check_solver(replace(settings.solver, solver, f"{where}: solver")))


def check_solver(solver: SolverSettings) -> SolverSettings:
    """``solver`` when its linear solver can run here, else a ConfigError (``cholmod``
    without scikit-sparse installed)."""
    if solver.linear_solver != "auto":   # 'auto' always resolves (scipy's solver is always there)
        from physcomp.fem.linsolve import resolve_backend   # heavy: scipy.sparse, CHOLMOD
        resolve_backend(solver.linear_solver)
    return solver


