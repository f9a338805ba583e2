"""Manifest loading: resolved entries, and every problem reported with file and entry."""

from __future__ import annotations

from pathlib import Path

import pytest

from physcomp.errors import ConfigError
from physcomp.fem.material import Material
from pipelines.manifest import load_manifest


def write(folder: Path, text: str) -> Path:
    path = folder / "manifest.yaml"
    path.write_text(text)
    return path


def test_valid_manifest_resolves_paths_defaults_and_overrides(tmp_path):
    path = write(tmp_path, """
defaults:
  material: {E: 1.0e+5, nu: 0.4, rho: 900}
  size_m: 0.5
  task: match
  up: y
  scene: {fix_below: 0.01}
  camera: {margin: 0.2}
entries:
  - id: bunny_triposr
    method: TripoSR
    path: meshes/bunny.obj
    image: images/bunny.png
  - id: plant.lgm
    method: LGM
    path: ../elsewhere/plant.veg
    up: z
    rotation: [0, 0, 90]
    material: {E: 5.0e+4}
    task: stand
    size_m: 0.025
    scene: {fixed_vertices: fixed.txt}
""")
    m = load_manifest(path)
    assert m.path == path.resolve()
    a, b = m.entries
    assert (a.id, a.method, a.index) == ("bunny_triposr", "TripoSR", 0)
    assert a.path == (tmp_path / "meshes/bunny.obj").resolve()
    assert a.image == (tmp_path / "images/bunny.png").resolve()
    assert (a.up, a.task, a.size_m, a.rotation) == ("y", "match", 0.5, None)
    assert a.material == Material(E=1e5, nu=0.4, rho=900, name="custom")
    assert a.scene == {"fix_below": 0.01, "kind": "glued"}
    assert b.path == (tmp_path.parent / "elsewhere/plant.veg").resolve()
    assert b.image is None
    assert (b.up, b.task, b.size_m, b.rotation) == ("z", "stand", 0.025, (0.0, 0.0, 90.0))
    # A material override changes only the fields it names.
    assert (b.material.E, b.material.nu, b.material.rho) == (5e4, 0.4, 900)
    assert b.scene == {"fix_below": 0.01, "kind": "glued",
                       "fixed_vertices": str((tmp_path / "fixed.txt").resolve())}
    assert m.settings_overrides == {"size_m": 0.5, "evaluate": {"camera": {"margin": 0.2}}}


def test_minimal_manifest_takes_the_spec_defaults(tmp_path):
    m = load_manifest(write(tmp_path, "entries:\n  - {id: a, method: M, path: a.obj}\n"))
    (e,) = m.entries
    assert (e.up, e.task, e.size_m, e.material, e.scene) == ("z", "both", None, Material(), {})
    assert e.E_candidates == (5e4, 5e5)     # SPEC section 2: E chosen per shape by the rule
    assert m.profile is None and m.settings_overrides == {}


def test_material_candidates_a_single_E_or_a_preset(tmp_path):
    """A list of E gives the rule's candidates; one E or a preset fixes E; an override
    without E keeps the candidates or the fixed E it inherits."""
    m = load_manifest(write(tmp_path, """
defaults:
  material: {E: [5.0e+5, 1.0e+4, 5.0e+5], nu: 0.4}
entries:
  - {id: a, method: M, path: a.obj}
  - {id: b, method: M, path: b.obj, material: {rho: 900}}
  - {id: c, method: M, path: c.obj, material: {E: 2.0e+5}}
  - {id: d, method: M, path: d.obj, material: rubber}
  - {id: e, method: M, path: e.obj, material: {E: [3.0e+4]}}
"""))
    a, b, c, d, e = m.entries
    assert a.E_candidates == (1e4, 5e5) and (a.material.nu, a.material.E) == (0.4, 5e5)
    assert b.E_candidates == (1e4, 5e5) and (b.material.nu, b.material.rho) == (0.4, 900)
    assert c.E_candidates == () and (c.material.E, c.material.nu) == (2e5, 0.4)
    assert d.E_candidates == () and d.material.name == "rubber"
    assert e.E_candidates == (3e4,)
    fixed = load_manifest(write(tmp_path, "defaults:\n  material: {E: 5.0e+5}\nentries:\n"
                                "  - {id: a, method: M, path: a.obj, material: {nu: 0.3}}\n"))
    assert fixed.entries[0].E_candidates == () and fixed.entries[0].material.E == 5e5


