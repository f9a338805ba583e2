"""The runner of ``physcomp run``: every stage of every manifest entry, then the report.

Each entry runs all its stages in one task (:func:`run_entry`), so the backends
(:mod:`pipelines.backends`) parallelize over entries.  Per stage the task

0. before any stage of the entry runs, checks the inputs of every stage to run
   (:attr:`PipelineStage.check`: the target picture is read before optimizing); a bad one
   fails its stage at once and no other stage of the entry is run;
1. computes the stage's cache key from the content of its input files (the
   entry's mesh, image and fixed-vertex list, the digests of the upstream
   results) and the settings that affect it (:attr:`PipelineStage.sections`,
   :attr:`PipelineStage.entry_fields`);
2. skips the stage when the store holds an ``ok`` record with that key whose
   files are intact (:meth:`pipelines.store.Store.damage`; a damaged one is
   recomputed with a warning) and whose rows all succeeded (unless ``force``); a
   failed stage, or one with failed rows, is always retried;
3. otherwise calls the stage function, which writes into a temporary folder
   that the store commits atomically, and records ``ok`` with the function's
   summary, or ``failed`` with the one-line error and the traceback.

A failed stage blocks the stages that need it (recorded as failed with the
upstream error, so stale results never survive), the other entries go on.  A
stage whose summary holds ``rows`` (evaluate) of which any is not ``ok`` counts
as failed for the entry, the exit code and the counts, though its good rows are
kept.  The stage table is an argument (dependency injection): the tests run the
machinery with small stand-in stages, :data:`pipelines.stages.STAGES` holds the real ones
(the type of a stage, :class:`pipelines.stages.PipelineStage`, is defined there too).

The run holds the run folder's lock (:mod:`pipelines.lock`) from start to end and
writes the tables of exactly the manifest's entries.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from physcomp.errors import ConfigError, InputError, PhyscompError
from physcomp.mesh.io import write_text
from physcomp.settings import merge, to_dict
from pipelines import config, stages as pipeline_stages
from pipelines.backends import Backend, available_cpus, check_backend, map_unordered
from pipelines.checks import writable_folder
from pipelines.lock import LockSettings, RunLock, Terminated
from pipelines.manifest import Entry, Manifest
from pipelines.provenance import describe_file, provenance
from pipelines.report import write_report
from pipelines.sharding import Shard
from pipelines.stages import PipelineStage, StageCall
from pipelines.store import (FAILED, OK, StageRecord, Store, cache_key, one_line, to_json,
                             within)
from pipelines.timings import write_timings

log = logging.getLogger("physcomp.run")

# Outcome of one stage of one entry in this run.
RAN, CACHED, FAILED_NOW, BLOCKED, NOT_SELECTED = "ok", "cached", "failed", "blocked", "not run"


@dataclass(frozen=True)
class EntryOutcome:
    """What the run did for one entry: per stage one of ok|cached|failed|blocked|not run."""

    entry_id: str
    stages: dict[str, str]
    errors: dict[str, str] = field(default_factory=dict)
    tracebacks: dict[str, str] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """One-line warnings (a damaged cached result recomputed)."""

    @property
    def failed(self) -> bool:
        """A stage failed or was blocked, or has failed rows."""
        return any(s in (FAILED_NOW, BLOCKED) for s in self.stages.values())


@dataclass(frozen=True)
class RunSummary:
    """The outcome of :func:`run_manifest`."""

    out: Path
    shard: Shard
    outcomes: tuple[EntryOutcome, ...]
    log_path: Path
    report: Any = None
    """The :class:`pipelines.report.Report` written, when the run made the report."""
    warnings: tuple[str, ...] = ()
    """Warnings of the run as a whole (a stale lock taken over)."""

    @property
    def failed(self) -> list[str]:
        """Ids of the entries with a failed or blocked stage or a failed row."""
        return sorted(o.entry_id for o in self.outcomes if o.failed)


def failed_rows(record: StageRecord) -> list[str]:
    """``variant: error`` of each row of the record's summary (``rows``) that is not ok."""
    rows = record.result.get("rows") or [] if record.ok else []
    return [f"{row.get('variant', '?')}: {row.get('error') or row.get('status')}"
            for row in rows if isinstance(row, Mapping) and row.get("status") != "ok"]


