"""One source of defaults: what a Python caller gets is what ``physcomp run`` uses.

The default profile overrides nothing (it is the settings dataclasses' defaults), and every
library entry point whose parameter has a run setting defaults to that setting."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from physcomp.inverse import OptimizeSettings
from physcomp.inverse.material_rule import MaterialRuleSettings
from physcomp.metrics.settings import EvaluateSettings
from physcomp.profiles import DEFAULT_PROFILE, PipelineSettings, load_settings


def _differences(a, b, where=""):
    """The dotted fields where two settings objects differ."""
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        return [d for f in dataclasses.fields(a)
                for d in _differences(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")]
    return [] if a == b else [f"{where.lstrip('.')}: {a!r} != {b!r}"]


def test_the_default_profile_is_the_dataclass_defaults():
    run = dataclasses.replace(load_settings(DEFAULT_PROFILE), profile=PipelineSettings().profile)
    assert _differences(run, PipelineSettings()) == []
    assert load_settings() == load_settings(DEFAULT_PROFILE)


def test_the_differences_are_found():
    assert _differences(PipelineSettings(), dataclasses.replace(
        PipelineSettings(), scene=Scene(contact=False))) == ["scene.contact: True != False"]


def _entry_points():
    from physcomp import api
    from physcomp.fem.newton import solve_static
    from physcomp.inverse import optimize_rest_shape
    from physcomp.inverse.material_rule import baseline_solve, choose_material
    from physcomp.inverse.scene_rule import SceneRule
    from physcomp.mesh import tetrahedralize as tet
    from physcomp.metrics.evaluation import Conditions, make_target

    return [api.tetrahedralize, api.make_physical, api.evaluate, solve_static,
            optimize_rest_shape, baseline_solve, choose_material, SceneRule, tet.prepare_surface,
            tet.tetrahedralize_surface, tet.prepare_tetmesh, Conditions, make_target]


#: Parameter name -> the run setting it stands for.
RUN_SETTING = {"size_m": lambda s: s.size_m, "scene": lambda s: s.scene,
               "solver": lambda s: s.solver, "optimize": lambda s: s.optimize,
               "material_rule": lambda s: s.material_rule, "evaluate": lambda s: s.evaluate,
               "tetrahedralize": lambda s: s.tetrahedralize}
#: Annotation -> the run setting of parameters typed so (``settings`` of a function).
BY_TYPE = {SolverSettings: "solver", OptimizeSettings: "optimize", Scene: "scene",
           MaterialRuleSettings: "material_rule", EvaluateSettings: "evaluate",
           PipelineSettings: None}


@pytest.mark.parametrize("func", _entry_points(), ids=lambda f: f.__qualname__)
def test_library_defaults_are_the_run_defaults(func):
    run = PipelineSettings()
    wrong = []
    for name, p in inspect.signature(func).parameters.items():
        if p.default is inspect.Parameter.empty or p.default is None:
            continue
        kind = type(p.default)
        if kind in BY_TYPE:
            expected = run if BY_TYPE[kind] is None else RUN_SETTING[BY_TYPE[kind]](run)
        elif name in RUN_SETTING:
            expected = RUN_SETTING[name](run)
        else:
            continue
        if p.default != expected:
            wrong.append(f"{name}={p.default!r} (run: {expected!r})")
    assert not wrong, wrong


def test_the_rigid_body_test_is_set_once():
    """The optimizer's standing search judges candidates by the evaluation's rigid-body test:
    settings where they differ are refused."""
    from physcomp.errors import ConfigError

    with pytest.raises(ConfigError, match="rigid"):
        load_settings(None, {"evaluate": {"rigid": {"duration_s": 9.0}}})
