"""The evaluate stage end to end on small meshes, its files, and the e547 reference example."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from conftest import E547, box_mesh, evaluate_one as evaluate
from physcomp.fem.material import Material
from physcomp.metrics import EvaluateSettings
from physcomp.fem.scene import Scene
from physcomp.fem.static import SolverSettings
from pipelines.tables import METRIC_COLUMNS, from_evaluations, read_metrics_h5, write_outputs

#: Small images keep these tests fast; the metric definitions do not depend on the size.
SMALL = EvaluateSettings(image_size=96)
#: At E = 1e12 the two terms of the stable Neo-Hookean P (mu F and lam' (J - alpha) dJ/dF, each
#: ~E) cancel to round-off ~E * 1e-16, which puts the relative residual floor near 2e-6 on these
#: small meshes, above the default tol 1e-6; 1e-5 is still far below the effects tested.
STIFF_SOLVER = SolverSettings(tol=1e-5)


def column(width=0.2, height=1.0, n=6):
    """A width x width x height column of 6-tet cubes, 2 x 2 x n cells."""
    return box_mesh(2, 2, n, size=(width, width, height))


def test_very_stiff_shape_matches_its_target_image():
    mesh = column()
    shape = evaluate("col", "M", mesh, ours=mesh, n_components=1,
                           material=Material(E=1e12), settings=SMALL, solver=STIFF_SOLVER)
    for v in shape.variants:
        assert v.row["status"] == "ok", v.row["error"]
        assert v.row["image_l1"] < 1e-3
        assert v.row["standable"] and v.row["stand_margin_m"] == pytest.approx(0.1, rel=1e-6)


def test_small_strain_stresses_do_not_depend_on_E():
    """An L-shaped bracket (bending, not only compression) under its own weight."""
    mesh = box_mesh(4, 1, 4, size=(0.8, 0.2, 0.8))
    keep = ~((mesh.vertices[mesh.tets].mean(axis=1)[:, 0] > 0.2)
             & (mesh.vertices[mesh.tets].mean(axis=1)[:, 2] < 0.6))
    used, tets = np.unique(mesh.tets[keep], return_inverse=True)
    from physcomp.mesh.tetmesh import TetMesh

    bracket = TetMesh(mesh.vertices[used], tets.reshape(-1, 4))
    vm = {}
    for E in (1e9, 1e12):
        shape = evaluate("b", "M", bracket, material=Material(E=E), settings=SMALL,
                               solver=STIFF_SOLVER)
        row = shape.variants[0]
        assert row.row["status"] == "ok", row.row["error"]
        vm[E] = row.arrays["von_mises_pa"]
    assert vm[1e9].max() > 100.0  # it carries real stress (rho g h ~ 8 kPa)
    np.testing.assert_allclose(vm[1e9], vm[1e12], rtol=1e-3, atol=1e-3 * vm[1e12].max())
    assert vm[1e9].mean() == pytest.approx(vm[1e12].mean(), rel=1e-3)


def test_fracture_curve_of_a_simulated_shape():
    shape = evaluate("col", "M", column(), material=Material(E=1e6), settings=SMALL)
    arrays = shape.variants[0].arrays
    curve = arrays["fracture_rate"]
    assert np.all(arrays["von_mises_pa"] > 0)
    assert curve[0] == 1.0 and np.all(np.diff(curve) <= 0)
    assert shape.variants[0].row["fracture_auc"] == pytest.approx(
        np.trapezoid(curve, arrays["fracture_thresholds_kpa"]))


def test_non_converged_solve_is_a_failed_row_with_the_message():
    shape = evaluate("soft", "M", column(), material=Material(E=1e3), settings=SMALL,
                           solver=SolverSettings(max_iter=1))
    row = shape.variants[0].row
    # strained past soft_strain when it stopped: what gravity does to it (collapsed), in the table
    assert row["status"] in ("failed", "collapsed") and row["converged"] is False
    assert row["error"].startswith("static solve did not converge")
    assert "\n" not in row["error"]


def test_unconstrained_scene_fails_clearly():
    shape = evaluate("free", "M", column(), scene=Scene(kind="glued", fix_below=None, contact=False),
                     settings=SMALL)
    row = shape.variants[0].row
    assert row["status"] == "failed" and "no vertex is fixed" in row["error"]


def test_rows_carry_both_standability_verdicts():
    """An upright column stands by both verdicts; a column leaning past its base by neither."""
    upright = evaluate("up", "M", column(0.01, 0.05), material=Material(E=1e9),
                             settings=SMALL).variants[0].row
    lean = column(0.01, 0.05)
    from physcomp.mesh.tetmesh import TetMesh

    x = lean.vertices.copy()
    x[:, 0] += 0.3 * x[:, 2]  # the centre of mass 7.5 mm past the 1 cm base's centre
    leaning = evaluate("lean", "M", TetMesh(x, lean.tets), material=Material(E=1e9),
                             settings=SMALL).variants[0].row
    assert upright["status"] == leaning["status"] == "ok"
    assert upright["standable"] and upright["standable_dynamic"]
    assert upright["dynamic_tilt_deg"] < 1.0
    assert not leaning["standable"] and not leaning["standable_dynamic"]
    assert leaning["dynamic_tilt_deg"] > 20.0


def asymmetric_block():
    """A tet block with cells removed so that no view has a mirror twin."""
    from physcomp.mesh.tetmesh import TetMesh

    mesh = box_mesh(3, 2, 3, size=(0.03, 0.02, 0.03))
    c = mesh.vertices[mesh.tets].mean(axis=1)
    keep = ~(((c[:, 0] > 0.01) & (c[:, 2] > 0.01) & (c[:, 1] > 0.01))
             | ((c[:, 0] < 0.02) & (c[:, 2] > 0.02)))
    used, tets = np.unique(mesh.tets[keep], return_inverse=True)
    return TetMesh(mesh.vertices[used], tets.reshape(-1, 4))


def test_a_picture_s_view_is_searched_and_used_for_both_variants(tmp_path):
    """The target picture is a render of the shape from a view off the search grid, with a
    perspective camera: the rows record that view (source 'search'), and both variants are
    rendered from it (a stiff shape matches its picture: IoU ~1).  A manifest view is used as
    given (source 'manifest'); without a picture the default view (source 'default')."""
    from PIL import Image

    from physcomp.metrics.render import render
    from physcomp.metrics.view import View

    block = asymmetric_block()
    truth = View(130.0, 20.0, 2.0)
    rgb, _ = render(block.vertices, block.boundary_faces(), truth.camera(block.vertices), 300)
    Image.fromarray(np.round(rgb * 255).astype(np.uint8)).save(tmp_path / "photo.png")
    stiff = dict(material=Material(E=1e10), settings=SMALL, solver=STIFF_SOLVER)
    searched = evaluate("b", "M", block, ours=block, image_path=tmp_path / "photo.png",
                              **stiff)
    for v in searched.variants:
        row = v.row
        assert row["status"] == "ok", row["error"]
        assert row["view_source"] == "search" and row["view_distance"] == 2.0
        assert abs(row["view_azimuth_deg"] - 130.0) <= 3.0
        assert abs(row["view_elevation_deg"] - 20.0) <= 3.0
        assert row["mask_iou"] > 0.95 and 0.0 <= row["image_l1"] < 0.05
    given = evaluate("b", "M", block, image_path=tmp_path / "photo.png",
                           view=View(10.0, 5.0, None), **stiff).variants[0].row
    assert given["view_source"] == "manifest" and given["view_azimuth_deg"] == 10.0
    assert given["view_distance"] is None
    assert given["mask_iou"] < searched.variants[0].row["mask_iou"]
    default = evaluate("b", "M", block, **stiff).variants[0].row
    assert (default["view_source"], default["view_azimuth_deg"],
            default["view_elevation_deg"]) == ("default", 0.0, 0.0)
    assert default["mask_iou"] > 0.99  # against its own render


def test_summary_reports_both_standable_percentages_and_their_agreement():
    from pipelines.tables import metrics_frame, summary_table, summary_markdown

    verdicts = [(True, True), (True, False), (False, False), (False, False)]
    rows = [{"shape_id": f"s{i}", "method": "M", "variant": "baseline", "status": "ok",
             "standable": a, "standable_dynamic": b, "mask_iou": 0.5 + 0.1 * i}
            for i, (a, b) in enumerate(verdicts)]
    rows.append({"shape_id": "x", "method": "M", "variant": "baseline", "status": "failed"})
    summary = summary_table(metrics_frame(rows)).iloc[0]
    assert summary["standable_pct"] == 50.0 and summary["standable_dynamic_pct"] == 25.0
    assert summary["stand_agreement_pct"] == 75.0
    assert summary["mask_iou_mean"] == pytest.approx(0.65)
    md = summary_markdown(summary_table(metrics_frame(rows)))
    assert "Standable (%) ↑ polygon / rigid" in md and "Agree (%)" in md
    assert "| 50.0 / 25.0 | 75.0 |" in md


def test_summary_reports_the_shares_beyond_and_within_the_margin_tolerance():
    from pipelines.tables import metrics_frame, summary_table, summary_markdown

    verdicts = ["stands", "stands", "marginal", "topples"]
    rows = [{"shape_id": f"s{i}", "method": "M", "variant": "baseline", "status": "ok",
             "standable": v == "stands", "standable_dynamic": True, "stand_verdict": v}
            for i, v in enumerate(verdicts)]
    summary = summary_table(metrics_frame(rows))
    assert summary.loc[0, "stands_pct"] == 50.0 and summary.loc[0, "marginal_pct"] == 25.0
    assert "| 50.0 / 25.0 |" in summary_markdown(summary)


def test_summary_counts_the_E_taken_and_the_optimize_statuses_per_method():
    from pipelines.tables import metrics_frame, summary_table, summary_latex, summary_markdown

    taken = [("a", 5e4, "converged"), ("b", 5e5, "converged"), ("c", 5e4, "cannot_stand"),
             ("d", 5e4, None)]
    rows = []
    for sid, E, status in taken:
        rows.append({"shape_id": sid, "method": "M", "variant": "baseline", "status": "ok",
                     "standable": True, "standable_dynamic": True, "E": E})
        rows.append({"shape_id": sid, "method": "M", "variant": "ours", "E": E,
                     "status": "ok" if status else "failed", "standable": True,
                     "standable_dynamic": True, "optimize_status": status})
    summary = summary_table(metrics_frame(rows))
    base, ours = summary.to_dict("records")
    assert base["E_taken"] == ours["E_taken"] == "5e+04 (3), 5e+05 (1)"
    assert ours["optimize_status_counts"] == "converged (2), cannot_stand (1)"
    assert (ours["n_converged"], ours["n_cannot_stand"], ours["n_thin"]) == (2, 1, 0)
    assert base["optimize_status_counts"] == "" and base["n_converged"] is None
    md = summary_markdown(summary)
    assert "| 5e+04 (3), 5e+05 (1) | converged (2), cannot_stand (1) | 3/0/1 (3) |" in md
    assert r"converged (2), cannot\_stand (1)" in summary_latex(summary)


@pytest.fixture(scope="module")
def two_shapes():
    """An ok shape (baseline and ours) and a failed one."""
    ok = evaluate("col", "A", column(), ours=column(height=0.8), n_components=3,
                  material=Material(E=1e7), settings=SMALL, recorded_settings={"size_m": 1.0})
    bad = evaluate("bad", "B", column(), scene=Scene(kind="glued", fix_below=None, contact=False),
                   n_components=1, settings=SMALL)
    return from_evaluations([ok, bad])


def test_hdf5_round_trip(tmp_path, two_shapes):
    """Everything comes back, in the order written (not alphabetical: 'bad' follows 'col')."""
    data = two_shapes
    write_outputs(tmp_path, data)
    back = read_metrics_h5(tmp_path / "metrics.h5")
    pd.testing.assert_frame_equal(back.frame, data.frame)
    assert back.arrays.keys() == data.arrays.keys()
    for key, arrays in data.arrays.items():
        assert back.arrays[key].keys() == arrays.keys()
        for name, array in arrays.items():
            atol = 0.5 / 255 if name == "image" else 0.0
            np.testing.assert_allclose(back.arrays[key][name], array, atol=atol, err_msg=name)
    assert back.provenance == data.provenance
    made = back.provenance["col"]
    assert made["settings"]["material"]["E"] == 1e7 and made["settings"]["size_m"] == 1.0
    assert made["versions"]["numpy"] == np.__version__ and made["host"]["cpus"] >= 1
    assert back.extra[("col", "ours")]["iterations"] == data.extra[("col", "ours")]["iterations"]
    np.testing.assert_allclose(back.targets["col"], data.targets["col"], atol=0.5 / 255)


def test_csv_columns_and_no_nan(tmp_path, two_shapes):
    write_outputs(tmp_path, two_shapes)
    text = (tmp_path / "metrics.csv").read_text()
    assert "nan" not in text.lower()
    metrics = pd.read_csv(tmp_path / "metrics.csv", keep_default_na=False, dtype=str)
    assert tuple(metrics.columns) == METRIC_COLUMNS
    assert list(metrics["variant"]) == ["baseline", "ours", "baseline"]
    failed = metrics[metrics["status"] == "failed"].iloc[0]
    assert failed["error"] and failed["mean_von_mises_kpa"] == "" and failed["image_l1"] == ""
    assert failed["E"] != "" and failed["n_tets"] != ""
    summary = pd.read_csv(tmp_path / "summary.csv", keep_default_na=False, dtype=str)
    assert list(zip(summary["method"], summary["variant"])) == [("A", "baseline"), ("A", "ours"),
                                                                 ("B", "baseline")]
    assert summary.loc[0, "n_components_mean"] == "3.0" and summary.loc[0, "standable_pct"] == "100.0"
    assert summary.loc[2, "n_failed"] == "1" and summary.loc[2, "image_l1_render_mean"] == ""
    assert "nan" not in (tmp_path / "summary.csv").read_text().lower()
    md = (tmp_path / "summary.md").read_text()
    assert "| A | baseline |" in md and "Standable (%)" in md
    assert r"\begin{tabular}" in (tmp_path / "summary.tex").read_text()
    curves = pd.read_csv(tmp_path / "fracture_curves.csv")
    assert len(curves) == 2 * 101 and set(curves["variant"]) == {"baseline", "ours"}
    for name in ("fracture_curves.png", "images/col.png", "images/bad.png"):
        assert (tmp_path / name).stat().st_size > 1000


# --- the reference example (real data) -------------------------------------------------------------

def _e547(shared_data, name):
    from physcomp.mesh.io import read_tetmesh

    return read_tetmesh(E547 / f"{name}.veg")


def test_e547_reference_images_rank_opt_above_static(shared_data):
    """Image L1 against the target (reconstruct_res as depicted): opt.veg beats static_eq_debug."""
    from physcomp.metrics import image_l1
    from physcomp.metrics.render import frame_camera, render

    target = _e547(shared_data, "reconstruct_res")
    faces = target.boundary_faces()
    camera = frame_camera(target.vertices)
    size = EvaluateSettings().image_size
    image, _ = render(target.vertices, faces, camera, size)
    l1 = {name: image_l1(render(_e547(shared_data, name).vertices, faces, camera, size)[0], image)
          for name in ("opt", "static_eq_debug")}
    assert l1["opt"] < 0.25 * l1["static_eq_debug"]


@pytest.mark.slow
def test_e547_baseline_reproduces_the_reference_forward_solve(shared_data):
    base = _e547(shared_data, "reconstruct_res")
    shape = evaluate("e547", "ref", base, material=Material(E=5e5, nu=0.45, rho=1000),
                     scene=Scene(kind="glued", contact=False))
    v = shape.variants[0]
    assert v.row["status"] == "ok", v.row["error"]
    reference = _e547(shared_data, "static_eq_debug").vertices
    err = np.linalg.norm(v.arrays["static_vertices"] - reference, axis=1).max()
    assert err < 5e-3 * np.linalg.norm(reference - base.vertices, axis=1).max()
    fixed = np.loadtxt(E547 / "fixed.txt", dtype=int)
    assert np.array_equal(np.nonzero(base.vertices[:, 2] < base.vertices[:, 2].min() + 5e-3)[0],
                          np.sort(fixed))


# --- the command line ------------------------------------------------------------------------------

def test_cli_evaluate_writes_every_file_and_reports_failures(tmp_path):
    from typer.testing import CliRunner

    from physcomp.mesh.io import write_vtu
    from physcomp_cli.app import app

    write_vtu(tmp_path / "col.vtu", column())
    (tmp_path / "manifest.yaml").write_text(
        "defaults:\n  material: {E: 1.0e+7}\n  camera: {margin: 0.2}\n"
        "entries:\n"
        "  - {id: col, method: A, path: col.vtu}\n"
        "  - {id: gone, method: B, path: missing.obj}\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["evaluate", str(tmp_path / "manifest.yaml"), "-o", str(out)])
    assert result.exit_code == 1, result.output  # an entry failed; the others are written
    assert "gone" in result.output
    for name in ("metrics.csv", "metrics.h5", "summary.csv", "summary.md", "summary.tex",
                 "fracture_curves.csv", "fracture_curves.png", "images/col.png"):
        assert (out / name).is_file(), name
    metrics = pd.read_csv(out / "metrics.csv", keep_default_na=False, dtype=str)
    assert tuple(metrics.columns) == METRIC_COLUMNS
    ok = metrics[metrics["shape_id"] == "col"]
    assert list(ok["variant"]) == ["baseline"] and ok["status"].iloc[0] == "ok"
    assert float(ok["E"].iloc[0]) == 1e7
    gone = metrics[metrics["shape_id"] == "gone"]
    assert set(gone["status"]) == {"failed"} and all("missing.obj" in e for e in gone["error"])
    made = read_metrics_h5(out / "metrics.h5").provenance["col"]
    assert made["settings"]["evaluate"]["camera"]["margin"] == 0.2
    assert made["inputs"]["mesh"]["file"] == str(tmp_path / "col.vtu")
    # Re-evaluating the run folder reuses its manifest and its current results.
    (out / "metrics.csv").unlink()
    again = CliRunner().invoke(app, ["evaluate", str(out)])
    assert again.exit_code == 1 and (out / "metrics.csv").is_file()
    assert "entry col: tetrahedralize cached; material cached; optimize not run; " \
        "evaluate cached" in \
        (out / "run.log").read_text()


def test_cli_evaluate_bad_manifest_is_one_line(tmp_path):
    from typer.testing import CliRunner

    from physcomp_cli.app import app

    (tmp_path / "manifest.yaml").write_text("entries: 3\n")
    result = CliRunner().invoke(app, ["evaluate", str(tmp_path / "manifest.yaml"), "-o",
                                      str(tmp_path / "out")])
    assert result.exit_code == 1
    assert "manifest.yaml" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("scale", [1.0, 0.05])
def test_shape_sinking_through_the_ground_is_a_failed_row(scale):
    """A soft arm cantilevered from a small foot droops below the ground: no metrics for it.
    The bound is relative to the size: the same arm at 5 cm with E scaled alike (the same
    shape of equilibrium: sag / size ~ rho g size / E) fails alike."""
    from physcomp.mesh.tetmesh import TetMesh

    mesh = box_mesh(10, 1, 2, size=(1.0, 0.1, 0.1))
    centroids = mesh.vertices[mesh.tets].mean(axis=1)
    keep = ~((centroids[:, 0] > 0.1) & (centroids[:, 2] < 0.05))
    used, tets = np.unique(mesh.tets[keep], return_inverse=True)
    arm = TetMesh(mesh.vertices[used] * scale, tets.reshape(-1, 4))
    scene = Scene(kind="glued", fix_below=5e-3 * scale, contact=False)
    soft = evaluate("arm", "M", arm, material=Material(E=2e4 * scale), settings=SMALL,
                          scene=scene)
    row = soft.variants[0].row
    assert row["status"] == "failed" and row["converged"] is True
    assert "below the ground" in row["error"] and row["image_l1"] is None
    stiff = evaluate("arm", "M", arm, material=Material(E=1e8 * scale), settings=SMALL,
                           scene=scene)
    assert stiff.variants[0].row["status"] == "ok"
    # A static shape 0.5e-3 of the size below the ground passes, 2e-3 fails (ground_tol 1e-3).
    x = stiff.variants[0].arrays["static_vertices"]
    from physcomp.metrics.evaluation import _sinks_through_ground

    fixed = np.zeros(len(x), bool)
    for depth, fails in ((0.5e-3, False), (2e-3, True)):
        low = x.copy()
        low[np.argmin(x[:, 2]), 2] = arm.vertices[:, 2].min() - depth * scale
        assert bool(_sinks_through_ground(arm, low, fixed, Material(), SMALL)) == fails
