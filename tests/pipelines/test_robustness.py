"""The failures of the QA pass of issue 22, each reproduced: one clear line, or the documented
behaviour, never a traceback.

1. a shape wholly within the fixed band (nothing free) is one line, in ``simulate`` and as
   the material stage's error in ``run``;
2. nothing under the run folder is written through a symbolic link leading outside it;
3. an inherited address-space limit (``ulimit -v``) does not break the mesher;
4. a target picture beyond the pixel limit (a decompression bomb) is one line before its
   pixels are decoded, and a large one is read reduced;
6. the messages: a binary file named .obj, the zero-volume advice, an absurd size_m
   (warned before the work), the stiffest candidate's grammar, "1 picture";
7. SIGINT, SIGTERM and an error that ends a run (a full disk) are written to run.log, and
   the run resumes;
8. the mesher reports each attempt, and a warning line when it falls back to fTetWild;
10. a stiff 1 mm shape on the ground converges, and the self-weight displacement grows as
    the size squared from 1 mm to 1 m.

(5, the cache of a repaired stage, is tests/pipelines/test_robust_cache.py; 9 is
tests/pipelines/test_determinism.py.)
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from physcomp.errors import ConfigError, InputError, MeshingError
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene, build_constraints
from physcomp.mesh.io import read_surface, read_tetmesh, write_surface, write_vtu
from physcomp.mesh.tetmesh import TetMesh, box_mesh
from physcomp_cli.app import app
from pipeline_standins import (STAGES as STANDINS, StandinSettings, reaped, standin_process,
                               terminate, wait_for, write_dataset)
from pipelines.manifest import load_manifest
from pipelines.runner import CACHED, RunOptions, run_manifest, run_settings
from pipelines.stages import STAGES

ROOT = Path(__file__).resolve().parents[2]


def _one_line_error(result, *needles):
    """The CLI result failed with exactly one line on stderr holding every needle."""
    lines = result.stderr.strip().splitlines()
    assert result.exit_code != 0 and len(lines) == 1, result.output
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


# --- 1. nothing free -------------------------------------------------------------------------

def test_a_scene_that_fixes_every_vertex_is_one_line(tmp_path):
    flat = box_mesh(3, 3, 1, size=(0.04, 0.04, 0.004))       # 4 mm tall: all in the 5 mm band
    with pytest.raises(ConfigError, match="every vertex is fixed"):
        build_constraints(flat, Scene(kind="glued", fix_below=5e-3, contact=True), 5e4, "flat")
    everything = Scene(fix_below=None, fixed_vertices=tuple(range(flat.n_vertices)))
    with pytest.raises(ConfigError, match="nothing is free to move"):
        build_constraints(flat, everything, 5e4, "flat")
    write_vtu(tmp_path / "s4.vtu", flat)
    result = _cli("simulate", tmp_path / "s4.vtu", "-o", tmp_path / "r.vtu", "--E", "5e4",
                  "--fix-below", "0.005")
    _one_line_error(result, "s4.vtu", "every vertex is fixed", "--fix-below")


def test_in_a_run_such_a_shape_fails_its_entry_with_that_line(tmp_path):
    write_vtu(tmp_path / "s4.vtu", box_mesh(3, 3, 1, size=(0.04, 0.04, 0.004)))
    (tmp_path / "m.yaml").write_text(
        "defaults: {size_m: 0.04, material: {E: 5.0e+4}, scene: {kind: glued}}\n"
        "entries:\n  - {id: s4, method: A, path: s4.vtu}\n")
    manifest = load_manifest(tmp_path / "m.yaml")
    summary = run_manifest(manifest, tmp_path / "out", run_settings(manifest),
                           RunOptions(report=False), stages=STAGES[:2])
    outcome = summary.outcomes[0]
    assert outcome.stages["material"] == "failed"
    assert "every vertex is fixed" in outcome.errors["material"]
    assert "UFuncTypeError" not in outcome.errors["material"] and not outcome.tracebacks.get(
        "material")


# --- 2. symbolic links out of the run folder -------------------------------------------------

@pytest.mark.parametrize("link", ["run.log", "entries/s0", "entries", "images"])
def test_a_link_leading_outside_the_run_folder_is_refused(tmp_path, link):
    manifest = load_manifest(write_dataset(tmp_path / "data", n=2))
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    target = elsewhere / "target"
    if link == "run.log":
        target.write_text("someone else's file\n")
    else:
        target.mkdir()
    (out / link).parent.mkdir(parents=True, exist_ok=True)
    (out / link).symlink_to(target)
    with pytest.raises(InputError, match="symbolic link .* leading outside the run folder"):
        run_manifest(manifest, out, StandinSettings(), stages=STANDINS)
    assert sorted(p.name for p in elsewhere.rglob("*")) == ["target"]
    if link == "run.log":
        assert target.read_text() == "someone else's file\n"


def test_links_that_stay_inside_the_run_folder_are_fine(tmp_path):
    manifest = load_manifest(write_dataset(tmp_path / "data", n=2))
    out = tmp_path / "out"
    (out / "elsewhere_inside").mkdir(parents=True)
    (out / "images").symlink_to(out / "elsewhere_inside")
    assert run_manifest(manifest, out, StandinSettings(), stages=STANDINS).failed == []


def test_the_cli_refuses_a_linked_log_with_one_line(tmp_path, monkeypatch):
    import pipelines.config
    import pipelines.stages

    monkeypatch.setattr(pipelines.stages, "STAGES", STANDINS)
    monkeypatch.setattr(pipelines.config, "load_settings",
                        lambda profile=None, overrides=None: StandinSettings())
    manifest = write_dataset(tmp_path / "data", n=1)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "run.log").symlink_to(tmp_path / "victim.log")
    result = _cli("run", manifest, "-o", tmp_path / "out")
    _one_line_error(result, "run.log", "leading outside the run folder")
    assert not (tmp_path / "victim.log").exists()


# --- 3. an inherited address-space limit -------------------------------------------------------

def _limit_address_space():
    limit = 6_000_000 * 1024                         # `ulimit -v 6000000` (KiB), soft and hard
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def test_the_mesher_runs_under_an_inherited_address_space_limit(tmp_path):
    import trimesh

    sphere = trimesh.creation.icosphere(2)
    write_surface(tmp_path / "tiny.obj", np.asarray(sphere.vertices), np.asarray(sphere.faces))
    proc = subprocess.run(
        [sys.executable, "-c", "from physcomp_cli.app import main; main()", "tetrahedralize",
         str(tmp_path / "tiny.obj"), "-o", str(tmp_path / "u.vtu"), "--resolution", "fast"],
        preexec_fn=_limit_address_space, capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "raise maximum limit" not in proc.stderr
    assert read_tetmesh(tmp_path / "u.vtu").n_tets > 0


def test_the_child_keeps_a_lower_hard_limit():
    """The limit the child sets never exceeds the hard limit it inherited (in a subprocess
    whose hard limit is 6 GB: 8 GiB asked, 6 GB in force)."""
    code = ("import resource; from physcomp.mesh.child import _limit_memory; "
            "got = _limit_memory(8.0); print(got, resource.getrlimit(resource.RLIMIT_AS)[1])")
    proc = subprocess.run([sys.executable, "-c", code], preexec_fn=_limit_address_space,
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    got, hard = proc.stdout.split()
    assert int(hard) == 6_000_000 * 1024 and float(got) == pytest.approx(6_000_000 / 2**20)


# --- 4. bounded target pictures ----------------------------------------------------------------

def _png(path: Path, width: int, height: int) -> Path:
    """A large but highly compressible picture: black 1-bit pixels with a white square."""
    from PIL import Image

    img = Image.new("1", (width, height), 1)
    img.paste(0, (width // 4, height // 4, 3 * width // 4, 3 * height // 4))
    img.save(path)
    return path


def test_a_decompression_bomb_is_one_line_before_decoding(tmp_path):
    from physcomp.metrics import load_target_image
    from physcomp.metrics.settings import EvaluateSettings

    s = EvaluateSettings()
    bomb = _png(tmp_path / "bomb.png", 20000, 20000)        # 4e8 pixels, a few hundred kB
    assert bomb.stat().st_size < 5_000_000
    with pytest.raises(InputError, match="decompression bomb|beyond the limit"):
        load_target_image(bomb, s.image_size, 0.1, s.background_tol, s.max_picture_pixels,
                          s.picture_oversample)
    big = _png(tmp_path / "big.png", 2000, 1000)
    with pytest.raises(InputError, match=r"2000 x 1000 pixels is beyond the limit of 1e\+06"):
        load_target_image(big, s.image_size, 0.1, s.background_tol, 1e6, 4)


def test_a_run_refuses_a_bomb_picture_with_one_line_before_any_stage(tmp_path):
    from pipelines.config import load_settings
    from pipelines.stages import _check_evaluate

    bomb = _png(tmp_path / "bomb.png", 20000, 20000)
    (tmp_path / "m.yaml").write_text("entries:\n  - {id: a, method: A, path: a.obj, "
                                     "image: bomb.png}\n")
    entry = load_manifest(tmp_path / "m.yaml").entries[0]
    with pytest.raises(InputError) as info:
        _check_evaluate(entry, load_settings(None))
    message = str(info.value)
    assert "target image: picture" in message and "\n" not in message
    assert "DecompressionBombError" not in message or "decompression bomb" in message


def test_a_large_picture_is_read_reduced_to_what_the_camera_needs(tmp_path):
    from physcomp.metrics.image import read_picture

    path = _png(tmp_path / "p.png", 3000, 2400)
    assert read_picture(path).shape == (2400, 3000, 3)
    reduced = read_picture(path, 1e8, 1024)                  # longer side kept >= 1024
    assert reduced.shape == (1200, 1500, 3)                 # 3000 // 1024 = 2
    assert reduced[600, 750].tolist() == [0.0, 0.0, 0.0] and reduced[10, 10].tolist() == [1.0] * 3


# --- 6. messages -------------------------------------------------------------------------------

def test_a_binary_file_named_obj_is_not_a_text_mesh_file(tmp_path):
    path = tmp_path / "model.obj"
    path.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(InputError, match="model.obj: not a text mesh file"):
        read_surface(path)
    result = _cli("tetrahedralize", path, "-o", tmp_path / "m.vtu")
    line = _one_line_error(result, "not a text mesh file")
    assert "charset_normalizer" not in line


def test_the_zero_volume_advice_names_what_works(tmp_path):
    import meshio

    box = box_mesh()
    bottom = np.flatnonzero(np.isclose(box.vertices[:, 2], 0.0))[:4]
    meshio.write(tmp_path / "zerovol.vtu", meshio.Mesh(box.vertices, [("tetra", np.vstack(
        [box.tets, bottom]))]))
    for command in (("simulate", tmp_path / "zerovol.vtu", "-o", tmp_path / "r.vtu"),
                    ("tetrahedralize", tmp_path / "zerovol.vtu", "-o", tmp_path / "t.vtu")):
        line = _one_line_error(_cli(*command), "zero volume")
        assert "surface file" in line and "re-mesh it with" not in line


def test_an_absurd_size_is_warned_about_before_the_work(tmp_path):
    from pipelines.checks import weight_warnings

    (tmp_path / "m.yaml").write_text(
        "defaults: {size_m: 1.0e+6}\nentries:\n  - {id: big, method: A, path: a.obj}\n"
        "  - {id: fine, method: A, path: a.obj, size_m: 0.05}\n")
    entries = load_manifest(tmp_path / "m.yaml").entries
    warnings = weight_warnings(entries, 0.05, 0.15)
    assert len(warnings) == 1
    assert warnings[0].startswith("entry big: size_m 1e+06 m:")
    assert "smaller size_m" in warnings[0] and "will collapse" in warnings[0]


def test_no_candidate_holding_says_what_to_change():
    from physcomp.inverse.material_rule import choose_material

    tall = box_mesh(1, 1, 8, size=(0.002, 0.002, 0.05))
    choice = choose_material(tall, Scene(fix_below=1e-3), candidates=(1.0, 2.0))
    assert not choice.held
    assert "the stiffest the" not in choice.reason
    assert choice.reason.endswith("a stiffer E or a smaller size_m (its longest side is "
                                  "0.05 m) would hold it")


def test_one_picture_is_singular():
    from physcomp_cli.report_cmd import describe_written

    assert describe_written({"metrics.csv": 0, "images/a.png": 0}) == \
        "metrics.csv, images/ (1 picture)"
    assert describe_written({"images/a.png": 0, "images/b.png": 0}) == "images/ (2 pictures)"


# --- 7. interruptions in run.log ---------------------------------------------------------------

def test_sigterm_is_logged_and_the_run_resumes(tmp_path):
    manifest = write_dataset(tmp_path / "data", n=4)
    out = tmp_path / "out"
    with reaped(standin_process(manifest, out, 0.5)) as proc:
        wait_for(out / "entries" / "s3" / "tetrahedralize.json", proc)   # one entry done
        assert terminate(proc) == 128 + signal.SIGTERM
    log = (out / "run.log").read_text()
    assert "stopped by SIGTERM" in log and "rerun the same command to resume" in log
    again = run_manifest(load_manifest(manifest), out, StandinSettings(), stages=STANDINS)
    assert again.failed == []
    assert any(CACHED in o.stages.values() for o in again.outcomes)


def test_ctrl_c_and_a_full_disk_are_logged(tmp_path, monkeypatch):
    import dataclasses

    manifest = load_manifest(write_dataset(tmp_path / "data", n=1))

    def interrupted(call):
        raise KeyboardInterrupt

    stages = (STANDINS[0], dataclasses.replace(STANDINS[1], func=interrupted), STANDINS[2])
    with pytest.raises(KeyboardInterrupt):
        run_manifest(manifest, tmp_path / "out", StandinSettings(), stages=stages)
    assert "interrupted (SIGINT, Ctrl-C)" in (tmp_path / "out" / "run.log").read_text()

    import pipelines.runner

    def full(folders, out, manifest, take_lock):
        raise InputError(Path(out) / "metrics.csv", "cannot write (No space left on device)")

    monkeypatch.setattr(pipelines.runner, "write_report", full)
    with pytest.raises(InputError):
        run_manifest(manifest, tmp_path / "out", StandinSettings(), stages=STANDINS)
    log = (tmp_path / "out" / "run.log").read_text()
    assert "stopped: " in log and "No space left on device" in log


def test_the_cli_says_interrupted_by_sigterm():
    from pipelines.lock import Terminated
    from physcomp_cli.common import user_errors

    def stopped():
        raise Terminated(128 + signal.SIGTERM)

    import typer

    with pytest.raises(typer.Exit) as info:
        user_errors(stopped)()
    assert info.value.exit_code == 143


# --- 8. mesher progress and the fallback warning -----------------------------------------------

def _sphere():
    import trimesh

    s = trimesh.creation.icosphere(2)
    return np.asarray(s.vertices), np.asarray(s.faces)


def test_the_mesher_reports_its_attempts_as_they_come():
    from physcomp.mesh.tetrahedralize import TetrahedralizeSettings, run_mesher

    lines = []
    v, f = _sphere()
    run_mesher("gmsh", v, f, TetrahedralizeSettings(), 1, progress=lines.append)
    assert "gmsh, direct route: surface attempt 1" in lines


def test_the_fallback_to_ftetwild_is_a_warning_line(monkeypatch):
    import physcomp.mesh.tetrahedralize as tz

    real = tz.run_mesher

    def gmsh_fails(mesher, *args, **kwargs):
        if mesher == "gmsh":
            raise MeshingError("gmsh could not fill the surface")
        return real(mesher, *args, **kwargs)

    monkeypatch.setattr(tz, "run_mesher", gmsh_fails)
    lines = []
    v, f = _sphere()
    _, record = tz.mesh_with_fallback(v, f, tz.TetrahedralizeSettings(), 1, lines.append)
    assert record["name"] == "ftetwild"
    assert lines[0].startswith("meshing with gmsh")
    warning = [ln for ln in lines if ln.startswith("warning:")]
    assert len(warning) == 1 and "falling back to fTetWild" in warning[0]
    assert "not deterministic" in warning[0] and "gmsh could not fill" in warning[0]


def test_the_tetrahedralize_command_prints_progress(tmp_path):
    v, f = _sphere()
    write_surface(tmp_path / "s.obj", v, f)
    result = _cli("tetrahedralize", tmp_path / "s.obj", "-o", tmp_path / "s.vtu",
                  "--resolution", "fast")
    assert result.exit_code == 0, result.output
    assert "meshing with gmsh" in result.stderr
    assert "gmsh, direct route: surface attempt 1" in result.stderr


# --- 10. a stiff tiny shape ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def e547_unit(shared_data):
    """The e547 example's tet mesh, its longest side 1, min z 0 (N, 3), tets."""
    from conftest import E547
    from physcomp.mesh.tetrahedralize import prepare_tetmesh

    return prepare_tetmesh(read_tetmesh(E547 / "reconstruct_res.veg"), size_m=1.0)


