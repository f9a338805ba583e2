"""The Young's-modulus ablation (the paper's ablation figure): one shape, several values of E.

:func:`run_ablation` tetrahedralizes the input once (pipelines.tetrahedralize, normalized to
the settings' ``size_m`` unless one is given), then for each E of ``E_values``, with the
material's nu and rho:

- the optimize stage (pipelines.optimize.optimize_file, the task ``match`` or ``both``): the
  rest shape whose stress-free static shape under gravity is the target;
- the evaluate stage's metrics (pipelines.evaluate.evaluate_shape) of the baseline (the
  tetrahedralized shape as its own rest shape) and of ours (the rest shape simulated
  stress-free), both at that E, against one target (the picture or a render of the target
  geometry) from one view (searched once where a picture is given).

The paper's claim: the rest shapes differ (the softer, the more they are pre-deformed against
gravity) while their static shapes all match the image.  ``ablation.csv`` measures both per
row: ``rest_change_rms_m`` (the rest shape's RMS vertex distance from the target; 0 for the
baseline, whose rest shape is the target) and ``static_rms_m`` (the static shape's, as the
evaluate stage solves it: the baseline's sag, ours' matching error; ours' solve starts from
the target where ``evaluate.warm_start_ours``, so a rest shape whose equilibrium the target is
to the solver's tolerance gives 0), beside ours' ``optimize_rms_m`` (the optimize stage's own
figure, ``final_rms_m`` of its summary: a cold solve from the rest shape where
``optimize.verify_cold``).  ``ablation.png`` draws one column per E: the rest shape
on top, its static shape below, rendered (physcomp.metrics.render) from the target's view with
one camera framing every panel's shape, the target geometry's silhouette outlined.

With the task ``both`` a shape that does not stand may be carved (physcomp.inverse.carve):
ours' row then gives ``carved_volume_fraction``, ``mass_after_kg`` and the carving's own
time ``carve_s`` (part of ``optimize_s``), its RMS figures are over its vertices that are the
target's (the outer surface), and the softer and hollower the body, the higher its mean
stress for the same weight carried (``mean_von_mises_kpa`` beside the baseline's).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
import pandas as pd

from physcomp.errors import PhyscompError
from physcomp.fem.material import Material, load_material
from physcomp.inverse.carve import on_input, outer_faces
from physcomp.inverse.rest_shape import rms
from physcomp.mesh.io import (INPUT_VERTEX, atomic_output, ensure_folder, mesh_kind, read_point_data,
                              read_tetmesh, write_text)
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.evaluation import Conditions, Target
from physcomp.metrics.render import render
from pipelines.ablation_settings import (ABLATION_TASKS,  # noqa: F401 (re-exported)
                                         AblationSettings, _pascal)
from pipelines.checks import input_file, writable_folder
from pipelines.config import PipelineSettings, load_settings, shape_settings
from pipelines.evaluate import (BASELINE, OURS, ShapeInputs, evaluate_shape, ours_inputs,
                                target_view, view_columns)
from pipelines.optimize import optimize_file
from pipelines.provenance import provenance
from pipelines.store import one_line, to_json
from pipelines.tetrahedralize import tetrahedralize_file

#: Metrics copied from the evaluate stage's rows (pipelines.tables.METRIC_COLUMNS).
METRICS = ("mean_von_mises_kpa", "standable", "stand_margin_m", "standable_dynamic",
           "dynamic_tilt_deg", "image_l1", "mask_iou", "fracture_auc")
#: The columns of ablation.csv, in order.
COLUMNS = ("E", "variant", "status", "error", *METRICS, "rest_change_rms_m", "static_rms_m",
           "optimize_rms_m", "optimize_status", "lever", "carved_volume_fraction",
           "mass_after_kg", "carve_s", "optimize_s", "evaluate_s", "wall_s")


def resolved_settings(settings: AblationSettings,
                      scene: Mapping | None = None) -> PipelineSettings:
    """The pipeline settings of every run: the profile with the overrides, the ``scene``
    overrides (--fixed, --fix-below, --contact), the task and the size (ConfigError when
    bad)."""
    base = load_settings(settings.profile, settings.overrides)
    size = base.size_m if settings.size_m is None else settings.size_m
    return dataclasses.replace(shape_settings(base, scene=scene, optimize={"task": settings.task},
                                              where="ablation"), size_m=size)


@dataclass(eq=False)
class _Run:
    """One E: its csv rows and the shapes its figure column draws."""

    E: float
    rows: list[dict]
    rest: np.ndarray | None
    """Ours' rest shape (N', 3) [m], None where the optimization failed."""
    static: np.ndarray | None
    """Ours' static shape (N', 3) [m], None where its evaluation failed."""
    faces: np.ndarray | None
    """Ours' outer boundary triangles (F, 3) (a carved body's void left out)."""
    summary: dict | None
    """The optimize stage's summary (without its provenance), None where it failed."""


