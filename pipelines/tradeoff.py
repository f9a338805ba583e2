"""Speed versus accuracy: the stages over a grid of settings, measured against the finest one.

For each mesh, :func:`run_tradeoff` runs tetrahedralize -> optimize (rest shape) -> evaluate
(baseline and ours) at every point of a grid of settings:

- one knob at a time around the ``base_profile`` (default ``paper``): ``resolution`` (the tet
  mesh profile fast|paper|fine), ``tol`` (Newton tolerance) and ``iterations`` (the Fp
  optimization budget, ``optimize.max_iter``);
- the named profiles of ``configs/profiles.yaml`` (fast, paper, accurate) as they are;
- the **reference**: the ``reference_profile`` (accurate) with every knob at its finest value
  over all the other grid points and the reference profile itself (finest resolution,
  smallest tol, largest budget).

``overrides`` apply to every point first (e.g. a cap on the optimization's wall time).

Grid points whose resolved settings coincide run once and share a row (labels joined with
``, ``); a tet-mesh input (e.g. the e547 .veg) is never re-meshed and keeps its own scale,
so the resolution knob does not apply to it.  Each row records the wall time of the stages
and, against the reference row of the same mesh, the error of each metric (SPEC section 4):

- ``*_shape_err_m``: symmetric mean surface distance [m] between the static boundary surfaces
  (the meshes of different resolutions differ, so shapes are compared as surfaces:
  the mean, over area-uniform sample points of each surface, of the exact distance to the
  other surface, averaged over both directions);
- ``*_stress_rel_err``: |mean von Mises - reference| / reference [-];
- ``*_image_l1_err``: |image L1 - reference image L1| (each against its own target) [-];
- ``*_stand_agree``: 1 where the standable verdict equals the reference's, else 0;
  ``*_margin_err_m``: |stand margin - reference margin| [m];
- ``opt_rms_m``: the optimization loss, RMS distance of the stress-free static shape of the
  optimized rest shape from the target [m] (a value, not a difference: lower is better).
- ``lever``, ``carved_volume_fraction``, ``carve_s``: the optimize stage's lever (task both:
  'carve' where the rest shape is hollow, physcomp.inverse.carve), the volume it carved and
  the carving's own time [s]; a carved ours' surface error is over its outer surface.

``baseline_*`` columns are the tetrahedralized shape simulated as its own rest shape, ``ours_*``
the optimized rest shape simulated stress-free.  A row is on the Pareto front when no other row
of its mesh is at least as fast and at least as accurate in every metric of
:data:`PARETO_COLUMNS` (and strictly better in one).
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from physcomp.errors import PhyscompError
from physcomp.fem.material import Material
from physcomp.inverse.carve import outer_faces
from physcomp.mesh.io import (INPUT_VERTEX, atomic_output, ensure_folder, mesh_kind, read_point_data,
                              read_tetmesh, write_text)
from physcomp.mesh.quality import distances_to_surface, sample_surface
from physcomp.mesh.tetrahedralize import PROFILES, load_profile
from physcomp.metrics.evaluation import Conditions
from physcomp.settings import merge, to_dict
from pipelines.checks import input_file, writable_folder
from pipelines.config import PipelineSettings, load_settings, shape_settings
from pipelines.evaluate import BASELINE, OURS, ShapeInputs, evaluate_shape
from pipelines.optimize import optimize_file
from pipelines.provenance import provenance
from pipelines.store import one_line, to_json
from pipelines.tetrahedralize import tetrahedralize_file
from pipelines.tradeoff_settings import KNOBS, TradeoffSettings  # noqa: F401 (re-exported)

#: Error columns of each variant (prefix ``baseline_`` or ``ours_``).
VARIANT_ERRORS = ("shape_err_m", "stress_rel_err", "image_l1_err", "stand_agree", "margin_err_m")
#: The columns of tradeoff.csv, in order.
COLUMNS = (["mesh", "label", "profiles", "status", "error", "resolution", "tol", "iterations",
            "n_vertices", "n_tets", "mesh_s", "optimize_s", "evaluate_s", "total_s",
            "speedup", "newton_iterations", "opt_rms_m", "lever", "carved_volume_fraction",
            "carve_s"]
           + [f"{v}_{e}" for v in (BASELINE, OURS) for e in VARIANT_ERRORS]
           + [f"{v}_{m}" for v in (BASELINE, OURS)
              for m in ("mean_von_mises_kpa", "image_l1", "standable", "stand_margin_m")]
           + ["reference", "pareto"])
#: Errors that decide the Pareto front (with total_s) and are drawn in tradeoff.png.
PARETO_COLUMNS = ("baseline_shape_err_m", "ours_shape_err_m", "ours_stress_rel_err",
                  "ours_image_l1_err", "ours_margin_err_m", "opt_rms_m")


@dataclass(frozen=True)
class GridPoint:
    """One setting of the grid: its labels and the resolved pipeline settings."""

    labels: tuple[str, ...]
    """E.g. ('tol=1e-08', 'profile=accurate'); 'reference' marks the reference."""
    settings: PipelineSettings
    resolution: str
    """Name of the tet resolution profile the settings were built from."""


def _knob_overrides(knob: str, value) -> dict:
    if knob == "resolution":
        return {"resolution": value}
    if knob == "tol":
        return {"solver": {"tol": float(value)}}
    return {"optimize": {"max_iter": int(value)}}


def _knob_values(ts: TradeoffSettings, knob: str) -> tuple:
    return {"resolution": ts.resolutions, "tol": ts.tols, "iterations": ts.iterations}[knob]


def _finest(knob: str, candidates: list[PipelineSettings]):
    """The finest value of ``knob`` over the settings of the other grid points."""
    if knob == "resolution":
        names = [_resolution_name(c) for c in candidates]
        return max((n for n in names if n in PROFILES), key=PROFILES.index, default=PROFILES[-1])
    if knob == "tol":
        return min(c.solver.tol for c in candidates)
    return max(c.optimize.max_iter for c in candidates)


def _resolution_name(settings: PipelineSettings) -> str:
    """The resolution profile (configs/tetrahedralize.yaml) the tetrahedralize section equals."""
    return next((name for name in PROFILES if load_profile(name) == settings.tetrahedralize),
                "custom")


def build_grid(ts: TradeoffSettings, tet_input: bool) -> list[GridPoint]:
    """The grid points of one mesh, the reference first; duplicates merged.

    tet_input: the mesh is already a tet mesh (the tetrahedralize settings do not apply,
    so points that differ only there are the same point).
    """
    specs = []
    for knob in ts.knobs:
        for value in _knob_values(ts, knob):
            label = f"{knob}={value:g}" if knob != "resolution" else f"{knob}={value}"
            specs.append((label, load_settings(ts.base_profile,
                                               merge(ts.overrides, _knob_overrides(knob, value)))))
    specs += [(f"profile={name}", load_settings(name, ts.overrides)) for name in ts.profiles]
    candidates = [c for _, c in specs] + [load_settings(ts.reference_profile, ts.overrides)]
    finest: dict = {}
    for knob in ts.knobs:
        finest.update(_knob_overrides(knob, _finest(knob, candidates)))
    specs.insert(0, ("reference", load_settings(ts.reference_profile, merge(ts.overrides, finest))))
    points: dict[str, GridPoint] = {}
    for label, settings in specs:
        key = _settings_key(settings, tet_input)
        if key in points:
            p = points[key]
            points[key] = GridPoint(p.labels + (label,), p.settings, p.resolution)
        else:
            points[key] = GridPoint((label,), settings, _resolution_name(settings))
    return list(points.values())


def mesh_grid(path: Path, ts: TradeoffSettings,
              scene: Mapping[str, Any] | None = None) -> list[GridPoint]:
    """The grid points of the mesh at ``path`` (:func:`build_grid`), each with the task and
    one scene: the base profile's with the ``scene`` overrides, built as ``physcomp run``
    and ``physcomp optimize`` build a shape's (pipelines.config.shape_settings).  The scene
    is the physics, the same at every point, not an accuracy knob.  Bad overrides are a
    ConfigError."""
    base = shape_settings(load_settings(ts.base_profile, ts.overrides), scene=scene,
                          where="tradeoff").scene
    return [dataclasses.replace(p, settings=shape_settings(
        p.settings, scene=to_dict(base), optimize={"task": ts.task},
        where=f"tradeoff {p.labels[0]}")) for p in build_grid(ts, mesh_kind(path) == "tets")]


def _settings_key(settings: PipelineSettings, tet_input: bool) -> str:
    data = to_dict(settings)
    data.pop("profile")
    if tet_input:
        data.pop("tetrahedralize")
        data.pop("size_m")
    return json.dumps(data, sort_keys=True)


def mean_surface_distance(va: np.ndarray, fa: np.ndarray, vb: np.ndarray, fb: np.ndarray,
                          n_samples: int = 20_000, seed: int = 0) -> float:
    """Symmetric mean distance [m] between two triangle surfaces (V (N, 3) [m], F (M, 3)).

    The mean over ``n_samples`` area-uniform points (plus the vertices) of each surface of
    the exact distance to the other surface, averaged over both directions.
    """
    pa = sample_surface(va, fa, n_samples, seed)
    pb = sample_surface(vb, fb, n_samples, seed + 1)
    return 0.5 * float(distances_to_surface(pa, vb, fb, pb).mean()
                       + distances_to_surface(pb, va, fa, pa).mean())


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_")


def _evaluate_point(mesh_id: str, tet_path: Path, workdir: Path, point: GridPoint,
                    material: Material) -> dict:
    """Optimize and evaluate one grid point; returns the raw row plus the static surfaces."""
    s = point.settings
    outdir = workdir / _slug(point.labels[0])
    t0 = time.perf_counter()
    summary = optimize_file(tet_path, outdir, material=material, scene=s.scene,
                            settings=s.optimize, solver=s.solver)
    t_opt = time.perf_counter() - t0
    baseline, ours = read_tetmesh(tet_path), read_tetmesh(outdir / "rest.vtu")
    source = read_point_data(outdir / "rest.vtu", INPUT_VERTEX)
    t0 = time.perf_counter()
    shape = evaluate_shape(ShapeInputs(mesh_id, "tradeoff", baseline, ours=ours),
                           Conditions(material, s.scene, s.solver, s.evaluate))
    t_eval = time.perf_counter() - t0
    row = {"optimize_s": t_opt, "evaluate_s": t_eval, "opt_rms_m": summary["final_rms_m"],
           "newton_iterations": summary["newton_iterations"],
           **{k: summary.get(k) for k in ("lever", "carved_volume_fraction", "carve_s")}}
    surfaces = {}
    failed = [v.row["error"] for v in shape.variants if v.row["status"] != "ok"]
    if failed:
        raise _PointFailed("; ".join(failed))
    faces = {BASELINE: baseline.boundary_faces(), OURS: outer_faces(ours.tets, source)}
    for v in shape.variants:
        name = v.row["variant"]
        for m in ("mean_von_mises_kpa", "image_l1", "standable", "stand_margin_m"):
            row[f"{name}_{m}"] = v.row[m]
        surfaces[name] = (v.arrays["static_vertices"], faces[name])
    return {"row": row, "surfaces": surfaces}


class _PointFailed(PhyscompError):
    """A grid point whose evaluation failed (the message holds the rows' errors)."""


def _errors(point: dict, ref: dict, ts: TradeoffSettings) -> dict:
    """The error columns of one point against the reference point."""
    out = {}
    for v in (BASELINE, OURS):
        r, q = point["row"], ref["row"]
        (va, fa), (vb, fb) = point["surfaces"][v], ref["surfaces"][v]
        out[f"{v}_shape_err_m"] = mean_surface_distance(va, fa, vb, fb, ts.surface_samples, ts.seed)
        stress_ref = q[f"{v}_mean_von_mises_kpa"]
        out[f"{v}_stress_rel_err"] = abs(r[f"{v}_mean_von_mises_kpa"] - stress_ref) / stress_ref
        out[f"{v}_image_l1_err"] = abs(r[f"{v}_image_l1"] - q[f"{v}_image_l1"])
        out[f"{v}_stand_agree"] = int(bool(r[f"{v}_standable"]) == bool(q[f"{v}_standable"]))
        out[f"{v}_margin_err_m"] = abs(r[f"{v}_stand_margin_m"] - q[f"{v}_stand_margin_m"])
    return out


def _prepare_mesh(path: Path, workdir: Path, point: GridPoint, cache: dict) -> tuple[Path, float]:
    """The tet mesh of ``point`` (tetrahedralized once per resolution) and its meshing time."""
    if mesh_kind(path) == "tets":
        return path, 0.0
    key = json.dumps([to_dict(point.settings.tetrahedralize), point.settings.size_m], sort_keys=True)
    if key not in cache:
        out = workdir / f"mesh_{_slug(point.resolution)}_{len(cache)}.vtu"
        record = tetrahedralize_file(path, out, point.settings.tetrahedralize,
                                     size_m=point.settings.size_m)
        cache[key] = (out, record["timings_s"]["total"])
    return cache[key]


def run_mesh(path: str | Path, outdir: str | Path, *, material: Material = Material(),
             scene: Mapping[str, Any] | None = None,
             settings: TradeoffSettings = TradeoffSettings(), mesh_id: str | None = None,
             progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """The tradeoff rows of one mesh (columns :data:`COLUMNS`); work files under outdir/<id>/.

    A surface is tetrahedralized at each resolution (normalized to the profile's size_m);
    a tet mesh is used at its own coordinates.  ``scene``: overrides of each grid point's
    Scene (its profile's).  A grid point that fails (no convergence, mesher failure) gives a
    ``failed`` row with its error and empty metric cells; a failed reference leaves every
    error cell empty.
    """
    path = input_file(path)
    mesh_id = mesh_id or path.stem
    workdir = ensure_folder(Path(outdir) / _slug(mesh_id))
    cache: dict = {}
    results = []
    for point in mesh_grid(path, settings, scene):
        if progress:
            progress(f"{mesh_id}: {', '.join(point.labels)}")
        results.append(_point_result(path, mesh_id, workdir, point, cache, material))
    _add_errors(results, settings)
    frame = pd.DataFrame([r["row"] for r in results]).reindex(columns=COLUMNS)
    frame["pareto"] = pareto_front(frame)
    return frame


def _point_result(path: Path, mesh_id: str, workdir: Path, point: GridPoint, cache: dict,
                  material: Material) -> dict:
    """The raw row and static surfaces of one grid point, or its failed row."""
    s = point.settings
    base = {"mesh": mesh_id, "label": ", ".join(point.labels),
            "profiles": " ".join(x.split("=", 1)[1] for x in point.labels
                                 if x.startswith("profile=")),
            "resolution": point.resolution if mesh_kind(path) == "surface" else "as given",
            "tol": s.solver.tol, "iterations": s.optimize.max_iter,
            "reference": "reference" in point.labels, "status": "ok", "error": ""}
    try:
        tet_path, mesh_s = _prepare_mesh(path, workdir, point, cache)
        mesh = read_tetmesh(tet_path)
        base.update(n_vertices=mesh.n_vertices, n_tets=mesh.n_tets, mesh_s=mesh_s)
        res = _evaluate_point(mesh_id, tet_path, workdir, point, material)
    except PhyscompError as exc:
        return {"row": {**base, "status": "failed", "error": one_line(exc)}}
    res["row"] = {**base, **res["row"]}
    res["row"]["total_s"] = mesh_s + res["row"]["optimize_s"] + res["row"]["evaluate_s"]
    return res


def _add_errors(results: list[dict], ts: TradeoffSettings) -> None:
    """Each ok row's errors and speedup against the reference row ``results[0]``."""
    ref = results[0]
    for res in results:
        if res is ref and ref["row"]["status"] == "ok":   # zero by definition
            res["row"].update({f"{v}_{e}": (1 if e == "stand_agree" else 0.0)
                               for v in (BASELINE, OURS) for e in VARIANT_ERRORS}, speedup=1.0)
        elif res["row"]["status"] == "ok" and ref["row"]["status"] == "ok":
            res["row"].update(_errors(res, ref, ts))
            res["row"]["speedup"] = ref["row"]["total_s"] / res["row"]["total_s"]
        elif res["row"]["status"] == "ok":
            res["row"]["error"] = "reference failed: no errors"


def pareto_front(frame: pd.DataFrame) -> np.ndarray:
    """(R,) bool: rows not dominated in (total_s, PARETO_COLUMNS) by another row of their mesh.

    Rows lacking any of these values (failed) are never on the front.
    """
    cols = ["total_s", *PARETO_COLUMNS]
    values = frame[cols].to_numpy(dtype=float)
    ok = np.isfinite(values).all(axis=1)
    mesh = frame["mesh"].to_numpy()
    a, b = values[:, None, :], values[None, :, :]              # (R, 1, C), (1, R, C)
    dominated_by = ((b <= a).all(axis=2) & (b < a).any(axis=2)
                    & ok[None, :] & (mesh[None, :] == mesh[:, None]))
    return ok & ~dominated_by.any(axis=1)


def run_tradeoff(paths, outdir: str | Path, *, material: Material = Material(),
                 scene: Mapping[str, Any] | None = None,
                 settings: TradeoffSettings = TradeoffSettings(),
                 progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Run every mesh of ``paths``; write OUT/tradeoff.csv, OUT/tradeoff.png and
    OUT/tradeoff.json (its provenance: the tradeoff settings, material, scene overrides and
    input digests; and the grid: each row's resolved settings); return the table.  Work
    files (meshes, optimize outputs) go to OUT/work/<mesh>/.  ``scene``: overrides of each
    grid point's Scene (its profile's).  Every input and the output folder are checked
    before the first grid point runs."""
    outdir = writable_folder(outdir)
    for path in paths:
        mesh_kind(input_file(path))
    ids = _unique_ids([Path(p) for p in paths])
    frame = pd.concat([run_mesh(p, outdir / "work", material=material, scene=scene,
                                settings=settings, mesh_id=i, progress=progress)
                       for p, i in zip(paths, ids)], ignore_index=True)
    write_text(outdir / "tradeoff.csv", frame.to_csv(index=False))
    plot_tradeoff(frame, outdir / "tradeoff.png")
    record = {"provenance": provenance({"tradeoff": settings, "material": material,
                                        "scene": dict(scene or {})}, dict(zip(ids, paths))),
              "grid": {i: {", ".join(p.labels): to_dict(p.settings)
                           for p in mesh_grid(Path(path), settings, scene)}
                       for path, i in zip(paths, ids)}}
    write_text(outdir / "tradeoff.json", to_json(record))
    return frame


def _unique_ids(paths: list[Path]) -> list[str]:
    ids, seen = [], {}
    for p in paths:
        seen[p.stem] = seen.get(p.stem, 0) + 1
        ids.append(p.stem if seen[p.stem] == 1 else f"{p.stem}_{seen[p.stem]}")
    return ids


def profile_placement(frame: pd.DataFrame) -> list[str]:
    """One line per (mesh, profile): its time, speedup over accurate, and Pareto placement."""
    lines = []
    for mesh, rows in frame.groupby("mesh", sort=False):
        by_profile = {name: row for _, row in rows.iterrows()
                      for name in str(row["profiles"]).split() if name}
        accurate = by_profile.get("accurate")
        for name, row in by_profile.items():
            if row["status"] != "ok":
                lines.append(f"{mesh}: profile {name} failed: {row['error']}")
                continue
            where = "on the Pareto front" if row["pareto"] else "off the Pareto front (dominated)"
            speed = ""
            if accurate is not None and accurate["status"] == "ok" and name != "accurate":
                speed = f", speedup over accurate {accurate['total_s'] / row['total_s']:.1f}x"
            lines.append(f"{mesh}: profile {name} ({row['label']}) is {where}: "
                         f"{row['total_s']:.1f} s{speed}")
    return lines


def plot_tradeoff(frame: pd.DataFrame, path: Path) -> None:
    """Error versus wall time (log-log), one panel per error of PARETO_COLUMNS.

    One colour per mesh; profiles are stars labelled with their name; filled markers are on
    the Pareto front, hollow ones off it.  Zero errors (the reference row) cannot be drawn
    on log axes and are left out.
    """
    # heavy (matplotlib): loaded for plots only
    import matplotlib

    matplotlib.use("Agg")
    # heavy (matplotlib): loaded for plots only
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    axes = axes.ravel()
    ok = frame[frame["status"] == "ok"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, col in zip(axes, PARETO_COLUMNS):
        for k, (mesh, rows) in enumerate(ok.groupby("mesh", sort=False)):
            c = colours[k % len(colours)]
            rows = rows[rows[col] > 0]
            for n, (_, r) in enumerate(rows.iterrows()):
                star = isinstance(r["profiles"], str) and bool(r["profiles"])
                ax.scatter(r["total_s"], r[col], marker="*" if star else "o", s=90 if star else 30,
                           edgecolors=c, facecolors=c if r["pareto"] else "none",
                           label=mesh if n == 0 else None)
                if star:
                    ax.annotate(r["profiles"], (r["total_s"], r[col]), fontsize=7,
                                xytext=(3, 3), textcoords="offset points")
        if not (ok[col] > 0).any():
            ax.text(0.5, 0.5, "no nonzero error", transform=ax.transAxes, ha="center")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s]")
        ax.set_title(col, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    fig.suptitle("error vs time against the reference (filled: Pareto front, stars: profiles)",
                 fontsize=10)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
