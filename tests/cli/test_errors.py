"""Bad values reach the user as one line naming the problem, from every command.

Each case drives a command through Typer (CliRunner) with a value the library refuses (a
dataclass check, a range check, a missing file, a directory where a file is expected, a
degenerate mesh, a linear solver that is not installed, an unwritable output, ...): exit
code 1, exactly one line on stderr, no traceback, and before any work.  The plain
functions the commands wrap raise the typed error (a PhyscompError subclass) themselves.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np
import pytest
from typer.testing import CliRunner

import physcomp.fem.linsolve as linsolve
from physcomp.errors import ConfigError, InputError
from physcomp.fem.static import SolverSettings
from physcomp.mesh.io import write_vtu
from physcomp.mesh.tetmesh import box_mesh
from physcomp_cli.app import app


def _unwritable_folder(tmp_path):
    """An existing folder this process cannot create files in (root ignores permission
    bits: then sysfs, which refuses new files to everyone)."""
    if os.geteuid() != 0:
        folder = tmp_path / "readonly"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    return Path("/sys")


def _surface(path, vertices):
    """A tetrahedron's four faces over ``vertices`` (4, 3) as an .obj file."""
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in vertices]
    path.write_text("\n".join(lines + ["f 1 3 2", "f 1 2 4", "f 1 4 3", "f 2 3 4"]) + "\n")


def _degenerate_inputs(d):
    """Meshes that name their problem: a tet of zero volume, absurd coordinates, surfaces on
    one line, at one point, of 1e30 size, with a NaN."""
    box = box_mesh()
    bottom = np.flatnonzero(np.isclose(box.vertices[:, 2], box.vertices[:, 2].min()))[:4]
    meshio.write(d / "zerovol.vtu", meshio.Mesh(box.vertices, [("tetra", np.vstack(
        [box.tets, bottom]))]))
    meshio.write(d / "huge.vtu", meshio.Mesh(box.vertices * 1e30, [("tetra", box.tets)]))
    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    _surface(d / "line.obj", [[t, 2 * t, 3 * t] for t in (0.0, 1.0, 2.0, 3.0)])
    _surface(d / "point.obj", [[1.0, 2.0, 3.0]] * 4)
    _surface(d / "huge.obj", tet * 1e30)
    (d / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\n"
                               "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")


@pytest.fixture
def files(tmp_path):
    """A tet mesh, a manifest of it, a file where a folder is expected, folders where files
    are expected, a bad vertex list, a run folder whose metrics file is corrupt, a tet file
    naming missing vertices, degenerate meshes and an unwritable folder (``ro``)."""
    write_vtu(tmp_path / "box.vtu", box_mesh())
    (tmp_path / "adir").mkdir()
    (tmp_path / "dir.vtu").mkdir()
    _degenerate_inputs(tmp_path)
    (tmp_path / "m.yaml").write_text("entries:\n  - {id: box, method: M, path: box.vtu}\n")
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "fixed.txt").write_text("1\nx\n")
    evaluate = tmp_path / "run" / "entries" / "box"
    (evaluate / "evaluate").mkdir(parents=True)
    (evaluate / "evaluate" / "metrics.h5").write_text("not HDF5")
    (evaluate / "entry.json").write_text('{"id": "box", "index": 0}')
    (evaluate / "evaluate.json").write_text(
        '{"entry_id": "box", "stage": "evaluate", "status": "ok", "key": "k"}')
    for index, top in enumerate((2.0, 20.0)):     # two shapes on different fracture grids
        _evaluated_entry(tmp_path / "mixed", f"s{index}", index, np.linspace(0.0, top, 5))
    meshio.write(tmp_path / "badids.vtu", meshio.Mesh(box_mesh().vertices[:4],
                                                      [("tetra", np.array([[0, 1, 2, 99]]))]))
    return tmp_path


