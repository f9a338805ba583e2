"""The evaluation of one rest shape: its static shape under the scene and the five metrics.

:func:`evaluate_rest`: a rest shape (a :class:`TetMesh`, stress-free) is simulated under
gravity in its scene, on its own from itself (physcomp.fem.simulation.simulate: resting on
the floor by default, or glued as the reference); the static shape is measured: von Mises
stress statistics, standability (the resting equilibrium's verdict, and the rigid-body
cross-check), the change from the target geometry, the image loss against a
:class:`Target` and the fracture-rate curve.  The target is made from arrays
(:func:`make_target`): a picture (H, W, 3 or 4) or, without one, a render of the target
geometry.  The number of connected components (metric 1) is a property of the raw output,
counted where the output is read (physcomp.mesh.surface.count_components).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from physcomp.fem.contact import GroundContact
from physcomp.fem.material import Material
from physcomp.fem.scene import Scene, build_constraints, fixed_mask
from physcomp.fem.simulation import Simulated, simulate
from physcomp.fem.static import SolverSettings, StaticResult
from physcomp.fem.stress import von_mises
from physcomp.mesh.tetmesh import TetMesh
from physcomp.metrics.change import hausdorff, removed_volume_fraction
from physcomp.metrics.fracture import fracture_auc, fracture_curve
from physcomp.metrics.image import (foreground_picture, image_l1, mask_iou, silhouette,
                                    silhouette_l1)
from physcomp.metrics.render import Camera, render
from physcomp.metrics.rigid import dynamic_standability
from physcomp.metrics.settings import EvaluateSettings
from physcomp.metrics.stand import stand_verdict, standability, tet_masses
from physcomp.metrics.stress_stats import von_mises_stats
from physcomp.metrics.view import View, search_view


@dataclass(frozen=True, eq=False)
class Target:
    """What the rest shapes of one shape are compared with."""

    camera: Camera
    """The camera of every image of the shape."""
    image: np.ndarray
    """Target image (H, W, 3) in [0, 1]."""
    mask: np.ndarray
    """Target silhouette (H, W) bool (enclosed holes filled, physcomp.metrics.image.silhouette)."""
    view: View
    """The view of the camera."""
    source: str
    """Where the view came from: ``manifest`` (given), ``search`` (of the picture) or
    ``default``."""
    search_iou: float | None = None
    """The view search's silhouette IoU (at its refinement size), when searched."""
    kind: str = "render"
    """``photo`` (a given picture) or ``render`` (of the target geometry): TARGET_KINDS."""
    floor: float = 0.0
    """image_l1 of a render of the undeformed target geometry against the image: what a
    shape that lands exactly on its target scores; 0 for a render target (it is that
    render)."""
    colours: np.ndarray | None = None
    """Vertex colours (N, 3) in [0, 1] of the target mesh and the rest shapes of its
    vertices, or None (grey)."""

    def colours_of(self, mesh: TetMesh) -> np.ndarray | None:
        """The colours to draw ``mesh`` in: the target's, where it has the target's vertices
        (a rest shape of them), else None (grey)."""
        if self.colours is None or len(self.colours) != mesh.n_vertices:
            return None
        return self.colours


#: Target kinds (metrics.csv ``target_kind``): a given picture, or a render of the target
#: geometry.
PHOTO, RENDER = "photo", "render"
TARGET_KINDS = (PHOTO, RENDER)


