"""``physcomp run``: tetrahedralize -> optimize -> evaluate for every manifest entry, then the report.

Each entry runs all its stages in one task (:func:`run_entry`), so the backends
(:mod:`pipelines.backends`) parallelize over entries.  Per stage the task

1. computes the stage's cache key from the content of its input files (the
   entry's mesh, image and fixed-vertex list, the digests of the upstream
   results) and the settings that affect it (:attr:`Stage.sections`,
   :attr:`Stage.entry_fields`);
2. skips the stage when the store holds an ``ok`` record with that key (unless
   ``force``); a failed stage is always retried;
3. otherwise calls the stage function, which writes into a temporary folder
   that the store commits atomically, and records ``ok`` with the function's
   summary, or ``failed`` with the one-line error and the traceback.

A failed stage blocks the stages that need it (recorded as failed with the
upstream error, so stale results never survive), the other entries go on.  The
stage table is an argument (dependency injection): the tests run the machinery
with small stand-in stages, :data:`STAGES` holds the real ones.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from physcomp.errors import ConfigError, InputError, PhyscompError
from physcomp.mesh.io import ensure_folder, write_text
from physcomp.settings import merge, to_dict
from pipelines.backends import Backend, available_cpus, map_unordered
from pipelines.manifest import Entry, Manifest
from pipelines.provenance import describe_file, provenance
from pipelines.sharding import Shard
from pipelines.store import FAILED, OK, StageRecord, Store, cache_key, one_line, to_json

log = logging.getLogger("physcomp.run")

# Outcome of one stage of one entry in this run.
RAN, CACHED, FAILED_NOW, BLOCKED, NOT_SELECTED = "ok", "cached", "failed", "blocked", "not run"


@dataclass(frozen=True)
class StageCall:
    """What a stage function gets: the entry, the settings and where to write."""

    entry: Entry
    settings: Any
    """The run's settings (a :class:`pipelines.config.PipelineSettings` in real runs)."""
    outdir: Path
    """Empty temporary folder for the stage's files; committed atomically afterwards."""
    upstream: Mapping[str, StageRecord]
    """Records of the stages named in ``needs`` and ``uses`` that have one (ok or failed)."""
    store: Store

    def upstream_dir(self, stage: str) -> Path:
        """The committed output folder of an upstream stage."""
        return self.store.stage_dir(self.entry.id, stage)


@dataclass(frozen=True)
class Stage:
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


@dataclass(frozen=True)
class EntryOutcome:
    """What the run did for one entry: per stage one of ok|cached|failed|blocked|not run."""

    entry_id: str
    stages: dict[str, str]
    errors: dict[str, str] = field(default_factory=dict)
    tracebacks: dict[str, str] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)

    @property
    def failed(self) -> bool:
        return any(s in (FAILED_NOW, BLOCKED) for s in self.stages.values())


@dataclass(frozen=True)
class RunSummary:
    """The outcome of :func:`run_manifest`."""

    out: Path
    shard: Shard
    outcomes: tuple[EntryOutcome, ...]
    log_path: Path
    report: dict | None = None
    """What :func:`pipelines.report.write_report` wrote, when the run made the report."""

    @property
    def failed(self) -> list[str]:
        """Ids of the entries with a failed or blocked stage."""
        return sorted(o.entry_id for o in self.outcomes if o.failed)


def _describe(value: Any, key: str = "") -> Any:
    """A JSON-safe description of an entry field for the cache key (files by content)."""
    if isinstance(value, Path) or (key == "fixed_vertices" and isinstance(value, str)):
        return describe_file(value)
    if isinstance(value, Mapping):
        return {k: _describe(v, k) for k, v in value.items()}
    return to_dict(value)


def stage_inputs(stage: Stage, entry: Entry, settings: Any,
                 upstream: Mapping[str, StageRecord]) -> dict:
    """Everything that determines the stage's result; its hash is the cache key."""
    sections = {s: to_dict(getattr(settings, s)) for s in stage.sections}
    for dotted in stage.key_ignores:
        section, _, name = dotted.partition(".")
        sections[section] = {k: v for k, v in sections[section].items() if k != name}
    return {
        "stage": stage.name,
        "entry": {f: _describe(getattr(entry, f), f) for f in stage.entry_fields},
        "settings": sections,
        "upstream": {name: (rec.digest if rec.ok else f"failed: {rec.error}")
                     for name, rec in sorted(upstream.items())},
    }