def _evaluated_entry(run, entry_id, index, thresholds):
    """An ok evaluate record of one baseline row with the given fracture thresholds."""
    from pipelines.store import OK, StageRecord, Store
    from pipelines.tables import METRIC_COLUMNS, MetricsData, metrics_frame, write_metrics_h5

    store = Store(run)
    row = dict(dict.fromkeys(METRIC_COLUMNS), shape_id=entry_id, method="M", variant="baseline",
               status="ok", n_components=1, mean_von_mises_kpa=1.0, standable=True,
               stand_margin_m=0.1, image_l1=0.1, fracture_auc=1.0, E=5e5, nu=0.45, rho=1e3)
    arrays = {(entry_id, "baseline"): {"fracture_thresholds_kpa": thresholds,
                                       "fracture_rate": np.zeros_like(thresholds)}}
    with store.workdir(entry_id, "evaluate") as tmp:
        write_metrics_h5(tmp / "metrics.h5", MetricsData(metrics_frame([row]), arrays))
        store.commit(StageRecord(entry_id, "evaluate", OK, "k"), tmp)
    (store.entry_dir(entry_id) / "entry.json").write_text(f'{{"id": "{entry_id}", "index": {index}}}')


@pytest.fixture
def no_cholmod(monkeypatch):
    """This installation without scikit-sparse (CHOLMOD)."""
    monkeypatch.setattr(linsolve, "_cholmod", None)


