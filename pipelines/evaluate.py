"""The evaluate stage: simulate each shape's variants under gravity and compute the five metrics.

Variants (SPEC section 4): ``baseline`` takes the tetrahedralized output as the rest shape;
``ours`` takes the optimized rest shape stress-free (Fp = I), as it would be fabricated.  Both
are solved to static equilibrium with the scene's attachment (default: the ground rule), and
measured against the same target: the manifest's picture when given, else a render of the
baseline rest geometry ("the baseline output as depicted"), with one camera framing the
target geometry (physcomp.metrics.render) from the entry's view, the view found by matching
the picture's silhouette (physcomp.metrics.view), or the default view (:func:`target_view`).

:func:`evaluate_shape` works on meshes in memory, :func:`evaluate_entry` on a manifest entry's
files; both return a :class:`ShapeEvaluation` (the metrics.csv rows plus the arrays and
attributes of metrics.h5, see pipelines.tables).  A variant that fails (unreadable file,
non-converged solve, ...) becomes a ``failed`` row with a one-line error; it never stops the
batch.  A whole manifest runs through pipelines.run (``physcomp evaluate``, ``physcomp run``),
whose evaluate stage calls :func:`evaluate_entry`; pipelines.tables writes the files.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physcomp.fem.material import Material
from physcomp.fem.scene import Scene, build_constraints
from physcomp.fem.newton import solve_static
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.fem.stress import von_mises
from physcomp.mesh.io import mesh_kind, read_surface, read_tetmesh
from physcomp.mesh.quality import cell_components
from physcomp.mesh.surface import count_components
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics import (EvaluateSettings, fracture_auc, fracture_curve, image_l1,
                              stand_verdict, standability, tet_masses, von_mises_stats)
from physcomp.metrics.image import load_target_picture, mask_iou, silhouette
from physcomp.metrics.render import Camera, render
from physcomp.metrics.rigid import dynamic_standability
from physcomp.metrics.view import View, search_view
from pipelines.provenance import provenance
from pipelines.store import one_line
from pipelines.tables import METRIC_COLUMNS, OPTIMIZE_COLUMNS

BASELINE = "baseline"
OURS = "ours"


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


@dataclass(eq=False)
class Target:
    """What both variants of a shape are compared with, and from where."""

    camera: Camera
    """The camera of every image of the shape."""
    image: np.ndarray
    """Target image (H, W, 3) in [0, 1]."""
    mask: np.ndarray
    """Target silhouette (H, W) bool (enclosed holes filled, physcomp.metrics.image.silhouette)."""
    view: View
    """The view of the camera."""
    source: str
    """Where the view came from: ``manifest``, ``search`` (of the picture) or ``default``."""
    search_iou: float | None = None
    """The view search's silhouette IoU (at its refinement size), when searched."""

    def columns(self) -> dict:
        """The view columns of the shape's metrics rows."""
        return {"view_azimuth_deg": self.view.azimuth_deg,
                "view_elevation_deg": self.view.elevation_deg,
                "view_distance": self.view.distance, "view_source": self.source}


def recorded(material: Material, scene: Scene, solver: SolverSettings,
             settings: EvaluateSettings, more: dict | None = None,
             inputs: dict | None = None) -> dict:
    """The provenance stored with every shape's results (pipelines.provenance): the
    material, scene, solver and evaluate settings plus ``more`` (e.g. size_m, profile), and
    the ``inputs`` {name: path}."""
    return provenance({"material": material, "scene": scene, "solver": solver,
                       "evaluate": settings, **(more or {})}, inputs)


def _base_row(shape_id: str, method: str, variant: str, material: Material,
              n_components: int | None, mesh: TetMesh | None) -> dict:
    row = dict.fromkeys(METRIC_COLUMNS)
    row.update(shape_id=shape_id, method=method, variant=variant, status="failed", error="",
               n_components=n_components, E=material.E, nu=material.nu, rho=material.rho)
    if mesh is not None:
        row.update(n_vertices=mesh.n_vertices, n_tets=mesh.n_tets)
    return row


def failed_variant(shape_id: str, method: str, variant: str, material: Material, error: str, *,
                   n_components: int | None = None, mesh: TetMesh | None = None,
                   wall_s: float = 0.0, converged: bool | None = None) -> VariantEvaluation:
    """A ``failed`` row with a one-line error; metric columns stay empty."""
    row = _base_row(shape_id, method, variant, material, n_components, mesh)
    row.update(error=error, converged=converged)
    return VariantEvaluation(row=row, extra={"wall_s": wall_s})