def run_entry(entry: Entry, *, settings: Any, stages: Sequence[Stage], root: Path,
              selected: frozenset[str] | None = None, force: bool = False) -> EntryOutcome:
    """Run (or reuse) every stage of one entry; never raises for a stage's failure.

    ``selected``: the stages to run (None: all); the others are only reused when
    their record is ok and current.
    """
    store = Store(root)
    write_text(store.entry_dir(entry.id) / "entry.json", to_json(to_dict(entry)))
    done: dict[str, StageRecord] = {}
    outcome = EntryOutcome(entry.id, {})
    for stage in stages:
        chosen = selected is None or stage.name in selected
        status, record = _stage_outcome(stage, entry, settings, store, done, chosen=chosen,
                                        force=force and chosen)
        outcome.stages[stage.name] = status
        if record is None:
            continue
        done[stage.name] = record
        if status in (RAN, FAILED_NOW):
            outcome.wall_s[stage.name] = record.wall_s
        if status in (FAILED_NOW, BLOCKED):
            outcome.errors[stage.name] = record.error
        if status == FAILED_NOW:
            outcome.tracebacks[stage.name] = record.traceback
    return outcome


def _stage_outcome(stage: Stage, entry: Entry, settings: Any, store: Store,
                   done: Mapping[str, StageRecord], *, chosen: bool,
                   force: bool) -> tuple[str, StageRecord | None]:
    """One stage of one entry after the stages in ``done``: its outcome (ok, cached, failed,
    blocked, not run) and its record (None when it has none in this run)."""
    missing = [n for n in stage.needs if n not in done or not done[n].ok]
    if missing:
        if not chosen:
            return NOT_SELECTED, None
        cause = done[missing[0]].error if missing[0] in done else \
            f"{missing[0]}: not run (no current result; add it to --stages)"
        return BLOCKED, store.fail(StageRecord(entry.id, stage.name, FAILED, "", error=cause))
    upstream = {n: done[n] for n in (*stage.needs, *stage.uses) if n in done}
    try:
        inputs = stage_inputs(stage, entry, settings, upstream)
    except PhyscompError as exc:
        inputs, key, input_error = {}, "", exc
    else:
        key, input_error = cache_key(inputs), None
    old = store.load(entry.id, stage.name)
    if old is not None and old.ok and old.key == key and input_error is None and not force:
        return CACHED, old
    if not chosen:
        return NOT_SELECTED, None
    record = _run_stage(stage, entry, settings, store, upstream, key, inputs, input_error)
    return (RAN if record.ok else FAILED_NOW), record


def _run_stage(stage, entry, settings, store, upstream, key, inputs, input_error) -> StageRecord:
    base = StageRecord(entry.id, stage.name, FAILED, key, inputs=inputs)
    if input_error is not None:
        return store.fail(dataclasses.replace(base, error=f"{stage.name}: {one_line(input_error)}"))
    start = time.perf_counter()
    with store.workdir(entry.id, stage.name) as tmp:
        try:
            result = stage.func(StageCall(entry, settings, tmp, upstream, store))
        except Exception as exc:  # noqa: BLE001 - isolate the entry, record what happened
            # A PhyscompError is the user-facing kind: its message says it all.
            trace = "" if isinstance(exc, PhyscompError) else traceback.format_exc()
            return store.fail(dataclasses.replace(
                base, error=f"{stage.name}: {one_line(exc)}", traceback=trace,
                wall_s=time.perf_counter() - start))
        return store.commit(dataclasses.replace(
            base, status=OK, result=dict(result or {}), wall_s=time.perf_counter() - start), tmp)


def dispatch_order(entries: Sequence) -> list:
    """Entries largest input file first: the longest tasks start first, so parallel workers
    do not end waiting on one long entry dispatched last (longest-processing-time order,
    with the input size standing in for the cost)."""
    def size(entry) -> int:
        try:
            return Path(entry.path).stat().st_size
        except OSError:
            return 0
    return sorted(entries, key=size, reverse=True)