def make_target(target_mesh: TetMesh, settings: EvaluateSettings = EvaluateSettings(),
                picture: np.ndarray | None = None, view: View | None = None,
                where: str = "image", colours: np.ndarray | None = None) -> Target:
    """The camera, target image and silhouette the rest shapes of a shape are compared with.

    Parameters
    ----------
    target_mesh : TetMesh
      The target geometry [m] (the baseline output): the camera frames it.
    settings : EvaluateSettings
      Image size, camera framing, background tolerance, view search.
    picture : (H, W, 3) or (H, W, 4) float in [0, 1], optional
      The input photo (physcomp.metrics.image.read_picture); framed like the renders.
      None: the target image is a render of ``target_mesh``.
    view : View, optional
      The camera's view (source ``manifest``); else searched for the picture's silhouette
      (``search``), or the default view (``default``).
    where : str
      Names the picture in an error (its file).
    colours : (N, 3) float in [0, 1], optional
      The target mesh's vertex colours, drawn on every render (None: grey).

    Returns
    -------
    Target
      Kind ``photo`` with a picture, whose appearance floor is the loss of the target mesh's
      render against it; else kind ``render``, floor 0.
    """
    faces = target_mesh.boundary_faces()
    size, search_iou = settings.image_size, None
    if picture is not None:
        image, mask = foreground_picture(picture, size, settings.camera.margin,
                                         settings.background_tol, where)
    source = "manifest" if view is not None else "search" if picture is not None else "default"
    if source == "search":
        view, search_iou = search_view(target_mesh.vertices, faces, mask, settings.camera,
                                       settings.view_search)
    view = view or View()
    camera = view.camera(target_mesh.vertices, settings.camera)
    drawn, drawn_mask = render(target_mesh.vertices, faces, camera, size, colours)
    if picture is None:
        return Target(camera, drawn, silhouette(drawn_mask), view, source, search_iou, RENDER,
                      0.0, colours)
    return Target(camera, image, silhouette(mask), view, source, search_iou, PHOTO,
                  image_l1(drawn, image), colours)


def scene_constraints(rest: TetMesh, scene: Scene, material: Material,
                      where: str = "scene") -> tuple[np.ndarray, GroundContact | None]:
    """The constraints the scene builds on a rest shape (the glued attachment, or the resting
    scene's holding model), under which the material rule's baseline and the optimizer's
    scene rule solve:
    ``(fixed (N,) bool, ground contact or None)``, the contact's stiffness scaled by
    material.E [Pa]; ``where`` names the shape in an error."""
    return build_constraints(rest, scene, material.E, where)


@dataclass(frozen=True)
class Conditions:
    """What a rest shape is evaluated under (the parameter object of :func:`evaluate_rest`)."""

    material: Material = Material()
    """E [Pa], nu [-], rho [kg/m^3]."""
    scene: Scene = Scene()
    """Gravity and the constraints built on the rest shape (:func:`scene_constraints`)."""
    solver: SolverSettings = SolverSettings()
    """The Newton static solver."""
    evaluate: EvaluateSettings = EvaluateSettings()
    """How the metrics are computed (image size, tolerances, the rigid-body test)."""


@dataclass(frozen=True, eq=False)
class ShapeMetrics:
    """The evaluation of one rest shape (:func:`evaluate_rest`)."""

    sim: Simulated
    """The simulation: static shape x (N, 3) [m], converged, iterations, residual, the
    resting equilibrium (physcomp.fem.simulation.Simulated)."""
    error: str = ""
    """Why the shape has no metrics ("" when it has them): a non-converged solve, a static
    shape hanging through the ground, a non-finite metric."""
    values: dict = field(default_factory=dict)
    """The metrics: mean_von_mises_kpa, vw_mean_von_mises_kpa [kPa], standable,
    stand_margin_m [m], stand_verdict (stands|marginal|topples), tilt_deg [deg], image_l1 [-],
    fracture_auc [kPa], standable_dynamic, dynamic_tilt_deg [deg], mask_iou [-],
    silhouette_l1 [-], scene, and with a target shape target_gap_rms_m, target_gap_max_m,
    change_max_m [m], removed_volume_fraction [-]."""
    extra: dict = field(default_factory=dict)
    """Further scalars: max_von_mises_kpa [kPa], com_m (3,) [m], dynamic_max_tilt_deg [deg],
    dynamic_slide_m [m]."""
    arrays: dict = field(default_factory=dict)
    """von_mises_pa (Z,) [Pa], fracture_rate (T,), fracture_thresholds_kpa (T,) [kPa], image
    (H, W, 3) in [0, 1], mask (H, W) bool, static_vertices (N, 3) [m], support_polygon
    (K, 2) [m]."""
    timings: dict = field(default_factory=dict)
    """Wall time of each step {solve_s, stress_s, standability_s, dynamic_s, image_s,
    fracture_s} [s] (the steps reached)."""
    reused: bool = False
    """The solve given (``solved``) was used instead of a new one."""
    collapsed: bool = False
    """The shape has no stable equilibrium under its weight (a saddle, or a last iterate
    strained past solver.soft_strain): what gravity does to it, not a solver failure."""

    @property
    def ok(self) -> bool:
        return not self.error