def evaluate_variant(shape_id: str, method: str, variant: str, rest: TetMesh, *,
                     target: Target, material: Material, scene: Scene,
                     solver: SolverSettings, settings: EvaluateSettings,
                     n_components: int | None,
                     initial_guess: np.ndarray | None = None,
                     solved: StaticResult | None = None) -> VariantEvaluation:
    """Simulate ``rest`` stress-free under gravity and compute every metric of one variant.

    target: from :func:`target_view` (images of settings.image_size); initial_guess: (N, 3) [m]
    starting point of the free vertices (default: the rest shape; fixed vertices always
    stay at rest); solved: this very solve made already (from the rest shape, with the same
    material, scene and solver: the material stage's baseline solve), used instead of
    solving again.  A non-converged solve, a shape hanging through the ground and a
    non-finite metric give a failed row saying so; other errors propagate.
    """
    clock = _Laps()
    fixed, ground = build_constraints(rest, scene, material.E, f"{shape_id}/{variant}")
    x0 = None if initial_guess is None else np.where(fixed[:, None], rest.vertices, initial_guess)
    result = solved if solved is not None else solve_static(
        rest, material, fixed, solver, x0=x0, gravity=scene.gravity, ground=ground)
    clock.lap("solve")

    def failed(error: str, converged: bool) -> VariantEvaluation:
        return failed_variant(shape_id, method, variant, material, error,
                              n_components=n_components, mesh=rest, wall_s=clock.total(),
                              converged=converged)

    if not result.converged:
        return failed(f"static solve did not converge: {result.message}", False)
    problem = _sinks_through_ground(rest, result.x, fixed, material, settings)
    if problem:
        return failed(problem, True)
    metrics, extra, arrays = _metrics(rest, result.x, material, scene, settings, target, clock)
    bad = [k for k, v in metrics.items() if not isinstance(v, str) and not np.isfinite(float(v))]
    if bad:
        return failed(f"non-finite metric(s) {', '.join(bad)} (degenerate static shape)", True)
    row = _base_row(shape_id, method, variant, material, n_components, rest)
    row.update(metrics, status="ok", converged=True)
    extra.update(wall_s=clock.total(), iterations=result.iterations,
                 rel_residual=result.rel_residual, linear_solver=result.linear_solver,
                 warm_started=x0 is not None, solve_reused=solved is not None,
                 max_displacement_m=float(np.linalg.norm(result.x - rest.vertices, axis=1).max()),
                 **clock.timings)
    return VariantEvaluation(row=row, extra=extra, arrays=arrays)


class _Laps:
    """Wall times of the steps of one evaluation: ``timings`` {step_s: seconds}."""

    def __init__(self):
        self.start = self.last = time.perf_counter()
        self.timings: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[f"{name}_s"] = now - self.last
        self.last = now

    def total(self) -> float:
        return time.perf_counter() - self.start


def _sinks_through_ground(rest: TetMesh, x: np.ndarray, fixed: np.ndarray, material: Material,
                          settings: EvaluateSettings) -> str:
    """Why a static shape x (N, 3) [m] is impossible (it hangs more than
    ``settings.ground_tol`` times the rest shape's size below the ground from its
    attachment), or ""."""
    sink = float(rest.vertices[:, 2].min() - x[:, 2].min())
    if sink <= settings.ground_tol * float(np.ptp(rest.vertices, axis=0).max()):
        return ""
    return (f"the static shape sinks {sink:.3g} m below the ground, hanging from its "
            f"{int(fixed.sum())} fixed vertices (the scene models no ground contact: set "
            f"scene.contact): too soft at E = {material.E:g} Pa for its size, or too small an "
            "attachment")