@pytest.mark.parametrize("bad", ["[]", "[5.0e+4, -1]", "[true]", "[a]"])
def test_bad_material_candidates_are_one_problem(tmp_path, bad):
    with pytest.raises(ConfigError, match=r"entry #0 \(a\): material: E: expected a positive"):
        load_manifest(write(tmp_path, f"entries:\n  - {{id: a, method: M, path: a.obj, "
                                      f"material: {{E: {bad}}}}}\n"))


def test_a_missing_mesh_is_not_a_manifest_error(tmp_path):
    # It fails alone when it runs (tests/pipelines/test_run.py), the rest of the batch goes on.
    m = load_manifest(write(tmp_path, "entries:\n  - {id: a, method: M, path: nowhere.obj}\n"))
    assert not m.entries[0].path.exists()


def test_every_problem_is_reported_at_once_with_file_and_entry(tmp_path):
    path = write(tmp_path, """
defaults:
  task: jump
  colour: red
entries:
  - {id: a, method: M, path: a.obj}
  - {id: a, method: M, path: b.obj}
  - {id: "bad id", method: M, path: c.obj, material: {E: -1}}
  - {method: M, path: d.obj, up: w, rotation: [1, 2]}
  - {id: e, path: e.obj, material: unobtainium, scene: {fix_above: 1}, size_m: 0}
  - 5
""")
    with pytest.raises(ConfigError) as info:
        load_manifest(path)
    message = str(info.value)
    assert message.startswith(f"{path.resolve()}: 13 problems:")
    expected = [
        "defaults: unknown key 'colour'",
        "defaults: task: 'jump' is not one of match, stand, both",
        "entry #1 (a): duplicate id (also entry #0)",
        "entry #2 (bad id): id: use only letters",
        "entry #2 (bad id): material: E must be a positive",
        "entry #3: id: required",
        "entry #3: up: 'w' is not one of",
        "entry #3: rotation: expected 3 Euler angles",
        "entry #4 (e): method: required",
        "entry #4 (e): unknown material preset 'unobtainium'",
        "entry #4 (e): scene: unknown setting(s) fix_above",
        "entry #4 (e): size_m: expected a positive number",
    ]
    for line in expected:
        assert f"  - {line}" in message, line
    assert "entry #5: expected a mapping" in message


@pytest.mark.parametrize("text, problem", [
    ("entries: []\n", "entries: expected a non-empty list"),
    ("entries:\n  - {id: a, method: M, path: a.obj}\nextra: 1\n", "unknown top-level key 'extra'"),
    ("defaults: [1]\nentries:\n  - {id: a, method: M, path: a.obj}\n", "defaults: expected a mapping"),
    ("entries: [\n", "not valid YAML"),
])
def test_single_problems_name_the_file(tmp_path, text, problem):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=problem) as info:
        load_manifest(path)
    assert str(info.value).startswith(str(path.resolve()))


def test_unknown_profile_is_reported(tmp_path):
    pytest.importorskip("pipelines.config")
    path = write(tmp_path, "defaults: {profile: turbo}\nentries:\n  - {id: a, method: M, path: a}\n")
    with pytest.raises(ConfigError, match=r"defaults: profile: 'turbo' is not one of fast, paper"):
        load_manifest(path)


def test_entry_views_are_presets_or_angles_and_bad_ones_name_the_entry(tmp_path):
    from physcomp.metrics.view import View

    m = load_manifest(write(tmp_path, """
entries:
  - {id: a, method: TripoSR, path: a.obj, image: a.png, view: triposr}
  - {id: b, method: M, path: b.obj, view: {azimuth_deg: 30, elevation_deg: 10, distance: 2.5}}
  - {id: c, method: M, path: c.obj, image: c.png}
"""))
    a, b, c = m.entries
    assert a.view == View(90.0, 0.0, 1.9)
    assert b.view == View(30.0, 10.0, 2.5)
    assert c.view is None  # searched from its picture at evaluation
    path = write(tmp_path, """
entries:
  - {id: a, method: M, path: a.obj, view: sideways}
  - {id: b, method: M, path: b.obj, view: {azimuth_deg: 0, elevation_deg: 0, distance: 0.2}}
""")
    with pytest.raises(ConfigError) as info:
        load_manifest(path)
    assert "entry #0 (a): unknown view preset 'sideways'" in str(info.value)
    assert "entry #1 (b): view: distance must be at least 1" in str(info.value)
