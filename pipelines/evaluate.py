"""The evaluate stage: the metrics.csv rows of each shape's variants, from files.

Variants (SPEC section 4): ``baseline`` takes the tetrahedralized output as the rest shape;
``ours`` takes the optimized rest shape stress-free (Fp = I), as it would be fabricated.  Each
is simulated on its own from its rest shape and measured by the library
(:func:`physcomp.metrics.evaluation.evaluate_rest`: the static shape in the scene and the five
metrics) against the same target
(:func:`physcomp.metrics.evaluation.make_target`): the manifest's picture when given, else a
render of the baseline rest geometry ("the baseline output as depicted"), from the entry's
view, the view found by matching the picture's silhouette, or the default view.

This module adds what belongs to files: reading the stage outputs and the picture, the rows
and their provenance, and failed rows.  :func:`evaluate_shape` works on meshes in memory,
:func:`evaluate_entry` on a manifest entry's files; both return a :class:`ShapeEvaluation`
(the metrics.csv rows plus the arrays and attributes of metrics.h5, see pipelines.tables).
A variant that fails (unreadable file, non-converged solve, ...) becomes a ``failed`` row
with a one-line error; it never stops the batch.  A whole manifest runs through
pipelines.runner (``physcomp evaluate``, ``physcomp run``), whose evaluate stage
(pipelines.stages) calls :func:`evaluate_entry`; pipelines.tables writes the files.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.static import StaticResult
from physcomp.mesh.io import (CARVED_TARGET, mesh_kind, read_point_data, read_surface,
                              read_tetmesh, read_vertex_colours)
from physcomp.mesh.surface import count_components
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.evaluation import (Conditions, Target, evaluate_rest, make_target,
                                         scene_name)
from physcomp.metrics.image import read_picture
from physcomp.metrics.settings import EvaluateSettings
from physcomp.metrics.view import View
from pipelines.provenance import provenance
from pipelines.store import one_line
from pipelines.tables import METRIC_COLUMNS, OPTIMIZE_COLUMNS

BASELINE = "baseline"
OURS = "ours"
COLLAPSED = "collapsed"
"""The status of a row whose shape has no stable equilibrium under its weight (a collapse or
a saddle): it stays in the table with its verdict (not standable) and the solver's message,
without the metrics of an equilibrium; ``ok`` and ``failed`` (unreadable, unmeshable, a
solver failure) are the others."""


@dataclass(eq=False)
class VariantEvaluation:
    """One (shape, variant): its metrics.csv row, further scalars and per-shape arrays."""

    row: dict
    """Values of pipelines.tables.METRIC_COLUMNS (None where unknown, e.g. for a failure)."""
    extra: dict = field(default_factory=dict)
    """Further scalars: volume-weighted mean and max von Mises [kPa], centre of mass [m],
    solver iterations and residual, and the wall time of each step [s]."""
    arrays: dict = field(default_factory=dict)
    """von_mises_pa (Z,), fracture_rate (T,), fracture_thresholds_kpa (T,), image (H, W, 3)
    in [0, 1], mask (H, W), static_vertices (N, 3) [m], support_polygon (K, 2) [m]."""


@dataclass(eq=False)
class ShapeEvaluation:
    """All variants of one shape and the target image they were compared with."""

    shape_id: str
    method: str
    variants: list[VariantEvaluation]
    target_image: np.ndarray | None
    """(H, W, 3) in [0, 1], or None when the target could not be prepared."""
    provenance: dict
    """Everything that determined the numbers (:func:`recorded`)."""


def view_columns(target: Target) -> dict:
    """The view and target columns of a shape's metrics rows."""
    return {"view_azimuth_deg": target.view.azimuth_deg,
            "view_elevation_deg": target.view.elevation_deg,
            "view_distance": target.view.distance, "view_source": target.source,
            "target_kind": target.kind, "image_l1_floor": target.floor}