def _metrics(rest: TetMesh, x: np.ndarray, material: Material, scene: Scene,
             settings: EvaluateSettings,
             target: Target, clock: _Laps) -> tuple[dict, dict, dict]:
    """The metrics of the static shape x (N, 3) [m] of ``rest``: (metrics.csv values,
    further scalars, per-shape arrays), each step timed on ``clock``."""
    vm = von_mises(rest, x, material)
    stats = von_mises_stats(vm, rest.volumes())
    clock.lap("stress")
    masses = tet_masses(rest.vertices, rest.tets, material.rho)
    stand = standability(x, rest.tets, masses, scene.contact_tol)
    verdict = stand_verdict(stand["stand_margin_m"],
                            settings.stand_tol * float(np.ptp(rest.vertices, axis=0).max()))
    clock.lap("standability")
    dynamic = dynamic_standability(x, rest.tets, masses, settings.rigid, scene.gravity)
    clock.lap("dynamic")
    rgb, mask = render(x, rest.boundary_faces(), target.camera, settings.image_size)
    l1 = image_l1(rgb, target.image)
    iou = mask_iou(silhouette(mask), target.mask)
    clock.lap("image")
    thresholds = settings.thresholds_kpa()
    curve = fracture_curve(vm, thresholds)
    auc = fracture_auc(curve, thresholds)
    clock.lap("fracture")
    metrics = {"mean_von_mises_kpa": stats["mean_von_mises_kpa"], "standable": stand["standable"],
               "stand_margin_m": stand["stand_margin_m"], "stand_verdict": verdict,
               "image_l1": l1, "fracture_auc": auc,
               "standable_dynamic": dynamic["standable_dynamic"],
               "dynamic_tilt_deg": dynamic["dynamic_tilt_deg"], "mask_iou": iou}
    extra = {"vw_mean_von_mises_kpa": stats["vw_mean_von_mises_kpa"],
             "max_von_mises_kpa": stats["max_von_mises_kpa"], "com_m": stand["com"],
             "dynamic_max_tilt_deg": dynamic["dynamic_max_tilt_deg"],
             "dynamic_slide_m": dynamic["dynamic_slide_m"]}
    arrays = {"von_mises_pa": vm, "fracture_rate": curve, "fracture_thresholds_kpa": thresholds,
              "image": rgb, "mask": mask, "static_vertices": x,
              "support_polygon": stand["support_polygon"]}
    return metrics, extra, arrays


def target_view(target_mesh: TetMesh, settings: EvaluateSettings, image_path: Path | None = None,
                view: View | None = None) -> Target:
    """The camera, target image and silhouette both variants are compared with.

    The view is ``view`` when given (source ``manifest``); else, with a picture at image_path,
    the best silhouette match with it (physcomp.metrics.view.search_view on the target mesh,
    source ``search``); else the default camera (``default``).  The image is the picture
    (framed like the geometry, physcomp.metrics.image.load_target_picture) or a render of the
    target mesh with the camera.
    """
    faces = target_mesh.boundary_faces()
    size, search_iou = settings.image_size, None
    if image_path is not None:
        image, mask = load_target_picture(image_path, size, settings.camera.margin,
                                          settings.background_tol, settings.max_picture_pixels,
                                          settings.picture_oversample)
    source = "manifest" if view is not None else "search" if image_path is not None else "default"
    if source == "search":
        view, search_iou = search_view(target_mesh.vertices, faces, mask, settings.camera,
                                       settings.view_search)
    view = view or View()
    camera = view.camera(target_mesh.vertices, settings.camera)
    if image_path is None:
        image, mask = render(target_mesh.vertices, faces, camera, size)
    return Target(camera, image, silhouette(mask), view, source, search_iou)


def evaluate_shape(shape_id: str, method: str, baseline: TetMesh, *, ours: TetMesh | None = None,
                   n_components: int | None = None, image_path: Path | None = None,
                   material: Material = Material(), scene: Scene = Scene(),
                   solver: SolverSettings = SolverSettings(),
                   settings: EvaluateSettings = EvaluateSettings(),
                   recorded_settings: dict | None = None,
                   inputs: dict | None = None, view: View | None = None,
                   baseline_solve: StaticResult | None = None) -> ShapeEvaluation:
    """Evaluate the baseline (and, when given, the ours) rest shape of one shape.

    baseline, ours: TetMesh rest shapes [m] (the target geometry is ``baseline``);
    n_components: connected components of the raw output (SPEC metric 1), shared by both
    rows.  ``recorded_settings`` (size_m, profile, ...) and ``inputs`` ({name: path}) go into
    the shape's provenance besides the settings given here; ``view``: the camera's view
    (default: searched for a picture, see :func:`target_view`); ``baseline_solve``: the
    baseline's static solve made already with this material, scene and solver (the material
    stage's), reused.
    """
    made = recorded(material, scene, solver, settings, recorded_settings,
                    {**(inputs or {}), "image": image_path})
    variants = [(BASELINE, baseline)] + ([(OURS, ours)] if ours is not None else [])
    try:
        t0 = time.perf_counter()
        target = target_view(baseline, settings, image_path, view)
        view_s = time.perf_counter() - t0
    except Exception as exc:  # a bad target fails the shape's rows, not the batch
        error = f"target image: {one_line(exc)}"
        return ShapeEvaluation(shape_id, method, [
            failed_variant(shape_id, method, v, material, error, n_components=n_components, mesh=m)
            for v, m in variants], None, made)
    out = []
    for variant, mesh in variants:
        start = time.perf_counter()
        warm = (variant == OURS and settings.warm_start_ours
                and np.array_equal(mesh.tets, baseline.tets))
        # #CC: the raw output's count for the baseline; for ours, the pieces of the optimized
        # rest shape itself (the tetrahedralize stage kept the largest component).
        count = cell_components(mesh.tets, mesh.n_vertices)[0] if variant == OURS else n_components
        try:
            out.append(evaluate_variant(shape_id, method, variant, mesh, target=target,
                                        material=material, scene=scene,
                                        solver=solver, settings=settings,
                                        n_components=count,
                                        initial_guess=baseline.vertices if warm else None,
                                        solved=baseline_solve if variant == BASELINE else None))
        except Exception as exc:
            out.append(failed_variant(shape_id, method, variant, material, one_line(exc),
                                      n_components=count, mesh=mesh,
                                      wall_s=time.perf_counter() - start))
    for v in out:  # the view is the shape's, on every row (failed ones too)
        v.row.update(target.columns())
        v.extra.update(view_s=view_s, **({"view_search_iou": target.search_iou}
                                         if target.search_iou is not None else {}))
    return ShapeEvaluation(shape_id, method, out, target.image, made)