def _describe(value: Any, key: str = "") -> Any:
    """A JSON-safe description of an entry field for the cache key (files by content)."""
    if isinstance(value, Path) or (key == "fixed_vertices" and isinstance(value, str)):
        return describe_file(value)
    if isinstance(value, Mapping):
        return {k: _describe(v, k) for k, v in value.items()}
    return to_dict(value)


def stage_inputs(stage: PipelineStage, entry: Entry, settings: Any,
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
        # The upstream key too: its unkeyed files (the record's summary) follow from it.
        "upstream": {name: ({"key": rec.key, "digest": rec.digest} if rec.ok
                            else f"failed: {rec.error}")
                     for name, rec in sorted(upstream.items())},
    }


def run_entry(entry: Entry, *, settings: Any, stages: Sequence[PipelineStage], root: Path,
              selected: frozenset[str] | None = None, force: bool = False) -> EntryOutcome:
    """Run (or reuse) every stage of one entry; never raises for a stage's failure.

    ``selected``: the stages to run (None: all); the others are only reused when
    their record is ok and current.
    """
    store = Store(root)
    write_text(store.entry_dir(entry.id) / "entry.json", to_json(to_dict(entry)))
    done: dict[str, StageRecord] = {}
    outcome = EntryOutcome(entry.id, {})
    chosen = {s.name: selected is None or s.name in selected for s in stages}
    bad_inputs = _check_inputs([s for s in stages if chosen[s.name]], entry, settings)
    halted = next(iter(bad_inputs.values()), None)
    for stage in stages:
        turn = _Turn(chosen=chosen[stage.name], force=force and chosen[stage.name],
                     bad_input=bad_inputs.get(stage.name), halted=halted)
        status, record = _stage_outcome(stage, entry, settings, store, done, outcome.warnings,
                                        turn)
        ran = status in (RAN, FAILED_NOW)
        rows = failed_rows(record) if record is not None else []
        if rows:        # an ok stage with failed rows: failed for the entry, rows kept
            status = FAILED_NOW
            record = dataclasses.replace(record, error=f"{stage.name}: {len(rows)} of "
                                         f"{len(record.result['rows'])} rows failed: "
                                         + "; ".join(rows))
        outcome.stages[stage.name] = status
        if record is None:
            continue
        done[stage.name] = record
        if ran:
            outcome.wall_s[stage.name] = record.wall_s
        if status in (FAILED_NOW, BLOCKED):
            outcome.errors[stage.name] = record.error
        if status == FAILED_NOW:
            outcome.tracebacks[stage.name] = record.traceback
    return outcome


def _check_inputs(stages: Sequence[PipelineStage], entry: Entry, settings: Any) -> dict[str, str]:
    """{stage: one-line error} of the stages whose :attr:`PipelineStage.check` refuses the entry."""
    out = {}
    for stage in stages:
        if stage.check is None:
            continue
        try:
            stage.check(entry, settings)
        except Exception as exc:  # noqa: BLE001 - a bad input fails its entry, not the batch
            out[stage.name] = f"{stage.name}: {one_line(exc)}"
    return out


@dataclass(frozen=True)
class _Turn:
    """How one stage of one entry is to be handled in this run."""

    chosen: bool
    """Selected to run (else only reused when current)."""
    force: bool
    """Recompute even a current result."""
    bad_input: str | None = None
    """The error of this stage's input check."""
    halted: str | None = None
    """The first input-check error of the entry: no stage of the entry runs then, and only
    the checked stage's record is replaced."""


def _stage_outcome(stage: PipelineStage, entry: Entry, settings: Any, store: Store,
                   done: Mapping[str, StageRecord], warnings: list[str],
                   turn: _Turn) -> tuple[str, StageRecord | None]:
    """One stage of one entry after the stages in ``done``: its outcome (ok, cached, failed,
    blocked, not run) and its record (None when it has none in this run); ``warnings``
    collects one-line warnings.
    """
    chosen, force, bad_input, halted = turn.chosen, turn.force, turn.bad_input, turn.halted
    if bad_input is not None:
        return FAILED_NOW, store.fail(StageRecord(entry.id, stage.name, FAILED, "",
                                                  error=bad_input))
    missing = [n for n in stage.needs if n not in done or not done[n].ok]
    if missing and not chosen:
        return NOT_SELECTED, None
    if missing and halted is None:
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
    if not missing and input_error is None and not force and \
            _reusable(old, key, store, warnings, retry_rows=chosen):
        return CACHED, old
    if not chosen:
        return NOT_SELECTED, None
    if halted is not None:        # not stored: the stage's old record stays as it was
        return BLOCKED, StageRecord(entry.id, stage.name, FAILED, key, error=halted)
    record = _run_stage(stage, entry, settings, store, upstream, key, inputs, input_error)
    return (RAN if record.ok else FAILED_NOW), record


