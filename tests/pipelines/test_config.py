"""Run settings: profiles, resolution profiles, overrides; the real stage adapters on one shape."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physcomp.errors import ConfigError
from physcomp.mesh.tetrahedralize import load_profile
from pipelines.config import PipelineSettings, load_settings, profile_names

REPO = Path(__file__).resolve().parents[2]


def test_profiles_resolve_sections_and_record_their_name():
    assert profile_names() == ["fast", "paper", "accurate"]
    paper = load_settings()
    assert paper.profile == "paper"
    assert paper.tetrahedralize == load_profile("paper")
    assert load_settings("fast").tetrahedralize == load_profile("fast")
    accurate = load_settings("accurate")
    assert accurate.tetrahedralize == load_profile("fine") and accurate.solver.tol == 1e-8
    # Overrides win over the profile; nested sections merge field by field.
    s = load_settings("accurate", {"size_m": 0.5, "solver": {"max_iter": 50},
                                   "tetrahedralize": {"epsilon": 0.004}})
    assert (s.size_m, s.solver.max_iter, s.solver.tol) == (0.5, 50, 1e-8)
    assert s.tetrahedralize.epsilon == 0.004
    assert s.tetrahedralize.edge_length_fac == load_profile("fine").edge_length_fac
    assert load_settings("paper", {"resolution": "fast"}).tetrahedralize == load_profile("fast")
    assert PipelineSettings().size_m == 0.05


@pytest.mark.parametrize("profile, overrides, match", [
    ("turbo", None, "profile 'turbo' is not one of fast, paper, accurate"),
    ("fast", {"solver": {"tol": "small"}}, r"solver\.tol: expected a number"),
    ("fast", {"solvr": {}}, r"unknown setting\(s\) solvr"),
    ("fast", {"size_m": -1.0}, "size_m: expected a positive number"),
])
def test_bad_settings_are_config_errors(profile, overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_settings(profile, overrides)


def test_rotation_is_applied_after_the_up_axis(tmp_path):
    from physcomp.mesh.io import read_surface, write_surface
    from physcomp.mesh.surface import up_rotation
    from pipelines.manifest import Entry
    from pipelines.stages import rotated_input

    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    write_surface(tmp_path / "t.obj", vertices, faces)
    entry = Entry("t", "M", tmp_path / "t.obj", up="y", rotation=(0.0, 0.0, 90.0))
    out = rotated_input(entry, tmp_path)
    rotated, _ = read_surface(out)
    # What the tetrahedralize stage then does (up y -> z) must give turn(z, 90) @ up(y).
    turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    expected = vertices @ (turn @ up_rotation("y")).T
    got = rotated @ up_rotation("y").T
    assert np.allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-6)


def test_set_options_become_nested_overrides():
    from physcomp_cli.common import parse_sets

    got = parse_sets(["solver.tol=1e-8", "solver.max_iter=50", "optimize.refine=false",
                      "size_m=0.5", "solver.linear_solver=scipy"])
    assert got == {"solver": {"tol": 1e-8, "max_iter": 50, "linear_solver": "scipy"},
                   "optimize": {"refine": False}, "size_m": 0.5}
    assert load_settings("fast", got).solver.tol == 1e-8
    with pytest.raises(ConfigError, match="--set 'oops'"):
        parse_sets(["oops"])


@pytest.mark.parametrize("scene_flags, other_flags, entry, sets", [
    ([], [], "", []),
    (["--fix-below", "0.01", "--no-contact"], ["--task", "match", "--max-iter", "7"],
     ", task: match, scene: {fix_below: 0.01, contact: false}", ["optimize.max_iter=7"]),
])
def test_cli_and_run_build_the_same_scene_and_settings(tmp_path, monkeypatch, scene_flags,
                                                       other_flags, entry, sets):
    """`physcomp optimize --profile P` and `physcomp run` of an entry asking for the same
    call optimize_file with equal material, scene, optimize and solver settings (the
    profile's scene included: contact), and `physcomp simulate` simulates that scene."""
    from typer.testing import CliRunner

    import pipelines.optimize
    import pipelines.simulate
    from physcomp.errors import PhyscompError
    from physcomp.mesh.io import write_vtu
    from physcomp.mesh.tetmesh import box_mesh
    from physcomp_cli.app import app

    calls = []

    def capture(tet_path, out, **kwargs):
        calls.append(kwargs)
        raise PhyscompError("captured")

    monkeypatch.setattr(pipelines.optimize, "optimize_file", capture)
    monkeypatch.setattr(pipelines.simulate, "simulate_file", capture)
    write_vtu(tmp_path / "box.vtu", box_mesh())
    # The entry fixes E at the command's default (no material rule: the command takes one E).
    (tmp_path / "m.yaml").write_text("defaults: {profile: fast, material: {E: 5.0e+5}}\n"
                                     "entries:\n"
                                     f"  - {{id: box, method: M, path: box.vtu{entry}}}\n")
    runner = CliRunner()
    box, solver_set = str(tmp_path / "box.vtu"), ["--set", "solver.tol=1e-7"]
    cli = runner.invoke(app, ["optimize", box, "-o", str(tmp_path / "o"), "--profile", "fast",
                              *scene_flags, *other_flags, *solver_set])
    run = runner.invoke(app, ["run", str(tmp_path / "m.yaml"), "-o", str(tmp_path / "r"),
                              "--stages", "tetrahedralize,material,optimize", *solver_set,
                              *[a for s in sets for a in ("--set", s)]])
    sim = runner.invoke(app, ["simulate", box, "-o", str(tmp_path / "s.vtu"), "--profile",
                              "fast", *scene_flags, *solver_set])
    for result in (cli, run, sim):
        assert result.exit_code == 1 and "captured" in result.stderr, result.output
    from_cli, from_run, simulated = calls
    choice = from_run["material"]      # the material stage's choice, its baseline solved
    assert choice.baseline.converged
    from_run["material"] = choice.material
    assert from_cli == from_run | {"target_path": None, "progress": from_cli["progress"]}
    assert from_cli["scene"].contact == (not scene_flags)    # the profile's contact: true
    assert simulated["scene"] == from_cli["scene"] and simulated["solver"] == from_cli["solver"]
    assert from_cli["solver"].tol == 1e-7
    assert from_cli["settings"].max_iter == (7 if sets else load_settings("fast").optimize.max_iter)


@pytest.mark.parametrize("section, name, value, expected", [
    ("solver", "tol", 0.0, "a positive number"),
    ("solver", "max_iter", -1, "an integer >= 0"),
    ("solver", "chord_start", 1.5, "a number in [0, 1]"),
    ("optimize", "max_iter", -1, "an integer >= 0"),
    ("optimize", "eig_floor", 1.0, "a number in (0, 1)"),
    ("optimize", "max_seconds", -1.0, "a positive number (inf: no limit)"),
    ("tetrahedralize", "sheet_probe", 0.0, "a positive number"),
])
def test_settings_refuse_a_value_out_of_range(section, name, value, expected):
    """The settings dataclasses check their ranges themselves (physcomp.settings.check_ranges
    in __post_init__): a value just outside is a ConfigError naming the section and field, at
    profile load and in one shape's settings alike; the defaults pass."""
    import re

    from pipelines.config import shape_settings

    message = rf"{section}.*{name}: expected {re.escape(expected)}, got"
    with pytest.raises(ConfigError, match=message):
        load_settings("fast", {section: {name: value}})
    if section in ("solver", "optimize"):
        with pytest.raises(ConfigError, match=message):
            shape_settings(load_settings("fast"), **{section: {name: value}})


def test_a_nan_setting_is_refused_anywhere():
    with pytest.raises(ConfigError, match=r"scene\.gravity\[2\]: expected a number, got nan"):
        load_settings("fast", {"scene": {"gravity": [0.0, 0.0, float("nan")]}})