def cases(d):
    """(arguments, text the error line must hold) for every command."""
    box, m = str(d / "box.vtu"), str(d / "m.yaml")
    ro = str(_unwritable_folder(d))
    adir, zero = str(d / "adir"), str(d / "zerovol.vtu")
    return [
        (["tetrahedralize", adir, "-o", str(d / "t.vtu")], "adir: is a directory, not a file"),
        (["tetrahedralize", box, "-o", str(d / "dir.vtu")], "dir.vtu: is a directory; give a file"),
        (["tetrahedralize", box, "-o", f"{ro}/t.vtu"], "cannot write into the folder"),
        (["tetrahedralize", box, "-o", str(d / "t.vtu"), "--flatten-base", "-0.01"], "flatten_base: expected a depth >= 0"),
        (["tetrahedralize", str(d / "line.obj"), "-o", str(d / "t.vtu")], "line.obj: all vertices lie on one line"),
        (["tetrahedralize", str(d / "point.obj"), "-o", str(d / "t.vtu")], "point.obj: all vertices are at one point"),
        (["tetrahedralize", str(d / "huge.obj"), "-o", str(d / "t.vtu")], "huge.obj: coordinates up to 1e+30"),
        (["tetrahedralize", str(d / "nan.obj"), "-o", str(d / "t.vtu")], "nan.obj: vertex coordinates are not all finite"),
        (["tetrahedralize", zero, "-o", str(d / "t.vtu")], "zerovol.vtu: 1 of 49 tets have zero volume"),
        (["simulate", zero, "-o", str(d / "s.vtu")], "zerovol.vtu: 1 of 49 tets have zero volume"),
        (["simulate", str(d / "huge.vtu"), "-o", str(d / "s.vtu")], "huge.vtu: coordinates up to"),
        (["simulate", adir, "-o", str(d / "s.vtu")], "adir: is a directory, not a file"),
        (["simulate", box, "-o", f"{ro}/s.vtu"], "cannot write into the folder"),
        (["simulate", box, "-o", str(d / "s.txt")], "the output must be a .vtu file"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--fixed", adir], "adir: is a directory"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--fix-below", "-0.01"], "fix_below must be >= 0"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--tol", "-1"], "tol: expected a positive number"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--max-iter", "-1"], "max_iter: expected an integer >= 0"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--set", "solver.tol=-1"], "tol: expected a positive number"),
        (["optimize", box, "-o", str(d / "o"), "--max-iter", "-1"], "max_iter: expected an integer >= 0"),
        (["optimize", box, "-o", str(d / "o"), "--max-seconds", "0"], "max_seconds: expected a positive"),
        (["optimize", box, "-o", str(d / "o"), "--set", "optimize.max_iter=-1"], "max_iter: expected an integer"),
        (["optimize", box, "-o", str(d / "o"), "--set", "solver.tol=-1"], "tol: expected a positive"),
        (["optimize", box, "-o", str(d / "o"), "--fix-below", "-0.01"], "fix_below must be >= 0"),
        (["optimize", zero, "-o", str(d / "o")], "zerovol.vtu: 1 of 49 tets have zero volume"),
        (["optimize", box, "-o", ro], "cannot write into the folder"),
        (["optimize", box, "-o", str(d / "o"), "--target", adir], "adir: is a directory"),
        (["evaluate", m, "-o", str(d / "r"), "--jobs", "0"], "--jobs 0: expected an integer >= 1"),
        (["evaluate", m, "-o", ro], "cannot write into the folder"),
        (["evaluate", str(d / "gone.yaml"), "-o", str(d / "r")], "gone.yaml: no such file or folder"),
        (["evaluate", m, "-o", str(d / "r"), "--set", "solver.tol=-1"], "tol: expected a positive"),
        (["run", m, "-o", str(d / "r"), "--jobs", "-1"], "--jobs -1: expected an integer >= 1"),
        (["run", adir, "-o", str(d / "r")], "adir: is a directory, not a file"),
        (["run", str(d / "gone.yaml"), "-o", str(d / "r")], "gone.yaml: no such file"),
        (["run", m, "-o", ro], "cannot write into the folder"),
        (["run", m, "-o", str(d / "r"), "--set", "solver.tol=-1"], "tol: expected a positive number"),
        (["run", m, "-o", str(d / "r"), "--set", "solver.tol=nan"], "tol: expected a number, got nan"),
        (["run", m, "-o", str(d / "r"), "--set", "optimize.max_iter=-1"], "max_iter: expected an integer >= 0"),
        (["run", m, "-o", str(d / "r"), "--set", "tetrahedralize.num_threads=-1"], "num_threads: expected"),
        (["report", str(d / "gone")], "gone: no such folder"),
        (["report", str(d / "afile")], "afile: is a file, not a folder"),
        (["report", str(d / "mixed"), "-o", ro], "cannot write into the folder"),
        (["report", str(d / "mixed"), "--manifest", adir], "adir: is a directory"),
        (["tradeoff", box, "-o", ro], "cannot write into the folder"),
        (["tradeoff", adir, "-o", str(d / "tr")], "adir: is a directory"),
        (["tradeoff", box, "-o", str(d / "tr"), "--iterations", "-1"], "iterations >= 0"),
        (["tradeoff", box, "-o", str(d / "tr"), "--set", "solver.tol=-1"], "tol: expected a positive"),
        (["tetrahedralize", box, "-o", str(d / "t.vtu"), "--size-m", "-1"], "size_m: expected a positive"),
        (["tetrahedralize", box, "-o", str(d / "t.vtu"), "--up", "w"], "up: 'w' is not one of"),
        (["tetrahedralize", str(d / "gone.obj"), "-o", str(d / "t.vtu")], "gone.obj: no such file"),
        (["tetrahedralize", box, "-o", str(d / "afile" / "t.vtu")], "afile: is a file, not a folder"),
        (["tetrahedralize", box, "-o", str(d / "t.vtu"), "--time-limit", "-1"], "time_limit_s"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--fix-below", "-1"], "fix_below must be >= 0"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--linear-solver", "cholmod"], "'cholmod' is not available"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--linear-solver", "umfpack"], "'umfpack' is not one of auto"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--set", "solver.tol=small"], "solver.tol: expected a number"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--E", "-5"], "E must be a positive"),
        (["simulate", box, "-o", str(d / "s.vtu"), "--fixed", str(d / "fixed.txt")], "fixed.txt: fixed-vertex list"),
        (["simulate", str(d / "badids.vtu"), "-o", str(d / "s.vtu")], "badids.vtu: "),
        (["simulate", box, "-o", str(d / "afile" / "s.vtu")], "afile: is a file, not a folder"),
        (["optimize", box, "-o", str(d / "o"), "--fix-below", "-1"], "fix_below must be >= 0"),
        (["optimize", box, "-o", str(d / "o"), "--task", "jump"], "task: 'jump' is not one of match"),
        (["optimize", box, "-o", str(d / "o"), "--set", "optimize.max_iter=many"], "max_iter: expected an integer"),
        (["optimize", box, "-o", str(d / "o"), "--profile", "turbo"], "profile 'turbo' is not one of"),
        (["optimize", box, "-o", str(d / "afile")], "afile: is a file, not a folder"),
        (["evaluate", m, "-o", str(d / "r"), "--set", "evaluate.image_size=-5"], "image_size must be at least"),
        (["evaluate", m, "-o", str(d / "r"), "--set", "solver.linear_solver=cholmod"], "'cholmod' is not available"),
        (["evaluate", str(d / "run")], "not a run folder"),
        (["run", m, "-o", str(d / "r"), "--set", "scene.fix_below=-1"], "fix_below must be >= 0"),
        (["run", m, "-o", str(d / "r"), "--set", "size_m=-1"], "size_m: expected a positive"),
        (["run", m, "-o", str(d / "r"), "--set", "solver.tol=[1,"], "solver.tol: expected a number"),
        (["run", m, "-o", str(d / "r"), "--stages", "mesh"], "--stages mesh: unknown"),
        (["run", m, "-o", str(d / "r"), "--backend", "slurm", "--jobs", "2"], "--backend 'slurm'"),
        (["run", m, "-o", str(d / "r"), "--shard", "3/2"], "shard 3/2"),
        (["run", m, "-o", str(d / "afile" / "r")], "afile/r: cannot create the folder"),
        (["run", str(d / "box.vtu"), "-o", str(d / "r")], "box.vtu: expected a mapping"),
        (["report", str(d / "run")], "metrics.h5: cannot read HDF5 file"),
        (["report", str(d)], "not a physcomp run folder"),
        (["report", str(d / "mixed")], "M/baseline: shapes were evaluated on different fracture"),
        (["tradeoff", box, "-o", str(d / "tr"), "--fix-below", "-1"], "fix_below must be >= 0"),
        (["tradeoff", box, "-o", str(d / "tr"), "--tols", "-1"], "tol values must be > 0"),
        (["tradeoff", box, "-o", str(d / "tr"), "--task", "jump"], "task: 'jump' is not one of"),
        (["tradeoff", box, "-o", str(d / "tr"), "--set", "solver.linear_solver=cholmod"], "'cholmod' is not available"),
        (["tradeoff", str(d / "gone.vtu"), "-o", str(d / "tr")], "gone.vtu: no such file"),
        (["tradeoff", box, "-o", str(d / "afile")], "afile: is a file, not a folder"),
        (["ablation", box, "-o", str(d / "ab"), "--E", "1e5,-2"], "positive finite"),
        (["ablation", box, "-o", str(d / "ab"), "--task", "stand"], "task: 'stand' is not one of"),
        (["ablation", box, "-o", str(d / "ab"), "--fix-below", "-1"], "fix_below must be"),
        (["ablation", str(d / "gone.vtu"), "-o", str(d / "ab")], "gone.vtu: no such file"),
        (["ablation", box, "-o", str(d / "afile")], "afile: is a file, not a folder"),
    ]


