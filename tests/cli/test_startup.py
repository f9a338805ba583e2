"""Start-up stays light: the command line's help, its options' defaults and every command's
``--help`` come from the settings dataclasses without importing numpy or the solver stack
(scipy, numba, CHOLMOD, the meshers, MuJoCo, the table and plot libraries: seconds at
start-up) or the library's array modules; each command imports what its work needs in its
body.

Each check runs in a fresh interpreter (this process has long imported everything).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: Modules a command imports only where its work needs them: the libraries, and the
#: library's and the pipelines' modules of arrays and solvers (each imports numpy or more).
HEAVY = ("numpy", "scipy", "numba", "sksparse", "gmsh", "mujoco", "trimesh", "h5py", "pandas",
         "matplotlib", "meshio", "igl", "mmgpy", "pytetwild", "dask", "joblib",
         "physcomp.fem.newton", "physcomp.fem.kernels", "physcomp.fem.compiled",
         "physcomp.fem.scene", "physcomp.fem.simulation", "physcomp.mesh.tetmesh",
         "physcomp.mesh.io", "physcomp.mesh.tetrahedralize", "physcomp.metrics.stand",
         "physcomp.metrics.render", "physcomp.metrics.view", "physcomp.inverse.driver",
         "pipelines.simulate", "pipelines.optimize", "pipelines.evaluate", "pipelines.runner",
         "pipelines.report")

COMMANDS = ("tetrahedralize", "simulate", "optimize", "evaluate", "run", "report", "tradeoff",
            "ablation")

#: Imports the app, shows the root's and every command's help (through Typer, in process),
#: and prints which heavy modules got imported, with each help's exit code and the options
#: of the command that its help does not show.
_PROBE = """
import json, sys
import typer
from typer.testing import CliRunner
from physcomp_cli.app import app
after_import = sorted(m for m in {heavy} if m in sys.modules)
group = typer.main.get_command(app)
codes, unshown = {{}}, {{}}
for c in {commands}:
    result = CliRunner().invoke(app, [*c.split(), "--help"], terminal_width=200)
    command = group.commands[c] if c else group
    codes[c] = result.exit_code
    unshown[c] = [o for p in command.params for o in p.opts
                  if p.param_type_name == "option" and o not in result.output]
print(json.dumps({{"import": after_import, "help": sorted(m for m in {heavy} if m in sys.modules),
                  "codes": codes, "unshown": unshown}}))
"""


def _python(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
                          timeout=300)


def test_app_import_and_every_help_skip_the_solver_stack():
    out = _python(_PROBE.format(heavy=repr(HEAVY), commands=repr(("",) + COMMANDS)))
    assert out.returncode == 0, out.stderr
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    assert probe["import"] == [], f"importing the CLI app pulls in {probe['import']}"
    assert probe["help"] == [], f"--help pulls in {probe['help']}"
    assert probe["codes"] == {c: 0 for c in ("",) + COMMANDS}
    assert probe["unshown"] == {c: [] for c in ("",) + COMMANDS}, "options missing in --help"


def test_physcomp_help_in_a_subprocess():
    out = subprocess.run([sys.executable, "-m", "physcomp_cli.app", "--help"], capture_output=True,
                         text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert all(command in out.stdout for command in COMMANDS)


@pytest.mark.parametrize("package, names", [
    ("physcomp.inverse", ("OptimizeSettings", "StandSettings", "optimize_rest_shape")),
    ("physcomp.metrics", ("EvaluateSettings", "image_l1", "standability", "count_components")),
])
def test_lazy_public_names_resolve(package, names):
    """The packages' public names are imported on first use and are the defining modules'
    (functions and classes, also after their submodules are imported: ``standability``)."""
    code = (f"import importlib, sys; p = importlib.import_module({package!r}); "
            f"[importlib.import_module(m) for m in sorted(sys.modules) if m.startswith(p.__name__)]; "
            f"import physcomp.metrics.stand, physcomp.metrics.image; "
            f"print(all(getattr(p, n).__name__ == n and callable(getattr(p, n)) for n in {names!r}))")
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
    missing = _python(f"import {package} as p; p.no_such_name")
    assert missing.returncode != 0 and "has no attribute 'no_such_name'" in missing.stderr


def test_parsing_a_commands_options_skips_a_validation_library(tmp_path):
    """A command's options are parsed without pydantic (typer from 0.29 on validates with it:
    0.2-0.3 s at the start of every command, hence the pin below 0.29)."""
    code = ("import sys\nfrom typer.testing import CliRunner\nfrom physcomp_cli.app import app\n"
            f"r = CliRunner().invoke(app, ['simulate', {str(tmp_path / 'none.veg')!r}, '-o', "
            f"{str(tmp_path / 'out.vtu')!r}])\n"
            "print(r.exit_code, 'pydantic' in sys.modules)")
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["1", "False"]


def test_settings_modules_skip_the_solver_stack():
    """The modules the command line takes its defaults from stay light."""
    modules = ("pipelines.config", "pipelines.manifest", "pipelines.stages", "pipelines.backends",
               "pipelines.store", "pipelines.scenes", "pipelines.ablation_settings",
               "pipelines.tradeoff_settings", "physcomp.profiles", "physcomp.files",
               "physcomp.fem.scene_settings", "physcomp.fem.static", "physcomp.fem.material",
               "physcomp.inverse.settings", "physcomp.metrics.settings",
               "physcomp.metrics.view_spec", "physcomp.mesh.settings")
    code = (f"import importlib, sys\nfor m in {modules!r}: importlib.import_module(m)\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("ahead_of_time, expected", [
    (True, "True|"), (False, "False|compiling kernels (first run only)")])
def test_an_empty_kernel_cache_is_announced(tmp_path, ahead_of_time, expected):
    """With nothing in numba's cache (NUMBA_CACHE_DIR: an empty folder) and no loops compiled
    ahead of time (their module made unimportable) the loops are not ready, and the commands
    say that they compile them first; compiled ahead of time, numba's cache is not needed."""
    hide = ("" if ahead_of_time else
            "from physcomp.fem import compiled as c0\n"   # (imports the module, then drops it)
            "sys.modules[f'physcomp.fem.{c0.module_name()}'] = None\n"
            "del sys.modules['physcomp.fem.compiled']\n")
    code = ("import sys\n" + hide +
            "from physcomp.fem.compiled import cached\n"
            "from physcomp_cli.common import compile_note\n"
            "print(cached(), compile_note(), sep='|')")
    out = _python(code, {"NUMBA_CACHE_DIR": str(tmp_path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == expected


def test_a_resting_simulate_skips_scipys_spatial_package_and_numba(tmp_path, shared_data):
    """The resting scene's support hulls are computed without scipy.spatial (0.3 s of
    imports: scipy.linalg, scipy.special), and the loops compiled ahead of time without numba
    (1 s: its imports and its compiler's set-up), on the e547 simulate command's path."""
    from conftest import E547

    mesh = E547 / "reconstruct_res.veg"
    code = ("import sys\nfrom physcomp_cli.app import main\n"
            f"sys.argv = ['physcomp', 'simulate', {str(mesh)!r}, '-o', {str(tmp_path / 'x.vtu')!r}]\n"
            "try:\n    main()\nexcept SystemExit as exc:\n    assert not exc.code, exc.code\n"
            "print('scipy.spatial' in sys.modules, 'numba' in sys.modules)")
    out = _python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "False False"