def evaluate_rest(rest: TetMesh, conditions: Conditions, target: Target, *,
                  target_shape: np.ndarray | None = None, solved: StaticResult | None = None,
                  where: str = "shape") -> ShapeMetrics:
    """Simulate ``rest`` stress-free under gravity, on its own from itself, and compute its
    metrics.

    Parameters
    ----------
    rest : TetMesh
      The rest shape [m].
    conditions : Conditions
      Material, scene (resting on the floor, or glued: physcomp.fem.simulation.simulate),
      solver and metric settings.
    target : Target
      From :func:`make_target` (images of conditions.evaluate.image_size).
    target_shape : (N, 3) float [m], optional
      The target geometry where it shares ``rest``'s vertices: the ``target_gap_*``,
      ``change_max_m`` and ``removed_volume_fraction`` values, and the pose the tilt is
      measured from (an optimized rest shape is pre-deformed).  Never a start: every solve
      starts from the rest shape.
    solved : StaticResult, optional
      This very solve made already in a glued scene (from the rest shape, same material,
      scene and solver: the material rule's baseline solve), used instead of solving again.
    where : str
      Names the shape in an error.

    Returns
    -------
    ShapeMetrics
      With ``error`` set for a solve that found no stable equilibrium (``collapsed`` where
      that is the shape's physics), a shape hanging through the ground or a non-finite
      metric; other errors propagate.
    """
    material, scene, settings = conditions.material, conditions.scene, conditions.evaluate
    clock = _Laps()
    reused = solved is not None and scene.glued
    same = target_shape is not None and target_shape.shape == rest.vertices.shape
    depicted = target_shape if same else None
    sim = (_reused(rest, scene, material, solved, where) if reused
           else simulate(rest, material, scene, conditions.solver, where, depicted))
    clock.lap("solve")
    if not sim.converged:
        what = "no stable equilibrium" if sim.unstable else "static solve did not converge"
        return ShapeMetrics(sim, f"{what}: {sim.message}", timings=clock.timings,
                            collapsed=_collapses(sim, conditions.solver))
    sinks = _sinks_through_ground(rest, sim.x, sim.held, material, settings) if scene.glued else ""
    if sinks:
        return ShapeMetrics(sim, sinks, timings=clock.timings)
    values, extra, arrays = _metrics(rest, sim, conditions, target, clock)
    bad = [k for k, v in values.items() if not isinstance(v, str) and not np.isfinite(float(v))]
    if bad:
        return ShapeMetrics(sim, f"non-finite metric(s) {', '.join(bad)} (degenerate "
                            "static shape)", timings=clock.timings)
    values.update(_gaps(sim.x, target_shape, rest))
    return ShapeMetrics(sim, "", values, extra, arrays, clock.timings, reused)


def scene_name(scene: Scene) -> str:
    """The ``scene`` column of a row: ``glued`` or ``resting``."""
    return "glued" if scene.glued else "resting"


def _collapses(sim: Simulated, solver: SolverSettings) -> bool:
    """Whether a solve that found no stable equilibrium failed for a physical reason: a
    saddle, or a last iterate strained past ``solver.soft_strain`` (the shape gives way
    under its weight), rather than a budget or a solver failure."""
    strain = sim.newton.max_strain if sim.newton is not None else None
    return sim.unstable or (strain is not None and strain > solver.soft_strain)


def _reused(rest: TetMesh, scene: Scene, material: Material, res: StaticResult,
            where: str) -> Simulated:
    """The glued solve the material rule made, as a :class:`Simulated`."""
    fixed = fixed_mask(rest, scene, where)
    return Simulated(res.x, rest.vertices, res.converged, res.message, fixed, res.iterations,
                     res.rel_residual, None, res)


