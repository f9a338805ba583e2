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
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from physcomp.errors import ConfigError
from physcomp.fem.linsolve import resolve_backend
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse import OptimizeSettings
from physcomp.inverse.material_rule import MaterialRuleSettings
from physcomp.mesh.tetrahedralize import TetrahedralizeSettings, load_profile
from physcomp.metrics.settings import EvaluateSettings
from physcomp.settings import config_dir, from_mapping, load_yaml, merge, replace, to_dict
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
    return check_ranges(settings, f"profile {profile}")


def shape_settings(settings: PipelineSettings, *, scene: Mapping[str, Any] | None = None,
                   optimize: Mapping[str, Any] | None = None,
                   solver: Mapping[str, Any] | None = None,
                   where: str = "settings") -> PipelineSettings:
    """The settings one shape is simulated, optimized and evaluated with: ``settings`` (a
    profile with its overrides) with the shape's own ``scene`` fields (a manifest entry's
    ``scene``; the command line's --fixed, --fix-below, --contact), ``optimize`` fields
    (the entry's task; the command line's --task, --max-iter, ...) and ``solver`` fields
    (the command line's --tol, --linear-solver, ...).

    ``physcomp run`` (:func:`pipelines.run.entry_settings`) and the commands on one shape
    (``physcomp simulate``, ``optimize``, ``tradeoff``) build their scene, solver and
    optimize settings here, so a profile means the same scene everywhere.  Bad fields
    raise ConfigError naming ``where``.
    """
    return check_ranges(dataclasses.replace(
        settings, scene=scene_with_overrides(settings.scene, scene or {}, f"{where}: scene"),
        optimize=replace(settings.optimize, optimize, f"{where}: optimize"),
        solver=check_solver(replace(settings.solver, solver, f"{where}: solver"))), where)


def check_solver(solver: SolverSettings) -> SolverSettings:
    """``solver`` when its linear solver can run here, else a ConfigError (``cholmod``
    without scikit-sparse installed)."""
    resolve_backend(solver.linear_solver)
    return solver


#: The ranges a number may take: description -> test (None passes where a field allows it).
_RANGES = {
    "a positive number": lambda v: 0 < v < math.inf,
    "a positive number (inf: no limit)": lambda v: v > 0,
    "a number >= 0": lambda v: 0 <= v < math.inf,
    "an integer >= 0": lambda v: v >= 0,
    "an integer >= 1": lambda v: v >= 1,
    "a number in (0, 1)": lambda v: 0 < v < 1,
    "a number in (0, 1]": lambda v: 0 < v <= 1,
    "a number in [0, 1]": lambda v: 0 <= v <= 1,
}

#: Numeric settings whose dataclass does not check its range itself yet, with their range
#: (a key of :data:`_RANGES`).  Their natural home is a ``__post_init__`` of
#: physcomp.fem.static.SolverSettings, physcomp.inverse.OptimizeSettings and
#: physcomp.mesh.tetrahedralize.TetrahedralizeSettings; they are checked here, for every
#: profile, --set and command-line option, until those classes take them over.
RANGE_CHECKS: dict[str, dict[str, str]] = {
    "solver": {
        "tol": "a positive number", "max_iter": "an integer >= 1",
        "blas_threads": "an integer >= 1", "armijo": "a number in (0, 1)",
        "backtrack": "a number in (0, 1)", "min_step": "a number in (0, 1]",
        "max_extend": "an integer >= 0", "watchdog": "an integer >= 0",
        "linear_strain_limit": "a positive number", "max_step_ratio": "a positive number",
    },
    "optimize": {
        "max_iter": "an integer >= 0", "max_seconds": "a positive number (inf: no limit)",
        "gd_step": "a positive number", "adam_lr": "a positive number",
        "lbfgs_memory": "an integer >= 1", "first_step": "a positive number",
        "max_step": "a positive number", "trial_newton_cap": "an integer >= 1",
        "w_match": "a number >= 0", "w_stand": "a number >= 0", "w_reg": "a number >= 0",
        "eig_floor": "a number in (0, 1)", "move_tol": "a number >= 0",

        "refine_max_iter": "an integer >= 0", "refine_rms_tol": "a number >= 0",
        "min_volume_ratio": "a number in (0, 1)", "refine_solve_tol": "a positive number",
    },
    "tetrahedralize": {
        "stop_energy": "a positive number", "num_opt_iter": "an integer >= 0",
        "num_threads": "an integer >= 0", "sheet_probe": "a positive number",
    },
}


def check_ranges(settings: PipelineSettings, where: str = "settings") -> PipelineSettings:
    """``settings`` when every number of :data:`RANGE_CHECKS` is in its range and no number
    anywhere is NaN; else a ConfigError naming ``where`` and the field."""
    for section, value in to_dict(settings).items():
        for name, leaf in _leaves(value, section):
            if isinstance(leaf, float) and math.isnan(leaf):
                raise ConfigError(f"{where}: {name}: expected a number, got nan")
    for section, fields in RANGE_CHECKS.items():
        values = getattr(settings, section)
        for name, expected in fields.items():
            value = getattr(values, name)
            if value is not None and not _RANGES[expected](value):
                raise ConfigError(f"{where}: {section}.{name}: expected {expected}, "
                                  f"got {value!r}")
    return settings


def _leaves(value: Any, name: str):
    """(dotted name, value) of every scalar inside a nested dict/list ``value``."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            yield from _leaves(item, f"{name}.{key}")
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _leaves(item, f"{name}[{i}]")
    else:
        yield name, value