def add_stage_columns(rows: list[dict], *, E_reason: str | None = None,
                      mesher: str | None = None, optimize: dict | None = None) -> None:
    """Fill the rows' columns that come from the other stages (in place): ``E_reason`` (the
    material stage's reason for the E taken) and ``mesher`` (the tetrahedralize stage's) on
    every row, and on the ``ours`` rows :data:`pipelines.tables.OPTIMIZE_COLUMNS` from the
    optimize stage's summary ``optimize`` (None: it did not succeed; the cells stay empty)."""
    for row in rows:
        row.update(E_reason=E_reason, mesher=mesher)
        if row["variant"] == OURS and optimize is not None:
            row.update({c: optimize.get(c) for c in OPTIMIZE_COLUMNS})


def raw_component_count(path: Path) -> int:
    """Connected components (SPEC metric 1) of a raw output file: surface or tet boundary."""
    if mesh_kind(path) == "tets":
        mesh = read_tetmesh(path)
        return count_components(mesh.vertices, mesh.boundary_faces())
    return count_components(*read_surface(path))


def evaluate_entry(entry, tet_path: Path, *, rest_path: Path | None = None,
                   n_components: int | None = None, scene: Scene = Scene(),
                   solver: SolverSettings = SolverSettings(),
                   settings: EvaluateSettings = EvaluateSettings(),
                   recorded_settings: dict | None = None, material: Material | None = None,
                   baseline_solve: StaticResult | None = None,
                   unmeasured: str | None = None) -> ShapeEvaluation:
    """Evaluate a manifest entry (pipelines.manifest.Entry) from its stage outputs.

    tet_path: the tetrahedralized baseline (rest shape and target geometry); rest_path: the
    optimize stage's rest.vtu, or None (no ``ours`` row); n_components: the tetrahedralize
    stage's count of the raw output's components, or None to count them from entry.path.
    ``scene`` is the entry's scene (the run's with the entry's overrides:
    pipelines.run.entry_settings); ``material`` the one the material stage took (default:
    the entry's), ``baseline_solve`` that stage's baseline solve (reused); ``unmeasured``:
    why the shape cannot be measured (no candidate E holds it), which every row then says.
    """
    material = material or entry.material
    more = {"entry": {"up": entry.up, "size_m": entry.size_m}, **(recorded_settings or {})}
    inputs = {"mesh": entry.path, "tet_mesh": tet_path, "rest_mesh": rest_path}
    variants = [BASELINE] + ([OURS] if rest_path is not None else [])
    error = unmeasured
    try:
        if n_components is None:
            n_components = raw_component_count(Path(entry.path))
        if error is None:
            baseline = read_tetmesh(tet_path)
            ours = read_tetmesh(rest_path) if rest_path is not None else None
    except Exception as exc:
        error = one_line(exc)
    if error is not None:
        return ShapeEvaluation(entry.id, entry.method, [
            failed_variant(entry.id, entry.method, v, material, error, n_components=n_components)
            for v in variants], None,
            recorded(material, scene, solver, settings, more, {**inputs, "image": entry.image}))
    return evaluate_shape(entry.id, entry.method, baseline, ours=ours, n_components=n_components,
                          image_path=entry.image, material=material, scene=scene, solver=solver,
                          settings=settings, recorded_settings=more, inputs=inputs,
                          view=entry.view, baseline_solve=baseline_solve)
