"""physcomp ablation: the rest shapes differ with E, their static shapes all match the target."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import box_mesh
from PIL import Image
from typer.testing import CliRunner

from physcomp.errors import ConfigError, InputError
from physcomp.mesh.io import read_tetmesh, write_vtu
from physcomp.mesh.tetmesh import TetMesh
from physcomp_cli.app import app
from pipelines.ablation import COLUMNS, AblationSettings, resolved_settings, run_ablation
from pipelines.config import load_settings

E_VALUES = (1e4, 1e5, 1e6)
SIZE_M = 0.05            # the SPEC's size: at it a 1e4 Pa tee sags millimetres, not a collapse
FAST = AblationSettings(E_values=E_VALUES, profile="fast", size_m=SIZE_M)


@pytest.fixture(scope="module")
def tee(tmp_path_factory):
    """A T of 48 tets (a post 1 wide carrying arms 2 long on each side), as a tet-mesh file
    whose units are normalized away: under gravity the arms droop and the post shortens."""
    m = box_mesh(5, 1, 4, size=(5.0, 1.0, 4.0))
    c = m.vertices[m.tets].mean(axis=1)
    keep = ~(((c[:, 0] < 2) | (c[:, 0] > 3)) & (c[:, 2] < 3))
    path = tmp_path_factory.mktemp("ablation") / "tee.vtu"
    write_vtu(path, TetMesh(m.vertices, m.tets[keep]))
    return path


@pytest.fixture(scope="module")
def tee_run(tee, tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation_out")
    return out, run_ablation(tee, out, settings=FAST)


def test_softer_rest_shapes_change_more_and_every_static_shape_matches(tee_run):
    _, frame = tee_run
    assert (frame["status"] == "ok").all(), frame["error"].tolist()
    ours = frame[frame["variant"] == "ours"].sort_values("E")
    base = frame[frame["variant"] == "baseline"].sort_values("E")
    change, sag = ours["rest_change_rms_m"].to_numpy(), base["static_rms_m"].to_numpy()
    # The softer the material, the farther the rest shape is pre-deformed from the target.
    assert np.all(np.diff(change) < 0) and change[-1] > 0
    # Linear elasticity at the stiff end: displacement ~ 1/E (a tenfold E, a tenth the change).
    np.testing.assert_allclose(change[1] / change[2], 10.0, rtol=0.05)
    # ... and the rest change undoes the baseline's sag, of about its size.
    np.testing.assert_allclose(change, sag, rtol=0.1)
    # Every static shape is the target, to the tolerance at which the stage calls it converged.
    tol = load_settings("fast").optimize.verify_rms_tol * SIZE_M
    assert (ours["optimize_status"] == "converged").all()
    assert (ours["static_rms_m"] <= tol).all() and (ours["optimize_rms_m"] <= tol).all()
    assert sag.min() > 30 * tol                                      # the baseline's is not
    assert (ours["image_l1"] <= base["image_l1"].to_numpy()).all()
    assert (base["rest_change_rms_m"] == 0).all()


def test_ablation_files(tee_run, tee):
    out, frame = tee_run
    csv = pd.read_csv(out / "ablation.csv")
    assert list(csv.columns) == list(COLUMNS)
    assert csv["E"].tolist() == [E for E in E_VALUES for _ in range(2)]
    assert csv["variant"].tolist() == ["baseline", "ours"] * len(E_VALUES)
    assert (csv["wall_s"] > 0).all()
    with Image.open(out / "ablation.png") as png:                    # one column per E
        assert png.size == (round(FAST.panel_inches * len(E_VALUES) * FAST.dpi),
                            round((2 * FAST.panel_inches + 1.6) * FAST.dpi))
    record = json.loads((out / "ablation.json").read_text())
    assert record["provenance"]["inputs"]["mesh"]["sha256"]
    assert record["provenance"]["settings"]["ablation"]["E_values"] == list(E_VALUES)
    assert record["mesh"]["size_m"] == SIZE_M
    assert set(record["runs"]) == {"1e4", "1e5", "1e6"}
    assert record["runs"]["1e4"]["optimize_status"] == "converged"
    mesh = read_tetmesh(out / "work" / "mesh.vtu")                   # meshed once, normalized
    assert np.ptp(mesh.vertices, axis=0).max() == pytest.approx(SIZE_M)
    assert (out / "work" / "E_1e4" / "rest.vtu").is_file()


def test_size_comes_from_the_settings_unless_given():
    assert resolved_settings(AblationSettings()).size_m == load_settings().size_m
    assert resolved_settings(AblationSettings(profile="fast")).size_m == \
        load_settings("fast").size_m
    assert resolved_settings(AblationSettings(size_m=0.025)).size_m == 0.025
    s = resolved_settings(AblationSettings(task="both"), scene={"fix_below": 0.002})
    assert s.optimize.task == "both" and s.scene.fix_below == 0.002


@pytest.mark.parametrize("fields, message", [
    ({"E_values": ()}, "E_values is empty"),
    ({"E_values": (1e5, -1.0)}, "positive finite"),
    ({"E_values": (1e5, 1e5)}, "repeat"),
    ({"task": "stand"}, "task"),
    ({"size_m": 0.0}, "size_m"),
    ({"up": "w"}, "up"),
])
def test_bad_settings_are_config_errors(fields, message):
    with pytest.raises(ConfigError, match=message):
        AblationSettings(**fields)


def test_bad_inputs_fail_before_meshing(tee, tmp_path):
    with pytest.raises(InputError, match="no such file"):
        run_ablation(tmp_path / "missing.obj", tmp_path / "out", settings=FAST)
    with pytest.raises(InputError, match="no such file"):
        run_ablation(tee, tmp_path / "out", settings=FAST, image=tmp_path / "missing.png")
    assert not (tmp_path / "out" / "work").exists()


def test_ablation_command(tee, tmp_path):
    """The command with the profile's size (no --size-m): two stiff values that hold at either
    default scale."""
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["ablation", str(tee), "-o", str(out), "--E", "1e6,1e7",
                                      "--profile", "fast"])
    assert result.exit_code == 0, result.output
    assert "rest change m" in result.output and "ablation.png" in result.output
    csv = pd.read_csv(out / "ablation.csv")
    assert list(csv.columns) == list(COLUMNS) and (csv["status"] == "ok").all()
    ours = csv[csv["variant"] == "ours"]
    assert ours["rest_change_rms_m"].iloc[0] > ours["rest_change_rms_m"].iloc[1]
    size = load_settings("fast").size_m
    assert json.loads((out / "ablation.json").read_text())["mesh"]["size_m"] == size
    assert (out / "ablation.png").is_file()


@pytest.mark.parametrize("args, message", [
    (["--E", "1e5,soft"], "--E: expected a comma-separated list"),
    (["--E", "0"], "positive finite"),
    (["--task", "stand"], "task"),
    (["--image", "missing.png"], "no such file"),
])
def test_ablation_command_bad_input_is_one_line(tee, tmp_path, args, message):
    result = CliRunner().invoke(app, ["ablation", str(tee), "-o", str(tmp_path / "out"), *args])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert "Traceback" not in result.output and not (tmp_path / "out" / "work").exists()