def test_every_command_answers_a_bad_value_with_one_line(files, no_cholmod):
    runner = CliRunner()
    commands = set()
    for args, text in cases(files):
        result = runner.invoke(app, args)
        where = " ".join(args)
        assert result.exit_code == 1, f"{where}: {result.exit_code} {result.output}"
        assert result.exception is None or isinstance(result.exception, SystemExit), \
            f"{where}: {result.exception!r}"
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), f"{where}: {result.stderr!r}"
        assert text in lines[0], f"{where}: {lines[0]}"
        assert "Traceback" not in result.output, where
        commands.add(args[0])
    assert commands == {c.name for c in app.registered_commands}


def test_the_plain_functions_raise_the_typed_errors(files, no_cholmod):
    """The command functions called as Python, and the pipeline functions they wrap."""
    from physcomp.mesh.tetrahedralize import load_profile
    from physcomp_cli.ablation_cmd import ablation
    from physcomp_cli.evaluate_cmd import evaluate
    from physcomp_cli.optimize_cmd import optimize
    from physcomp_cli.report_cmd import report
    from physcomp_cli.run_cmd import run
    from physcomp_cli.simulate_cmd import simulate
    from physcomp_cli.tetrahedralize_cmd import tetrahedralize
    from physcomp_cli.tradeoff_cmd import tradeoff
    from pipelines.ablation import run_ablation
    from pipelines.config import load_settings
    from pipelines.manifest import load_manifest
    from pipelines.optimize import optimize_file
    from pipelines.report import write_report
    from pipelines.runner import RunOptions, run_manifest
    from pipelines.simulate import simulate_file
    from pipelines.tetrahedralize import tetrahedralize_file
    from pipelines.tradeoff import run_tradeoff

    d, box = files, files / "box.vtu"
    cholmod = SolverSettings(linear_solver="cholmod")
    checks = [
        (ConfigError, "size_m: expected", lambda: tetrahedralize(box, d / "t.vtu", size_m=-1.0)),
        (ConfigError, "size_m: expected",
         lambda: tetrahedralize_file(box, d / "t.vtu", load_profile("fast"), size_m=-1.0)),
        (ConfigError, "fix_below must be", lambda: simulate(box, d / "s.vtu", fix_below=-1.0)),
        (ConfigError, "not available", lambda: simulate_file(box, d / "s.vtu", solver=cholmod)),
        (InputError, "badids.vtu", lambda: simulate_file(d / "badids.vtu", d / "s.vtu")),
        (ConfigError, "task: 'jump'", lambda: optimize(box, d / "o", task="jump")),
        (ConfigError, "not available", lambda: optimize_file(box, d / "o", solver=cholmod)),
        (InputError, "afile: is a file", lambda: optimize_file(box, d / "afile")),
        (ConfigError, "image_size", lambda: evaluate(d / "m.yaml", d / "r",
                                                     sets=["evaluate.image_size=-5"])),
        (ConfigError, "fix_below must be", lambda: run(d / "m.yaml", d / "r",
                                                       sets=["scene.fix_below=-1"])),
        (ConfigError, "--stages mesh", lambda: run_manifest(
            load_manifest(d / "m.yaml"), d / "r", load_settings("fast"),
            RunOptions(selected=["mesh"]))),
        (InputError, "cannot create the folder", lambda: run_manifest(
            load_manifest(d / "m.yaml"), d / "afile" / "r", load_settings("fast"))),
        (InputError, "cannot read HDF5", lambda: report([d / "run"])),
        (InputError, "cannot read HDF5", lambda: write_report([d / "run"], d / "rep")),
        (ConfigError, "fix_below must be", lambda: tradeoff([box], d / "tr", fix_below=-1.0)),
        (ConfigError, "fix_below must be",
         lambda: run_tradeoff([box], d / "tr", scene={"fix_below": -1.0})),
        (ConfigError, "task: 'jump'", lambda: ablation(box, d / "ab", task="jump")),
        (ConfigError, "fix_below must be",
         lambda: run_ablation(box, d / "ab", scene={"fix_below": -1.0})),
    ]
    for kind, text, call in checks:
        with pytest.raises(kind, match=text):
            call()


def test_debug_shows_the_traceback(files):
    result = CliRunner().invoke(app, ["--debug", "simulate", str(files / "box.vtu"), "-o",
                                      str(files / "s.vtu"), "--fix-below", "-1"])
    assert isinstance(result.exception, ConfigError)
