"""Bad values reach the user as one line naming the problem, from every command.

Each case drives a command through Typer (CliRunner) with a value the library refuses (a
dataclass check, a missing file, a linear solver that is not installed, an unwritable
output, ...): exit code != 0, exactly one line on stderr, no traceback.  The plain
functions the commands wrap raise the typed error (a PhyscompError subclass) themselves.
"""

from __future__ import annotations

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


@pytest.fixture
def files(tmp_path):
    """A tet mesh, a manifest of it, a file where a folder is expected, a bad vertex list,
    a run folder whose metrics file is corrupt, and a tet file naming missing vertices."""
    write_vtu(tmp_path / "box.vtu", box_mesh())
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
    return [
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
    ]


def test_every_command_answers_a_bad_value_with_one_line(files, no_cholmod):
    runner = CliRunner()
    commands = set()
    for args, text in cases(files):
        result = runner.invoke(app, args)
        where = " ".join(args)
        assert result.exit_code not in (0, None), where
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
    from physcomp_cli.evaluate_cmd import evaluate
    from physcomp_cli.optimize_cmd import optimize
    from physcomp_cli.report_cmd import report
    from physcomp_cli.run_cmd import run
    from physcomp_cli.simulate_cmd import simulate
    from physcomp_cli.tetrahedralize_cmd import tetrahedralize
    from physcomp_cli.tradeoff_cmd import tradeoff
    from pipelines.config import load_settings
    from pipelines.manifest import load_manifest
    from pipelines.optimize import optimize_file
    from pipelines.report import write_report
    from pipelines.run import run_manifest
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
            load_manifest(d / "m.yaml"), d / "r", load_settings("fast"), selected=["mesh"])),
        (InputError, "cannot create the folder", lambda: run_manifest(
            load_manifest(d / "m.yaml"), d / "afile" / "r", load_settings("fast"))),
        (InputError, "cannot read HDF5", lambda: report([d / "run"])),
        (InputError, "cannot read HDF5", lambda: write_report([d / "run"], d / "rep")),
        (ConfigError, "fix_below must be", lambda: tradeoff([box], d / "tr", fix_below=-1.0)),
        (ConfigError, "fix_below must be",
         lambda: run_tradeoff([box], d / "tr", scene={"fix_below": -1.0})),
    ]
    for kind, text, call in checks:
        with pytest.raises(kind, match=text):
            call()


def test_debug_shows_the_traceback(files):
    result = CliRunner().invoke(app, ["--debug", "simulate", str(files / "box.vtu"), "-o",
                                      str(files / "s.vtu"), "--fix-below", "-1"])
    assert isinstance(result.exception, ConfigError)
