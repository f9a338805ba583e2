"""The stages of ``physcomp run``: the type of a stage and the four real ones.

A :class:`PipelineStage` is a function over files (:class:`StageCall` in, a JSON-safe summary out)
with what its cache key depends on; :data:`STAGES` holds the pipeline's, in order:
tetrahedralize -> material -> optimize -> evaluate.  Each real stage is a thin adapter over
its pipelines module (pipelines.tetrahedralize, .material, .optimize, .evaluate); the generic
machinery that runs them per entry, caches and parallelizes is :mod:`pipelines.runner`.
Each adapter imports its stage module when it runs: those pull in the solver stack (heavy),
which ``physcomp --help`` and the runner's tests do not need.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from physcomp.errors import InputError, PhyscompError
from pipelines.manifest import Entry
from pipelines.store import StageRecord, Store, one_line


@dataclass(frozen=True)
class StageCall:
    """What a stage function gets: the entry, the settings and where to write."""

    entry: Entry
    settings: Any
    """The run's settings (a :class:`physcomp.profiles.PipelineSettings` in real runs)."""
    outdir: Path
    """Empty temporary folder for the stage's files; committed atomically afterwards."""
    upstream: Mapping[str, StageRecord]
    """Records of the stages named in ``needs`` and ``uses`` that have one (ok or failed)."""
    store: Store

    def upstream_dir(self, stage: str) -> Path:
        """The committed output folder of an upstream stage."""
        return self.store.stage_dir(self.entry.id, stage)


@dataclass(frozen=True)
class PipelineStage:
    """One step of the pipeline, run per entry."""

    name: str
    func: Callable[[StageCall], dict]
    """Writes its files into ``call.outdir``; returns a JSON-safe summary dict."""
    sections: tuple[str, ...] = ()
    """Attributes of the settings object that affect the result (part of the cache key)."""
    entry_fields: tuple[str, ...] = ()
    """Entry fields that affect the result; file paths enter the key by content."""
    needs: tuple[str, ...] = ()
    """Stages that must have succeeded; otherwise this one is blocked."""
    uses: tuple[str, ...] = ()
    """Stages whose results are used when they succeeded (their outcome is part of the key)."""
    key_ignores: tuple[str, ...] = ()
    """``section.field`` settings left out of the key: they change how a result is computed
    (threads, time limits), not what it is."""
    unkeyed: tuple[str, ...] = ()
    """Output files that record how the result was made (times, host, provenance), not what
    it is: checked for damage like the others, but left out of the digest the downstream
    keys hold, so that a repaired, identical result keeps the stages after it."""
    check: Callable[[Entry, Any], None] | None = None
    """Cheap check of the stage's inputs (reads, no work), ``check(entry, settings)``, made
    before any stage of the entry runs; raises on a bad input."""



def entry_size(entry: Entry, settings: Any) -> float:
    """The entry's normalized size [m]: its own ``size_m``, else the run's."""
    return entry.size_m if entry.size_m is not None else settings.size_m


def entry_settings(entry: Entry, settings: Any):
    """The run's settings for one entry: its scene overrides and its task applied
    (:func:`pipelines.config.shape_settings`, as the single-shape commands do)."""
    # heavy (pipelines.config: the mesher or solver stack): imported when used
    from pipelines.config import shape_settings

    return shape_settings(settings, scene=entry.scene, optimize={"task": entry.task},
                          where=entry.id)