def recorded(conditions: Conditions, more: dict | None = None,
             inputs: dict | None = None) -> dict:
    """The provenance stored with every shape's results (pipelines.provenance): the
    material, scene, solver and evaluate settings plus ``more`` (e.g. size_m, profile), and
    the ``inputs`` {name: path}."""
    return provenance({"material": conditions.material, "scene": conditions.scene,
                       "solver": conditions.solver, "evaluate": conditions.evaluate,
                       **(more or {})}, inputs)


@dataclass(frozen=True)
class RowId:
    """Which row: the shape, its reconstruction method and the variant (baseline, ours)."""

    shape_id: str
    method: str
    variant: str


def _base_row(row_id: RowId, material: Material, n_components: int | None,
              mesh: TetMesh | None) -> dict:
    row = dict.fromkeys(METRIC_COLUMNS)
    row.update(shape_id=row_id.shape_id, method=row_id.method, variant=row_id.variant,
               status="failed", error="", n_components=n_components, E=material.E,
               nu=material.nu, rho=material.rho)
    if mesh is not None:
        row.update(n_vertices=mesh.n_vertices, n_tets=mesh.n_tets)
    return row


def failed_variant(row_id: RowId, material: Material, error: str, *,
                   n_components: int | None = None, mesh: TetMesh | None = None,
                   wall_s: float = 0.0, converged: bool | None = None) -> VariantEvaluation:
    """A ``failed`` row with a one-line error; metric columns stay empty."""
    row = _base_row(row_id, material, n_components, mesh)
    row.update(error=error, converged=converged)
    return VariantEvaluation(row=row, extra={"wall_s": wall_s})


def evaluate_variant(row_id: RowId, rest: TetMesh, conditions: Conditions, target: Target, *,
                     n_components: int | None, target_shape: np.ndarray | None = None,
                     solved: StaticResult | None = None) -> VariantEvaluation:
    """The row of one variant: ``rest`` evaluated on its own from itself by
    physcomp.metrics.evaluation.evaluate_rest (``target_shape``, ``solved``: see there).  A
    shape with no stable equilibrium under its weight is a :data:`COLLAPSED` row; one the
    library cannot measure (a solver failure, a shape hanging through the ground, a
    non-finite metric) gives a failed row saying so; other errors propagate."""
    start = time.perf_counter()
    measured = evaluate_rest(rest, conditions, target, target_shape=target_shape,
                             solved=solved, where=f"{row_id.shape_id}/{row_id.variant}")
    sim, material = measured.sim, conditions.material
    if not measured.ok:
        out = failed_variant(row_id, material, measured.error, n_components=n_components,
                             mesh=rest, wall_s=time.perf_counter() - start,
                             converged=sim.converged)
        if measured.collapsed:     # what gravity does to it: in the table, not failed
            out.row.update(status=COLLAPSED, standable=False, stand_verdict="topples",
                           scene=scene_name(conditions.scene))
        return out
    row = _base_row(row_id, material, n_components, rest)
    row.update(measured.values, status="ok", converged=True)
    newton = sim.newton
    extra = {**measured.extra, "wall_s": time.perf_counter() - start,
             "iterations": sim.iterations, "rel_residual": sim.rel_residual,
             "linear_solver": newton.linear_solver if newton is not None else None,
             "solve_message": sim.message, "solve_reused": measured.reused,
             "max_displacement_m": float(np.linalg.norm(sim.x - sim.reference, axis=1).max()),
             **measured.timings}
    return VariantEvaluation(row=row, extra=dict(extra), arrays=dict(measured.arrays))


def target_view(target_mesh: TetMesh, settings: EvaluateSettings, image_path: Path | None = None,
                view: View | None = None, colours: np.ndarray | None = None) -> Target:
    """physcomp.metrics.evaluation.make_target with the picture at ``image_path`` (read here),
    or without one (a render of the target mesh); ``colours``: the target mesh's vertex
    colours (N, 3) in [0, 1], or None (grey)."""
    picture = (read_picture(image_path, settings.max_picture_pixels,
                            settings.picture_oversample * settings.image_size)
               if image_path is not None else None)
    return make_target(target_mesh, settings, picture, view, where=image_path or "image",
                       colours=colours)


