"""Shared fixtures: the real data beside the repository, and tiny canonical meshes."""

from __future__ import annotations

from pathlib import Path

import pytest

from physcomp.mesh.tetmesh import box_mesh  # noqa: F401 (the tests' canonical mesh)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
E547 = SHARED_DATA / "physcomp_examples" / "e547b70f8bb549e3ad5cea9a4eed800d"


def pytest_configure(config):
    """Where the solver's loops are numba's (not compiled ahead of time), compile them into
    numba's on-disk cache once, in the main process before pytest-xdist starts its workers
    (pyproject.toml: ``-n auto``), so that the workers load them instead of compiling them at
    once and racing to write the same cache files."""
    if hasattr(config, "workerinput"):
        return
    from physcomp.fem.compiled import cached

    if not cached():
        from physcomp.fem.material import Material
        from physcomp.fem.simulation import simulate

        simulate(box_mesh(1, 1, 1), Material(E=1e5))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; the test is skipped with a message when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def box():
    return box_mesh()


@pytest.fixture(scope="session")
def leaning_figure_run(tmp_path_factory) -> tuple[Path, Path]:
    """(manifest, run folder) of ``physcomp run`` on the embedded manifest's leaning figure
    alone, at its defaults: the one run that the slow tests reading its rows share (each
    made its own: 80 s apiece)."""
    import yaml
    from typer.testing import CliRunner

    from physcomp_cli.app import app

    root = Path(__file__).resolve().parents[1]
    data = yaml.safe_load((root / "data_manifest.yaml").read_text())
    (entry,) = [e for e in data["entries"] if e["id"] == "leaning_figure_triposr"]
    entry.update({k: str(root / entry[k]) for k in ("path", "image")})
    folder = tmp_path_factory.mktemp("leaning_figure")
    manifest = folder / "m.yaml"
    manifest.write_text(yaml.safe_dump({"defaults": data["defaults"], "entries": [entry]}))
    result = CliRunner().invoke(app, ["run", str(manifest), "-o", str(folder / "out")])
    assert result.exit_code == 0, result.output
    return manifest, folder / "out"


def evaluate_one(shape_id, method, baseline, *, material=None, scene=None, solver=None,
                 settings=None, recorded_settings=None, **shape):
    """pipelines.evaluate.evaluate_shape of one shape (ShapeInputs fields in ``shape``) under
    these conditions (the library defaults where None: the resting scene)."""
    from physcomp.metrics.evaluation import Conditions
    from pipelines.evaluate import ShapeInputs, evaluate_shape

    given = {"material": material, "scene": scene, "solver": solver, "evaluate": settings}
    conditions = Conditions(**{k: v for k, v in given.items() if v is not None})
    return evaluate_shape(ShapeInputs(shape_id, method, baseline, **shape), conditions,
                          recorded_settings=recorded_settings)