def rotated_input(entry: Entry, folder: Path) -> Path:
    """A copy of the entry's mesh turned by ``entry.rotation``, applied after its up axis."""
    # heavy: loaded when used
    from scipy.spatial.transform import Rotation

    from physcomp.mesh import io as mesh_io
    from physcomp.mesh.surface import up_rotation
    from physcomp.mesh.tetmesh import TetMesh

    up = up_rotation(entry.up)
    turn = Rotation.from_euler("xyz", entry.rotation, degrees=True).as_matrix()
    # Rows v -> v (up^T turn up)^T: after the stage's own up rotation this is turn @ up @ v.
    matrix = (up.T @ turn @ up).T
    if mesh_io.mesh_kind(entry.path) == "surface":
        vertices, faces = mesh_io.read_surface(entry.path)
        out = folder / "input_rotated.obj"
        mesh_io.write_surface(out, vertices @ matrix, faces)
    else:
        mesh = mesh_io.read_tetmesh(entry.path)
        out = folder / "input_rotated.vtu"
        mesh_io.write_vtu(out, TetMesh.oriented(mesh.vertices @ matrix, mesh.tets))
    return out


def _tetrahedralize(call: StageCall) -> dict:
    # heavy (pipelines.backends: the mesher or solver stack): imported when used
    from pipelines.backends import worker_threads
    from pipelines.tetrahedralize import tetrahedralize_file

    entry, settings = call.entry, call.settings.tetrahedralize
    if settings.num_threads == 0:       # the worker's share of the cores, not the machine's
        settings = dataclasses.replace(settings, num_threads=worker_threads())
    path = entry.path if entry.rotation is None else rotated_input(entry, call.outdir)
    record = tetrahedralize_file(path, call.outdir / "mesh.vtu", settings, up=entry.up,
                                 size_m=entry_size(entry, call.settings))
    mesher = record["mesher"]
    name = mesher.get("name") or ("passthrough" if mesher.get("remeshed") is False else "")
    return {**record, "cost": {"n_tets": record["n_tets"], "mesher": name}}


def _material(call: StageCall) -> dict:
    """The E the entry takes (the rule's choice among its candidates, or its fixed E) and its
    baseline static solve, which optimize and evaluate reuse (pipelines.material)."""
    # heavy (pipelines.material: the mesher or solver stack): imported when used
    from pipelines.material import choose_file

    entry, s = call.entry, entry_settings(call.entry, call.settings)
    record = choose_file(call.upstream_dir("tetrahedralize") / "mesh.vtu", call.outdir,
                         material=entry.material, candidates=entry.E_candidates, scene=s.scene,
                         solver=s.solver, settings=s.material_rule)
    return {**record, "cost": {"n_tets": call.upstream["tetrahedralize"].result["n_tets"],
                               "newton_iterations": record["baseline_solve"]["iterations"]}}


def _material_choice(call: StageCall):
    """The material stage's choice for the entry (physcomp.inverse.material_rule.MaterialChoice)."""
    # heavy (pipelines.material: the mesher or solver stack): imported when used
    from pipelines.material import load_choice

    return load_choice(call.upstream_dir("material"))


def _optimize(call: StageCall) -> dict:
    """The rest shape for the entry's task at the E the material stage took (its baseline
    solve reused); the target is the tetrahedralized baseline.  A shape for which no
    candidate E holds is optimized at the stiffest candidate all the same (its E_reason says
    so; SPEC section 4: no shape leaves the table for a physical reason)."""
    # heavy (pipelines.optimize: the mesher or solver stack): imported when used
    from pipelines.optimize import optimize_file

    s = entry_settings(call.entry, call.settings)
    choice = _material_choice(call)   # held or not: no shape leaves the table for its physics
    summary = optimize_file(call.upstream_dir("tetrahedralize") / "mesh.vtu", call.outdir,
                            material=choice, scene=s.scene, settings=s.optimize,
                            solver=s.solver)
    iterations = summary.get("fp_iterations", 0) + summary.get("refine_iterations", 0)
    return {**summary, "cost": {"n_tets": summary["n_tets"], "iterations": iterations,
                                "newton_iterations": summary.get("newton_iterations")}}