def _variant_row(E: float, variant, target: np.ndarray, rest: np.ndarray | None,
                 input_vertex: np.ndarray | None = None) -> dict:
    """The csv row of one evaluated variant (metrics, both RMS figures, its evaluate time);
    a carved rest shape's figures over its vertices that are the target's
    (``input_vertex``: physcomp.inverse.carve.on_input)."""
    r = variant.row
    row = {"E": E, "variant": r["variant"], "status": r["status"], "error": r["error"],
           **{m: r.get(m) for m in METRICS}, "evaluate_s": variant.extra.get("wall_s")}
    if rest is not None:
        row["rest_change_rms_m"] = rms(*_matched(rest, target, input_vertex))
    if r["status"] == "ok":
        row["static_rms_m"] = rms(*_matched(variant.arrays["static_vertices"], target,
                                            input_vertex))
    return row


def _matched(points: np.ndarray, target: np.ndarray, input_vertex) -> tuple:
    """(the points that are target vertices, those target vertices)."""
    mine, idx = on_input(points, input_vertex)
    return mine, target[idx]


def _optimize_columns(summary: dict | None) -> dict:
    """Ours' columns from the optimize stage's summary (None: the stage failed)."""
    if summary is None:
        return {"optimize_status": "failed", "lever": "", "optimize_rms_m": None}
    return {"optimize_status": summary["optimize_status"], "lever": summary.get("lever", ""),
            "optimize_rms_m": summary["final_rms_m"],
            **{k: summary.get(k) for k in ("carved_volume_fraction", "mass_after_kg", "carve_s")}}


def run_one(E: float, shape: ShapeInputs, workdir: Path, *, material: Material,
            settings: PipelineSettings) -> _Run:
    """Optimize and evaluate the shape at Young's modulus E [Pa] (rows baseline and ours):
    ``shape`` names it, holds its tet mesh (written as WORKDIR/mesh.vtu), raw component
    count, picture and view.

    An optimization that fails (a PhyscompError: no convergence, ...) gives a failed ours row
    with its one-line error; the baseline row is evaluated all the same."""
    mat, mesh = load_material({"E": float(E)}, base=material), shape.baseline
    outdir = workdir / f"E_{_pascal(E)}"
    t0 = time.perf_counter()
    try:
        summary = optimize_file(workdir / "mesh.vtu", outdir, material=mat, scene=settings.scene,
                                settings=settings.optimize, solver=settings.solver)
        rest = read_tetmesh(outdir / "rest.vtu")
        source = read_point_data(outdir / "rest.vtu", INPUT_VERTEX)
        failure = ""
    except PhyscompError as exc:
        summary, rest, source, failure = None, None, None, one_line(exc)
    optimize_s = time.perf_counter() - t0
    shape = evaluate_shape(dataclasses.replace(shape, ours=rest, **(
                               {} if rest is None else ours_inputs(outdir / "rest.vtu"))),
                           Conditions(mat, settings.scene, settings.solver, settings.evaluate))
    rows = [_variant_row(E, v, mesh.vertices, mesh.vertices, None)
            if v.row["variant"] == BASELINE else _variant_row(E, v, mesh.vertices, rest.vertices,
                                                              source)
            for v in shape.variants]
    if rest is None:
        rows.append({"E": E, "variant": OURS, "status": "failed",
                     "error": f"optimize: {failure}"})
    rows[1].update(optimize_s=optimize_s, **_optimize_columns(summary))
    for row in rows:
        row["wall_s"] = (row.get("evaluate_s") or 0.0) + (row.get("optimize_s") or 0.0)
    static = next((v.arrays["static_vertices"] for v in shape.variants
                   if v.row["variant"] == OURS and v.row["status"] == "ok"), None)
    return _Run(float(E), rows, None if rest is None else rest.vertices, static,
                None if rest is None else outer_faces(rest.tets, source),
                None if summary is None else {k: v for k, v in summary.items()
                                              if k != "provenance"})