@dataclass(frozen=True, eq=False)
class ShapeInputs:
    """One shape to evaluate (``shape_id``, its reconstruction ``method``: labels of its
    rows): its rest shapes and what they are compared with."""

    shape_id: str
    method: str
    baseline: TetMesh
    """The baseline rest shape [m]; also the target geometry."""
    ours: TetMesh | None = None
    """The optimized rest shape [m], or None (no ``ours`` row)."""
    n_components: int | None = None
    """Connected components of the raw output (SPEC metric 1) of the baseline row."""
    image_path: Path | None = None
    """The target picture, or None (a render of the baseline)."""
    view: View | None = None
    """The camera's view (default: searched for a picture, see :func:`target_view`)."""
    baseline_solve: StaticResult | None = None
    """The baseline's static solve made already under the same conditions (the material
    stage's), reused."""
    colours: np.ndarray | None = None
    """The baseline's vertex colours (N, 3) in [0, 1] (the tet mesh's ``rgb``), drawn on every
    render of a mesh with its vertices, or None (grey)."""
    ours_target: np.ndarray | None = None
    """The target on the vertices of an ``ours`` whose connectivity is not the baseline's (a
    carved body, :data:`physcomp.inverse.carve.CARVED_TARGET`) (N', 3) [m], or None."""
    ours_colours: np.ndarray | None = None
    """That ``ours``'s vertex colours (N', 3) in [0, 1], or None (the baseline's colours where
    ours has its vertices)."""


def evaluate_shape(shape: ShapeInputs, conditions: Conditions = Conditions(), *,
                   recorded_settings: dict | None = None,
                   inputs: dict | None = None) -> ShapeEvaluation:
    """Evaluate the baseline (and, when given, the ours) rest shape of one shape.

    ``recorded_settings`` (size_m, profile, ...) and ``inputs`` ({name: path}) go into the
    shape's provenance besides the conditions.  The ours row's #CC is the pieces of the
    optimized rest shape itself (the tetrahedralize stage kept the largest component).
    """
    made = recorded(conditions, recorded_settings, {**(inputs or {}), "image": shape.image_path})
    variants = [(BASELINE, shape.baseline)]
    if shape.ours is not None:
        variants.append((OURS, shape.ours))
    ids = {v: RowId(shape.shape_id, shape.method, v) for v, _ in variants}
    try:
        t0 = time.perf_counter()
        target = target_view(shape.baseline, conditions.evaluate, shape.image_path, shape.view,
                             shape.colours)
        view_s = time.perf_counter() - t0
    except Exception as exc:  # a bad target fails the shape's rows, not the batch
        error = f"target image: {one_line(exc)}"
        return ShapeEvaluation(shape.shape_id, shape.method, [
            failed_variant(ids[v], conditions.material, error, n_components=shape.n_components,
                           mesh=m) for v, m in variants], None, made)
    out = []
    for variant, mesh in variants:
        start = time.perf_counter()
        count = mesh.pieces[0] if variant == OURS else shape.n_components
        try:
            drawn = (dataclasses.replace(target, colours=shape.ours_colours)
                     if variant == OURS and shape.ours_colours is not None else target)
            out.append(evaluate_variant(
                ids[variant], mesh, conditions, drawn, n_components=count,
                target_shape=_target_shape(shape) if variant == OURS else None,
                solved=shape.baseline_solve if variant == BASELINE else None))
        except Exception as exc:
            out.append(failed_variant(ids[variant], conditions.material, one_line(exc),
                                      n_components=count, mesh=mesh,
                                      wall_s=time.perf_counter() - start))
    for v in out:  # the view is the shape's, on every row (failed ones too)
        v.row.update(view_columns(target))
        v.extra.update(view_s=view_s, **({"view_search_iou": target.search_iou}
                                         if target.search_iou is not None else {}))
    return ShapeEvaluation(shape.shape_id, shape.method, out, target.image, made)