def _reusable(old: StageRecord | None, key: str, store: Store, warnings: list[str], *,
              retry_rows: bool) -> bool:
    """Whether the stored record ``old`` is a current result for ``key``: ok, same key,
    files intact (a damaged one adds a warning) and, when ``retry_rows``, no failed rows."""
    if old is None or not old.ok or old.key != key:
        return False
    damage = store.damage(old)
    if damage:
        warnings.append(f"entry {old.entry_id}: {old.stage}: the cached result is damaged "
                        f"({damage}); recomputing it")
        return False
    return not (retry_rows and failed_rows(old))


def _run_stage(stage, entry, settings, store, upstream, key, inputs, input_error) -> StageRecord:
    base = StageRecord(entry.id, stage.name, FAILED, key, inputs=inputs)
    if input_error is not None:
        return store.fail(dataclasses.replace(base, error=f"{stage.name}: {one_line(input_error)}"))
    start, cpu = time.perf_counter(), _cpu_seconds()
    with store.workdir(entry.id, stage.name) as tmp:
        try:
            result = stage.func(StageCall(entry, settings, tmp, upstream, store))
        except Exception as exc:  # noqa: BLE001 - isolate the entry, record what happened
            # A PhyscompError is the user-facing kind: its message says it all.
            trace = "" if isinstance(exc, PhyscompError) else traceback.format_exc()
            return store.fail(dataclasses.replace(
                base, error=f"{stage.name}: {one_line(exc)}", traceback=trace,
                wall_s=time.perf_counter() - start, cpu_s=_cpu_seconds() - cpu))
        return store.commit(dataclasses.replace(
            base, status=OK, result=dict(result or {}), wall_s=time.perf_counter() - start,
            cpu_s=_cpu_seconds() - cpu), tmp, unkeyed=stage.unkeyed)


def _cpu_seconds() -> float:
    """CPU time [s] of this process (all its threads) and of the children it has waited for
    (the mesher); under Dask with several task threads per worker it includes the others'."""
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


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
    return config.load_settings(profile or manifest.profile,
                                merge(manifest.settings_overrides, overrides or {}))


@dataclass(frozen=True)
class RunOptions:
    """How a run goes (what it computes is the settings'): the parameter object of
    :func:`run_manifest`."""

    selected: Sequence[str] | None = None
    """The stages to run (None: all); the others are only reused when current."""
    shard: Shard = Shard()
    """The share of the manifest's entries this run does."""
    jobs: int = 1
    """Entries in parallel."""
    backend: Backend = "loky"
    """Local processes (loky) or a dask.distributed cluster (dask)."""
    scheduler: str | None = None
    """Address of a dask.distributed scheduler (backend dask)."""
    force: bool = False
    """Recompute even current results."""
    report: bool = True
    """Write the report at the end (a whole-manifest run whose last stage ran)."""
    break_lock: bool = False
    """Take over the run folder's lock even from a live writer."""
    lock: LockSettings = LockSettings()
    """The lock's timings (pipelines.lock)."""
    notes: Sequence[str] = ()
    """Warning lines found before the run (:func:`pipelines.checks.weight_warnings`), logged
    first."""


