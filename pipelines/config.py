"""The settings of one shape in the file layer: the run's settings (physcomp.profiles) with
a manifest entry's or the command line's overrides, whose scene may name a vertex-list file
(read here, by pipelines.scenes).

The run's settings themselves (:class:`~physcomp.profiles.PipelineSettings`, the profiles,
:func:`~physcomp.profiles.load_settings`) are the library's; they are imported here under the
names the pipeline modules use.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from physcomp.profiles import (DEFAULT_PROFILE, PipelineSettings, check_size,  # noqa: F401
                               check_solver, load_settings, profile_names)
from physcomp.settings import replace
from pipelines.scenes import scene_with_overrides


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