def run_settings(manifest: Manifest, profile: str | None = None,
                 overrides: Mapping[str, Any] | None = None):
    """The settings of a run of ``manifest``: the profile (``profile``, else the manifest's,
    else the default), the manifest's run-level ``defaults`` (size_m, camera), then
    ``overrides`` (the command line's ``--set``)."""
    from pipelines.config import load_settings

    return load_settings(profile or manifest.profile,
                         merge(manifest.settings_overrides, overrides or {}))


def run_manifest(manifest: Manifest, out: str | Path, settings: Any, *,
                 stages: Sequence[Stage] | None = None, selected: Sequence[str] | None = None,
                 shard: Shard = Shard(), jobs: int = 1, backend: Backend = "loky",
                 scheduler: str | None = None, force: bool = False,
                 progress: Callable[[EntryOutcome], None] | None = None,
                 report: bool = True) -> RunSummary:
    """Run the entries of ``shard`` of ``manifest`` into the run folder ``out``.

    ``progress`` is called with each entry's outcome as it finishes.  The report
    (:func:`pipelines.report.write_report`) is written into ``out`` at the end
    when ``report`` is true, the run covers the whole manifest and its last
    stage ran; a shard leaves it to ``physcomp report``.
    """
    stages = tuple(STAGES if stages is None else stages)
    names = [s.name for s in stages]
    if selected:
        check_stages(selected, names)
    out = ensure_folder(out)
    label = f"-{shard.label}" if shard.label else ""
    log_path = out / f"run{label}.log"
    entries = shard.select(manifest.entries)
    written = None
    with _logging_to(log_path):
        started = time.time()
        log.info("run %s: %d of %d entries (shard %d/%d), backend %s, jobs %d, %d cpus, into %s",
                 manifest.path, len(entries), len(manifest.entries), shard.index, shard.count,
                 backend, jobs, available_cpus(), out)
        task = functools.partial(run_entry, settings=settings, stages=stages, root=out,
                                 selected=frozenset(selected) if selected else None, force=force)
        outcomes = []
        for outcome in map_unordered(task, dispatch_order(entries), backend=backend, jobs=jobs,
                                     scheduler=scheduler):
            _log_outcome(outcome)
            outcomes.append(outcome)
            if progress is not None:
                progress(outcome)
        log.info("done: %d entries, %d failed, %.1f s", len(outcomes),
                 sum(o.failed for o in outcomes), time.time() - started)
        write_text(out / f"run{label}.json", to_json({
            "manifest": str(manifest.path), "shard": [shard.index, shard.count],
            "backend": backend, "jobs": jobs, "stages": list(selected or names),
            "started_at": started, "finished_at": time.time(),
            "entries": {o.entry_id: o.stages for o in outcomes},
            "provenance": provenance({"pipeline": settings}, {"manifest": manifest.path})}))
        if report and shard.count == 1 and (not selected or names[-1] in selected):
            from pipelines.report import write_report

            written = write_report([out], out)
            log.info("report written: %s", ", ".join(sorted(written)))
    return RunSummary(out, shard, tuple(sorted(outcomes, key=lambda o: o.entry_id)), log_path,
                      written)


def check_stages(selected: Sequence[str], names: Sequence[str]) -> None:
    """ConfigError unless every name in ``selected`` is a stage of ``names``."""
    unknown = sorted(set(selected) - set(names))
    if unknown:
        raise ConfigError(f"--stages {', '.join(unknown)}: unknown (known: {', '.join(names)})")


@contextlib.contextmanager
def _logging_to(path: Path):
    """The run log :data:`log` also written to ``path`` inside the block."""
    try:
        handler = logging.FileHandler(path)
    except OSError as exc:
        raise InputError(path, f"cannot write the run log ({exc.strerror or exc})") from None
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        handler.close()