def _target_shape(shape: ShapeInputs) -> np.ndarray | None:
    """The target on ours's vertices (N', 3) [m]: the carved body's, or the baseline's
    vertices where ours has its connectivity; None otherwise."""
    if shape.ours_target is not None:
        return shape.ours_target
    return shape.baseline.vertices if np.array_equal(shape.ours.tets, shape.baseline.tets) \
        else None


def ours_inputs(rest_path: Path) -> dict:
    """The :class:`ShapeInputs` fields a carved rest.vtu adds (its target and colours on its
    own vertices); {} for a rest shape on the baseline's vertices."""
    target = read_point_data(rest_path, CARVED_TARGET)
    if target is None:
        return {}
    return {"ours_target": target, "ours_colours": read_vertex_colours(rest_path)}


def add_stage_columns(rows: list[dict], *, E_reason: str | None = None,
                      mesher: str | None = None, dropped: float | None = None,
                      optimize: dict | None = None) -> None:
    """Fill the rows' columns that come from the other stages (in place): ``E_reason`` (the
    material stage's reason for the E taken), ``mesher`` and ``dropped_volume_fraction``
    (the tetrahedralize stage's: what ours leaves out of the raw output) on every row, and
    on the ``ours`` rows :data:`pipelines.tables.OPTIMIZE_COLUMNS` from the optimize stage's
    summary ``optimize`` (None: it did not succeed; the cells stay empty)."""
    for row in rows:
        row.update(E_reason=E_reason, mesher=mesher, dropped_volume_fraction=dropped)
        if row["variant"] == OURS and optimize is not None:
            row.update({c: optimize.get(c) for c in OPTIMIZE_COLUMNS})


def raw_component_count(path: Path) -> int:
    """Connected components (SPEC metric 1) of a raw output file: surface or tet boundary."""
    if mesh_kind(path) == "tets":
        mesh = read_tetmesh(path)
        return count_components(mesh.vertices, mesh.boundary_faces())
    return count_components(*read_surface(path))


def evaluate_entry(entry, tet_path: Path, conditions: Conditions, *,
                   rest_path: Path | None = None, n_components: int | None = None,
                   recorded_settings: dict | None = None,
                   baseline_solve: StaticResult | None = None) -> ShapeEvaluation:
    """Evaluate a manifest entry (pipelines.manifest.Entry) from its stage outputs.

    tet_path: the tetrahedralized baseline (rest shape and target geometry); conditions: the
    material the material stage took and the entry's scene (the run's with the entry's
    overrides: pipelines.stages.entry_settings), solver and evaluate settings; rest_path: the
    optimize stage's rest.vtu, or None (no ``ours`` row); n_components: the tetrahedralize
    stage's count of the raw output's components, or None to count them from entry.path;
    ``baseline_solve``: the material stage's baseline solve (reused where the scene is glued).
    """
    more = {"entry": {"up": entry.up, "size_m": entry.size_m}, **(recorded_settings or {})}
    inputs = {"mesh": entry.path, "tet_mesh": tet_path, "rest_mesh": rest_path}
    variants = [BASELINE] + ([OURS] if rest_path is not None else [])
    error = None
    try:
        if n_components is None:
            n_components = raw_component_count(Path(entry.path))
        baseline = read_tetmesh(tet_path)
        colours = read_vertex_colours(tet_path)
        ours = read_tetmesh(rest_path) if rest_path is not None else None
        carved = ours_inputs(rest_path) if rest_path is not None else {}
    except Exception as exc:
        error = one_line(exc)
    if error is not None:
        return ShapeEvaluation(entry.id, entry.method, [
            failed_variant(RowId(entry.id, entry.method, v), conditions.material, error,
                           n_components=n_components) for v in variants], None,
            recorded(conditions, more, {**inputs, "image": entry.image}))
    return evaluate_shape(ShapeInputs(entry.id, entry.method, baseline, ours, n_components,
                                      entry.image, entry.view, baseline_solve, colours,
                                      **carved),
                          conditions, recorded_settings=more, inputs=inputs)