def run_ablation(path: str | Path, outdir: str | Path, *, material: Material = Material(),
                 scene: Mapping | None = None, settings: AblationSettings = AblationSettings(),
                 image: str | Path | None = None,
                 progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Run the ablation on the mesh at ``path``; write OUT/ablation.csv (columns
    :data:`COLUMNS`, two rows per E), OUT/ablation.png and OUT/ablation.json (provenance: the
    ablation, material, scene overrides and resolved pipeline settings, input digests; the
    mesh, the view and each E's optimize summary); return the table.

    material: nu and rho of every run (its E is replaced by each of ``settings.E_values``);
    scene: overrides of the profile's Scene; image: the target picture (default: a render
    of the target geometry).  Work files (the tet mesh, each E's optimize output) go to
    OUT/work/.  The input, the picture, the output folder and the settings are checked
    before the mesh is made."""
    path = input_file(path)
    mesh_kind(path)
    image = None if image is None else input_file(image)
    s = resolved_settings(settings, scene)
    outdir = writable_folder(outdir)
    workdir = ensure_folder(outdir / "work")
    t0 = time.perf_counter()
    record = tetrahedralize_file(path, workdir / "mesh.vtu", s.tetrahedralize, up=settings.up,
                                 size_m=s.size_m)
    mesh_s = time.perf_counter() - t0
    mesh = read_tetmesh(workdir / "mesh.vtu")
    target = target_view(mesh, s.evaluate, image)
    runs = []
    for E in settings.E_values:
        if progress:
            progress(f"{path.stem}: E = {_pascal(E)} Pa")
        runs.append(run_one(E, ShapeInputs(path.stem, "ablation", mesh,
                                           n_components=record["n_components"],
                                           image_path=image, view=target.view),
                            workdir, material=material, settings=s))
    frame = pd.DataFrame([row for run in runs for row in run.rows]).reindex(columns=COLUMNS)
    write_text(outdir / "ablation.csv", frame.to_csv(index=False))
    plot_ablation(frame, runs, mesh, target, s, settings, outdir / "ablation.png")
    write_text(outdir / "ablation.json", to_json({
        "provenance": provenance({"ablation": settings, "material": material,
                                  "scene": dict(scene or {}), "pipeline": s},
                                 {"mesh": path, "image": image,
                                  "fixed_vertices": (scene or {}).get("fixed_vertices")}),
        "mesh": {"size_m": s.size_m, "mesh_s": mesh_s,
                 **{k: record[k] for k in ("n_vertices", "n_tets", "n_components",
                                           "mesher_name", "bbox_extent_m")}},
        "view": {**view_columns(target), "search_iou": target.search_iou},
        "runs": {_pascal(run.E): run.summary for run in runs},
        "total_s": time.perf_counter() - t0}))
    return frame


def _mm(value) -> str:
    return "-" if value is None or pd.isna(value) else f"{value * 1e3:.3g} mm"


def _yes(value) -> str:
    return "-" if value is None or pd.isna(value) else ("yes" if bool(value) else "no")


def _carved(ours) -> str:
    """', carved N %' where ours' rest shape is hollow."""
    f = ours.get("carved_volume_fraction")
    return f", carved {100 * f:.0f} %" if f is not None and not pd.isna(f) and f > 0 else ""


def _titles(frame: pd.DataFrame, E: float) -> tuple[str, str]:
    """The titles of one column: (rest panel, static panel)."""
    rows = frame[frame["E"] == E].set_index("variant")
    base, ours = rows.loc[BASELINE], rows.loc[OURS]
    top = f"E = {_pascal(E)} Pa\nrest change {_mm(ours['rest_change_rms_m'])} RMS"
    sag = f"baseline sag {_mm(base['static_rms_m'])} RMS"
    if ours["status"] != "ok":
        return top, f"ours failed\n{sag}"
    bottom = (f"static: {_mm(ours['static_rms_m'])} RMS from target\n"
              f"(optimize: {_mm(ours['optimize_rms_m'])})\n{sag}\n"
              f"{ours['mean_von_mises_kpa']:.3g} kPa, L1 {ours['image_l1']:.4f}, "
              f"IoU {ours['mask_iou']:.3f}\n"
              f"stands {_yes(ours['standable'])}, rigid {_yes(ours['standable_dynamic'])}; "
              f"{ours['optimize_status']}{_carved(ours)}")
    return top, bottom


def plot_ablation(frame: pd.DataFrame, runs: list[_Run], mesh: TetMesh, target: Target,
                  s: PipelineSettings, settings: AblationSettings, path: Path) -> None:
    """ablation.png: one column per run, its rest shape on top and its static shape below.

    Every panel is rendered with one camera: the target's view framing every shape drawn
    (the target and each run's rest and static shapes), so that the panels compare pixel for
    pixel; the target geometry's silhouette is outlined in each.  A run whose shape is
    missing (failed) shows its title over an empty panel."""
    # heavy (matplotlib): loaded for plots only
    import matplotlib

    matplotlib.use("Agg")
    # heavy (matplotlib): loaded for plots only
    import matplotlib.pyplot as plt

    faces = mesh.boundary_faces()
    shown = [mesh.vertices] + [x for run in runs for x in (run.rest, run.static) if x is not None]
    camera = target.view.camera(np.concatenate(shown), s.evaluate.camera)
    outline = render(mesh.vertices, faces, camera, settings.panel_px)[1]
    n = len(runs)
    width = settings.panel_inches
    fig, axes = plt.subplots(2, n, figsize=(width * n, 2.0 * width + 1.6), squeeze=False)
    for col, run in enumerate(runs):
        for ax, shape, title in zip(axes[:, col], (run.rest, run.static), _titles(frame, run.E)):
            if shape is not None:
                ax.imshow(render(shape, run.faces, camera, settings.panel_px)[0])
            else:
                ax.imshow(np.ones((settings.panel_px, settings.panel_px, 3)))
            ax.contour(outline.astype(float), levels=[0.5], colors=settings.outline_color,
                       linewidths=0.8)
            ax.set_title(title, fontsize=7)
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].set_ylabel("rest shape (fabricated)", fontsize=8)
    axes[1, 0].set_ylabel("static shape under gravity", fontsize=8)
    fig.suptitle(f"Young's modulus ablation ({s.optimize.task}; target silhouette in "
                 f"{settings.outline_color.removeprefix('tab:')})", fontsize=9)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=settings.dpi, format="png")
    plt.close(fig)