def run_manifest(manifest: Manifest, out: str | Path, settings: Any,
                 options: RunOptions = RunOptions(), *, stages: Sequence[PipelineStage] | None = None,
                 progress: Callable[[EntryOutcome], None] | None = None) -> RunSummary:
    """Run the entries of ``options.shard`` of ``manifest`` into the run folder ``out``.

    ``progress`` is called with each entry's outcome as it finishes.  The report
    (:func:`pipelines.report.write_report`: the tables of the manifest's entries, and
    ``timings.csv``) is written into ``out`` at the end when ``options.report`` is true, the
    run covers the whole manifest and its last stage ran; a shard leaves it to ``physcomp
    report`` and writes only its ``timings-shard-I-of-N.csv``.  The run holds the folder's
    lock (:class:`pipelines.lock.RunLock`; ``options.break_lock`` takes over a live one) and
    raises :class:`pipelines.lock.RunLocked` when another writer holds it.
    """
    selected, shard, jobs, backend = options.selected, options.shard, options.jobs, options.backend
    scheduler, force = options.scheduler, options.force
    stages = tuple(pipeline_stages.STAGES if stages is None else stages)
    names = [s.name for s in stages]
    if selected:
        check_stages(selected, names)
    check_backend(backend, jobs, scheduler)
    out = writable_folder(out)
    label = f"-{shard.label}" if shard.label else ""
    entries = shard.select(manifest.entries)
    for path in (out / f"run{label}.log", out / "images"):   # refused before any work
        within(out, path)
    for entry in entries:
        Store(out).entry_dir(entry.id)
    task = functools.partial(run_entry, settings=settings, stages=stages, root=out,
                             selected=frozenset(selected) if selected else None, force=force)
    with RunLock(out, (shard.index, shard.count), break_lock=options.break_lock,
                 settings=options.lock) as held, _logging_to(out / f"run{label}.log"), \
            _logged_stops():
        for message in (*held.warnings, *options.notes):
            log.warning("%s", message)
        started = time.time()
        log.info("run %s: %d of %d entries (shard %d/%d), backend %s, jobs %d, %d cpus, "
                 "into %s", manifest.path, len(entries), len(manifest.entries), shard.index,
                 shard.count, backend, jobs, available_cpus(), out)
        outcomes = sorted(_run_entries(task, entries, backend=backend, jobs=jobs,
                                       scheduler=scheduler, progress=progress),
                          key=lambda o: o.entry_id)
        log.info("done: %d entries, %d failed, %.1f s", len(outcomes),
                 sum(o.failed for o in outcomes), time.time() - started)
        write_text(out / f"run{label}.json", to_json({
            "manifest": str(manifest.path), "shard": [shard.index, shard.count],
            "backend": backend, "jobs": jobs, "stages": list(selected or names),
            "started_at": started, "finished_at": time.time(),
            "entries": {o.entry_id: o.stages for o in outcomes},
            "provenance": provenance({"pipeline": settings}, {"manifest": manifest.path})}))
        written = None
        if options.report and shard.count == 1 and (not selected or names[-1] in selected):
            written = write_report([out], out, manifest, take_lock=False)
            log.info("report written: %s", ", ".join(sorted(written.written)))
        else:
            write_timings(out / f"timings{label}.csv", [out],
                          [(e.id, e.method) for e in entries])
    return RunSummary(out, shard, tuple(outcomes), out / f"run{label}.log", written,
                      tuple(held.warnings))


def _run_entries(task: Callable[[Entry], EntryOutcome], entries: Sequence[Entry], *,
                 backend: Backend, jobs: int, scheduler: str | None,
                 progress: Callable[[EntryOutcome], None] | None) -> list[EntryOutcome]:
    """``task`` of every entry on the backend, largest first; logs each outcome."""
    outcomes = []
    for outcome in map_unordered(task, dispatch_order(entries), backend=backend, jobs=jobs,
                                 scheduler=scheduler):
        _log_outcome(outcome)
        outcomes.append(outcome)
        if progress is not None:
            progress(outcome)
    return outcomes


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


@contextlib.contextmanager
def _logged_stops():
    """Why a run stopped early, written to the run log: Ctrl-C (SIGINT), SIGTERM (a
    scheduler's stop, handled alike), or an error that ends the run (a full disk)."""
    resume = "finished stages are kept; rerun the same command to resume"
    try:
        yield
    except KeyboardInterrupt:
        log.error("interrupted (SIGINT, Ctrl-C); %s", resume)
        raise
    except Terminated:
        log.error("stopped by SIGTERM (a scheduler's time limit or cancel); %s", resume)
        raise
    except (PhyscompError, OSError) as exc:
        log.error("stopped: %s; %s", one_line(exc), resume)
        raise


def _log_outcome(outcome: EntryOutcome) -> None:
    for message in outcome.warnings:
        log.warning("%s", message)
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
