"""physcomp tradeoff: the grid, the errors against the reference, the Pareto front, the files."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import box_mesh

from physcomp.errors import ConfigError
from physcomp.fem.material import Material
from physcomp.mesh.io import write_vtu
from pipelines.tradeoff import (COLUMNS, PARETO_COLUMNS, VARIANT_ERRORS, TradeoffSettings,
                                build_grid, mean_surface_distance, pareto_front,
                                profile_placement, run_tradeoff)

TINY = TradeoffSettings(knobs=("tol", "iterations"), tols=(1e-3, 1e-8), iterations=(1, 3),
                        profiles=("fast", "accurate"))
ERROR_COLUMNS = [f"{v}_{e}" for v in ("baseline", "ours") for e in VARIANT_ERRORS] + ["opt_rms_m"]


@pytest.fixture(scope="module")
def tiny_mesh(tmp_path_factory):
    """A soft 0.2 x 0.2 x 0.4 m block of 96 tets standing on its fixed base."""
    path = tmp_path_factory.mktemp("tradeoff") / "block.vtu"
    write_vtu(path, box_mesh(2, 2, 4, size=(0.2, 0.2, 0.4)))
    return path


@pytest.fixture(scope="module")
def tiny_run(tiny_mesh, tmp_path_factory):
    out = tmp_path_factory.mktemp("tradeoff_out")
    frame = run_tradeoff([tiny_mesh], out, material=Material(E=5e4), settings=TINY)
    return out, frame


def test_grid_reference_is_finest_and_tet_inputs_are_not_remeshed():
    grid = build_grid(TradeoffSettings(), tet_input=True)
    ref = grid[0]
    assert ref.labels[0] == "reference"
    assert ref.settings.solver.tol == 1e-8
    assert ref.settings.optimize.max_iter == 100
    labels = [label for p in grid for label in p.labels]
    assert len(labels) == len(set(labels)) == 3 + 3 + 3 + 3 + 1     # every point is somewhere
    # The resolution knob does not apply to a tet mesh: its three points are one.
    assert any({"resolution=fast", "resolution=fine"} <= set(p.labels) for p in grid)
    surface_grid = build_grid(TradeoffSettings(), tet_input=False)
    assert surface_grid[0].resolution == "fine"
    assert not any({"resolution=fast", "resolution=fine"} <= set(p.labels) for p in surface_grid)


def test_overrides_reach_every_point_and_knobs_win():
    grid = build_grid(TradeoffSettings(knobs=("iterations",), iterations=(2, 4), profiles=("fast",),
                                       overrides={"optimize": {"max_seconds": 7.0, "max_iter": 3}}),
                      tet_input=True)
    assert all(p.settings.optimize.max_seconds == 7.0 for p in grid)
    budgets = {p.labels[0]: p.settings.optimize.max_iter for p in grid}
    assert budgets == {"reference": 4, "iterations=2": 2, "iterations=4": 4, "profile=fast": 3}
    with pytest.raises(ConfigError, match="unknown setting"):
        build_grid(TradeoffSettings(overrides={"solver": {"tolerance": 1e-3}}), tet_input=True)


def test_reference_is_never_coarser_than_the_reference_profile():
    grid = build_grid(TradeoffSettings(knobs=("resolution", "tol"), resolutions=("fast",),
                                       tols=(1e-4,), profiles=("fast",)), tet_input=False)
    ref = grid[0].settings
    assert grid[0].resolution == "fine" and ref.solver.tol == 1e-8       # accurate's own values


def test_bad_knob_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown knob"):
        TradeoffSettings(knobs=("mesh_size",))


def test_mean_surface_distance_of_parallel_squares_is_their_gap():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    assert mean_surface_distance(v, f, v, f, 2000) < 1e-12
    np.testing.assert_allclose(mean_surface_distance(v, f, v + [0, 0, 0.03], f, 2000), 0.03,
                               rtol=1e-9)


def test_pareto_front_drops_dominated_rows_per_mesh():
    frame = pd.DataFrame({"mesh": ["a", "a", "a", "b"], "total_s": [1.0, 2.0, 3.0, 10.0],
                          **{c: [0.1, 0.05, 0.2, 1.0] for c in PARETO_COLUMNS}})
    # Row 2 is slower and worse than row 0; row 3 is alone on its mesh.
    assert pareto_front(frame).tolist() == [True, True, False, True]
    frame.loc[1, PARETO_COLUMNS[0]] = np.nan                     # a failed row is never on it
    assert pareto_front(frame).tolist() == [True, False, False, True]


def test_tradeoff_writes_the_documented_csv_and_plot(tiny_run):
    out, frame = tiny_run
    csv = pd.read_csv(out / "tradeoff.csv")
    assert list(csv.columns) == COLUMNS
    assert (out / "tradeoff.png").stat().st_size > 10_000
    record = json.loads((out / "tradeoff.json").read_text())
    assert set(record["grid"]["block"]) == set(csv["label"])            # every row's settings
    assert record["grid"]["block"][csv["label"][0]]["solver"]["tol"] == 1e-8
    assert record["provenance"]["inputs"]["block"]["sha256"]
    assert (csv["status"] == "ok").all()
    ref = csv[csv["reference"]]
    assert len(ref) == 1 and ref["label"].iloc[0].startswith("reference")
    for col in ERROR_COLUMNS:
        if col.endswith("stand_agree"):
            assert ref[col].iloc[0] == 1
        elif col != "opt_rms_m":
            assert ref[col].iloc[0] == 0.0
    values = csv[ERROR_COLUMNS + ["total_s", "speedup"]].to_numpy(dtype=float)
    assert np.isfinite(values).all()
    assert (values >= 0).all()
    # A loose Newton tolerance shows up as a (small, nonzero) forward-solve error.
    loose = csv[csv["label"].str.contains("tol=0.001")].iloc[0]
    assert 0 < loose["baseline_shape_err_m"] < 1e-3
    assert 0 < loose["baseline_stress_rel_err"] < 1e-2
    # The optimized shape lands on the target to far below the sag it corrects.
    sag = csv["baseline_shape_err_m"].max()
    assert (csv["opt_rms_m"] < 1e-4).all() and sag < 1e-3
    assert csv["pareto"].any()
    lines = profile_placement(frame)
    assert any(line.startswith("block: profile fast") and "speedup over accurate" in line
               for line in lines)


def test_tradeoff_command(tiny_mesh, tmp_path):
    from typer.testing import CliRunner

    from physcomp_cli.app import app

    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["tradeoff", str(tiny_mesh), "-o", str(out), "--knobs", "tol",
                                      "--tols", "1e-3,1e-8", "--profiles", "fast", "--E", "5e4"])
    assert result.exit_code == 0, result.output
    assert "Pareto" in result.output and "profile fast" in result.output
    csv = pd.read_csv(out / "tradeoff.csv")
    assert list(csv.columns) == COLUMNS
    assert np.isfinite(csv[ERROR_COLUMNS].to_numpy(dtype=float)).all()
    assert (out / "tradeoff.png").is_file()


def test_tradeoff_command_bad_knob_is_one_line(tiny_mesh, tmp_path):
    from typer.testing import CliRunner

    from physcomp_cli.app import app

    result = CliRunner().invoke(app, ["tradeoff", str(tiny_mesh), "-o", str(tmp_path),
                                      "--knobs", "mesh_size"])
    assert result.exit_code == 1
    assert "unknown knob" in result.output and "Traceback" not in result.output


def test_a_failing_setting_is_a_failed_row_not_a_crash(tiny_mesh, tmp_path):
    # One Newton iteration cannot reach equilibrium: every point (reference included) fails.
    settings = TradeoffSettings(knobs=("tol",), tols=(1e-6,), profiles=(),
                                overrides={"solver": {"max_iter": 1}})
    frame = run_tradeoff([tiny_mesh], tmp_path, material=Material(E=5e4), settings=settings)
    csv = pd.read_csv(tmp_path / "tradeoff.csv")
    assert (csv["status"] == "failed").all() and csv["error"].str.contains("converge").all()
    assert csv[ERROR_COLUMNS].isna().all().all()          # empty cells, no made-up numbers
    assert not frame["pareto"].any()
    assert (tmp_path / "tradeoff.png").is_file()