def _evaluate(call: StageCall) -> dict:
    """Baseline and (where optimize succeeded) ours at the E the material stage took (its
    baseline solve reused); writes the one-shape metrics.h5.  The rows carry the material's
    reason, the optimize stage's status, lever and change (ours) and the mesher."""
    # heavy (physcomp.metrics.evaluation: the mesher or solver stack): imported when used
    from physcomp.metrics.evaluation import Conditions
    from pipelines.evaluate import OURS, RowId, add_stage_columns, evaluate_entry, failed_variant
    from pipelines.tables import from_evaluations, write_metrics_h5

    entry, s = call.entry, entry_settings(call.entry, call.settings)
    meshed = call.upstream["tetrahedralize"].result
    n_components = meshed["n_components"]
    choice = _material_choice(call)
    optimized = call.upstream.get("optimize")
    rest = call.upstream_dir("optimize") / "rest.vtu" if optimized and optimized.ok else None
    shape = evaluate_entry(entry, call.upstream_dir("tetrahedralize") / "mesh.vtu",
                           Conditions(choice.material, s.scene, s.solver, s.evaluate),
                           rest_path=rest, n_components=n_components,
                           baseline_solve=choice.baseline,
                           recorded_settings={"profile": s.profile,
                                              "size_m": entry_size(entry, s), "pipeline": s})
    if optimized is not None and not optimized.ok:
        shape.variants.append(failed_variant(RowId(entry.id, entry.method, OURS),
                                             choice.material, optimized.error,
                                             n_components=n_components))
    add_stage_columns([v.row for v in shape.variants], E_reason=choice.reason,
                  mesher=meshed.get("mesher_name"),
                  dropped=(meshed.get("mesher") or {}).get("dropped_volume_fraction"),
                  optimize=optimized.result if optimized is not None and optimized.ok else None)
    write_metrics_h5(call.outdir / "metrics.h5", from_evaluations([shape]))
    newton = [v.extra["iterations"] for v in shape.variants if "iterations" in v.extra]
    return {"rows": [v.row for v in shape.variants],
            "cost": {"n_tets": shape.variants[0].row.get("n_tets"),
                     "newton_iterations": sum(newton) if newton else None}}


def _check_evaluate(entry: Entry, settings: Any) -> None:
    """The entry's target picture is readable and usable (before any stage works on it)."""
    if entry.image is None:
        return
    # heavy (physcomp.metrics: the mesher or solver stack): imported when used
    from physcomp.metrics import load_target_image
    from pipelines.checks import input_file

    s = settings.evaluate
    try:
        load_target_image(input_file(entry.image), s.image_size, s.camera.margin,
                          s.background_tol, s.max_picture_pixels, s.picture_oversample)
    except PhyscompError as exc:
        raise InputError(entry.image, f"target image: {getattr(exc, 'problem', exc)}") from None
    except Exception as exc:  # noqa: BLE001 - whatever the image reader raises on a bad file
        raise InputError(entry.image, f"target image: cannot read ({one_line(exc)})") from None


STAGES: tuple[PipelineStage, ...] = (
    PipelineStage("tetrahedralize", _tetrahedralize, sections=("tetrahedralize", "size_m"),
          entry_fields=("path", "up", "rotation", "size_m"), unkeyed=("mesh.json",),
          key_ignores=("tetrahedralize.num_threads", "tetrahedralize.time_limit_s")),
    PipelineStage("material", _material, sections=("solver", "scene", "material_rule"),
          entry_fields=("material", "E_candidates", "scene"), needs=("tetrahedralize",)),
    PipelineStage("optimize", _optimize, sections=("solver", "optimize", "scene"),
          entry_fields=("task", "scene"), needs=("tetrahedralize", "material"),
          unkeyed=("summary.json", "history.csv")),
    PipelineStage("evaluate", _evaluate, sections=("solver", "evaluate", "scene"),
          entry_fields=("id", "method", "path", "image", "scene", "view"),
          needs=("tetrahedralize", "material"), uses=("optimize",), check=_check_evaluate),
)