def _self_weight(mesh: TetMesh, size: float, scene: Scene, E: float = 1e12):
    from physcomp.fem.problem import StaticProblem
    from physcomp.fem.newton import NewtonSolver
    from pipelines.config import load_settings

    scaled = TetMesh(mesh.vertices * size, mesh.tets)
    material = Material(E=E, nu=0.45, rho=1000.0)
    fixed, ground = build_constraints(scaled, scene, E)
    problem = StaticProblem.create(scaled, material, fixed, ground=ground)
    return NewtonSolver.for_problem(problem, load_settings(None).solver).solve(problem), scaled


def test_the_issue_case_converges(e547_unit):
    """1 mm tall, E 1e12, bottom 0.2 mm fixed, the profile's ground contact (as
    `physcomp simulate small.vtu --E 1e12 --nu 0.45 --rho 1000 --fix-below 2e-4`)."""
    from pipelines.config import load_settings, shape_settings

    scene = shape_settings(load_settings(None), scene={"fix_below": 2e-4}).scene
    assert scene.contact
    res, _ = _self_weight(e547_unit, 1e-3, scene)
    assert res.converged, res.message
    assert res.rel_residual <= 1e-6


def test_self_weight_displacement_grows_as_the_size_squared(e547_unit):
    """Small strain: the same shape and scene scaled by L (fixed band and contact tolerance
    too) sags by rho g L^2 / E times a constant, from 1 mm to 1 m.  The free vertices between
    0.2 L and 0.3 L stick to the ground: their stick forces must keep the displacement's
    digits at every size."""
    ratios = []
    for size in (1e-3, 1e-2, 1e-1, 1.0):
        scene = Scene(fix_below=0.2 * size, contact=True, contact_tol=0.3 * size)
        res, scaled = _self_weight(e547_unit, size, scene)
        assert res.converged, (size, res.message)
        ratios.append(float(np.abs(res.x - scaled.vertices).max()) / size ** 2)
    assert ratios[0] > 0
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-4)