def _log_outcome(outcome: EntryOutcome) -> None:
    parts = []
    for stage, status in outcome.stages.items():
        wall = outcome.wall_s.get(stage)
        parts.append(f"{stage} {status}" + (f" {wall:.1f} s" if wall is not None else ""))
    log.info("entry %s: %s", outcome.entry_id, "; ".join(parts))
    for error in dict.fromkeys(outcome.errors.values()):   # a blocked stage repeats its cause
        log.error("entry %s: %s", outcome.entry_id, error)
    for trace in outcome.tracebacks.values():
        if trace:
            log.error("%s", trace.rstrip())


# --- the real stages: thin adapters over pipelines.tetrahedralize / optimize / evaluate -------

def entry_size(entry: Entry, settings: Any) -> float:
    """The entry's normalized size [m]: its own ``size_m``, else the run's."""
    return entry.size_m if entry.size_m is not None else settings.size_m


def entry_settings(entry: Entry, settings: Any):
    """The run's settings for one entry: its scene overrides and its task applied
    (:func:`pipelines.config.shape_settings`, as the single-shape commands do)."""
    from pipelines.config import shape_settings

    return shape_settings(settings, scene=entry.scene, optimize={"task": entry.task},
                          where=entry.id)


def _rotated_input(entry: Entry, folder: Path) -> Path:
    """A copy of the entry's mesh turned by ``entry.rotation``, applied after its up axis."""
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
    from pipelines.backends import worker_threads
    from pipelines.tetrahedralize import tetrahedralize_file

    entry, settings = call.entry, call.settings.tetrahedralize
    if settings.num_threads == 0:       # the worker's share of the cores, not the machine's
        settings = dataclasses.replace(settings, num_threads=worker_threads())
    path = entry.path if entry.rotation is None else _rotated_input(entry, call.outdir)
    return tetrahedralize_file(path, call.outdir / "mesh.vtu", settings, up=entry.up,
                               size_m=entry_size(entry, call.settings))


def _optimize(call: StageCall) -> dict:
    """The rest shape for the entry's task; the target is the tetrahedralized baseline."""
    from pipelines.optimize import optimize_file

    s = entry_settings(call.entry, call.settings)
    return optimize_file(call.upstream_dir("tetrahedralize") / "mesh.vtu", call.outdir,
                         material=call.entry.material, scene=s.scene, settings=s.optimize,
                         solver=s.solver)


def _evaluate(call: StageCall) -> dict:
    """Baseline and (where optimize succeeded) ours; writes the one-shape metrics.h5."""
    from pipelines.evaluate import OURS, evaluate_entry, failed_variant
    from pipelines.tables import from_evaluations, write_metrics_h5

    entry, s = call.entry, entry_settings(call.entry, call.settings)
    n_components = call.upstream["tetrahedralize"].result["n_components"]
    optimized = call.upstream.get("optimize")
    rest = call.upstream_dir("optimize") / "rest.vtu" if optimized and optimized.ok else None
    shape = evaluate_entry(entry, call.upstream_dir("tetrahedralize") / "mesh.vtu",
                           rest_path=rest, n_components=n_components, scene=s.scene,
                           solver=s.solver, settings=s.evaluate,
                           recorded_settings={"profile": s.profile,
                                              "size_m": entry_size(entry, s),
                                              "pipeline": s})
    if optimized is not None and not optimized.ok:
        shape.variants.append(failed_variant(entry.id, entry.method, OURS, entry.material,
                                             optimized.error, n_components=n_components))
    write_metrics_h5(call.outdir / "metrics.h5", from_evaluations([shape]))
    return {"rows": [v.row for v in shape.variants]}


STAGES: tuple[Stage, ...] = (
    Stage("tetrahedralize", _tetrahedralize, sections=("tetrahedralize", "size_m"),
          entry_fields=("path", "up", "rotation", "size_m"),
          key_ignores=("tetrahedralize.num_threads", "tetrahedralize.time_limit_s")),
    Stage("optimize", _optimize, sections=("solver", "optimize", "scene"),
          entry_fields=("material", "task", "scene"), needs=("tetrahedralize",)),
    Stage("evaluate", _evaluate, sections=("solver", "evaluate", "scene"),
          entry_fields=("id", "method", "path", "image", "material", "scene", "view"),
          needs=("tetrahedralize",), uses=("optimize",)),
)