def _gaps(x: np.ndarray, target_shape: np.ndarray | None, rest: TetMesh) -> dict:
    """How far the static shape x (N, 3) lands from the target (N, 3) [m] (nothing without
    a target sharing the vertices): ``target_gap_rms_m``, ``target_gap_max_m`` (vertex by
    vertex), ``change_max_m`` (symmetric Hausdorff distance of the boundaries) and
    ``removed_volume_fraction`` (physcomp.metrics.change)."""
    if target_shape is None or target_shape.shape != x.shape:
        return {}
    d = np.linalg.norm(x - target_shape, axis=1)
    return {"target_gap_rms_m": float(np.sqrt(np.mean(d ** 2))),
            "target_gap_max_m": float(d.max()),
            "change_max_m": hausdorff(target_shape, x, rest.boundary_faces()),
            "removed_volume_fraction": removed_volume_fraction(target_shape, x, rest.tets)}


class _Laps:
    """Wall times of the steps of one evaluation: ``timings`` {step_s: seconds}."""

    def __init__(self):
        self.last = time.perf_counter()
        self.timings: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[f"{name}_s"] = now - self.last
        self.last = now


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


def _metrics(rest: TetMesh, sim: Simulated, conditions: Conditions, target: Target,
             clock: _Laps) -> tuple[dict, dict, dict]:
    """The metrics of the static shape sim.x (N, 3) [m] of ``rest``: (metric values, further
    scalars, per-shape arrays), each step timed on ``clock``."""
    material, scene, settings = conditions.material, conditions.scene, conditions.evaluate
    x = sim.x
    vm = von_mises(rest, x, material)
    stats = von_mises_stats(vm, rest.volumes())
    clock.lap("stress")
    masses = tet_masses(rest.vertices, rest.tets, material.rho)
    stand = _standing(sim, rest, masses, scene, settings)
    clock.lap("standability")
    dynamic = dynamic_standability(sim.x, rest.tets, masses, settings.rigid, scene.gravity,
                                   sim.up())
    clock.lap("dynamic")
    rgb, mask = render(x, rest.boundary_faces(), target.camera, settings.image_size,
                       target.colours_of(rest))
    l1 = image_l1(rgb, target.image)
    iou = mask_iou(silhouette(mask), target.mask)
    sil_l1 = silhouette_l1(silhouette(mask), target.mask)
    clock.lap("image")
    thresholds = settings.thresholds_kpa()
    curve = fracture_curve(vm, thresholds)
    auc = fracture_auc(curve, thresholds)
    clock.lap("fracture")
    values = {"mean_von_mises_kpa": stats["mean_von_mises_kpa"],
              "vw_mean_von_mises_kpa": stats["vw_mean_von_mises_kpa"],
              **{k: v for k, v in stand.items() if k not in ("com", "support_polygon")},
              "image_l1": l1, "fracture_auc": auc,
              "standable_dynamic": dynamic["standable_dynamic"],
              "dynamic_tilt_deg": dynamic["dynamic_tilt_deg"],
              "dynamic_max_tilt_deg": dynamic["dynamic_max_tilt_deg"], "mask_iou": iou,
              "silhouette_l1": sil_l1, "scene": scene_name(scene)}
    extra = {"max_von_mises_kpa": stats["max_von_mises_kpa"], "com_m": stand["com"],
             "dynamic_slide_m": dynamic["dynamic_slide_m"]}
    arrays = {"von_mises_pa": vm, "fracture_rate": curve, "fracture_thresholds_kpa": thresholds,
              "image": rgb, "mask": mask, "static_vertices": x,
              "support_polygon": stand["support_polygon"]}
    return values, extra, arrays


def _standing(sim: Simulated, rest: TetMesh, masses: np.ndarray, scene: Scene,
              settings: EvaluateSettings) -> dict:
    """The standability values (SPEC 4.3): resting, the resting equilibrium's verdict,
    margin on the support carrying the reactions, tilt and slips; glued, the support band."""
    tol = settings.stand_tol * float(np.ptp(rest.vertices, axis=0).max())
    r = sim.resting
    if r is None:
        stand = standability(sim.x, rest.tets, masses, scene.contact_tol)
        return {**stand, "stand_verdict": stand_verdict(stand["stand_margin_m"], tol),
                "tilt_deg": 0.0}
    return {"standable": r.standable, "stand_margin_m": float(r.margin_m),
            "stand_verdict": "topples" if not r.standable else stand_verdict(r.margin_m, tol),
            "tilt_deg": r.tilt_deg, "max_tilt_deg": r.pose.max_tilt_deg, "slips": r.slips,
            "n_contacts": int(r.contacts.sum()), "com": r.com, "support_polygon": r.support}
