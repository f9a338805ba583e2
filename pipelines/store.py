"""The results store of a run folder: one folder and one status record per entry and stage.

Layout under the run folder ``OUT``::

    OUT/entries/<entry id>/<stage>/        files the stage wrote (mesh, history, tables)
    OUT/entries/<entry id>/<stage>.json    its status record (see :class:`StageRecord`)

A stage writes into a temporary folder beside its final one; :meth:`Store.commit`
moves the folder into place with ``os.replace`` and then writes the record
(itself through :func:`physcomp.mesh.io.atomic_output`: a temporary file, fsync,
``os.replace``).  The record is the commit point: a run killed at any moment
leaves either a complete, recorded result or none, never a half-written file
that a later run would trust.

A record's ``key`` is the SHA-256 of everything that determines the result (the
content of the input files and the settings that affect the stage, see
:func:`cache_key`); a re-run skips a stage whose record is ``ok`` with the same
key and whose files are intact.  ``files`` holds the SHA-256 of every file the
stage wrote and ``digest`` hashes them but those of times and provenance (the stage's
``unkeyed`` files): a downstream key changes whenever an upstream result is recomputed
with different content, not when a repaired result is byte-identical, and
:meth:`Store.damage` finds a cached file that was changed, truncated or removed
since it was recorded, so that the stage is recomputed instead of trusted.

Nothing is written through a symbolic link that leads outside the run folder
(:func:`within`, checked where the paths of an entry, the run log and the pictures are
made).

Folders and files are created with the permissions the umask gives (no 0700/0600
temporary folders and files), so a run folder on a group's shared file system is
readable by the group (umask 022) or writable by it (umask 002).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import secrets
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from physcomp.errors import InputError, PhyscompError
from physcomp.files import ensure_folder, write_text

OK = "ok"
FAILED = "failed"

_CHUNK = 1 << 20


def file_digest(path: str | Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def file_digests(folder: str | Path) -> dict[str, str]:
    """{relative POSIX name: SHA-256} of every file under ``folder``, sorted by name."""
    folder = Path(folder)
    return {path.relative_to(folder).as_posix(): file_digest(path)
            for path in sorted(p for p in folder.rglob("*") if p.is_file())}


def combined_digest(files: dict[str, str]) -> str:
    """SHA-256 over the names and digests of :func:`file_digests`."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode())
        h.update(files[name].encode())
    return h.hexdigest()


def folder_digest(folder: str | Path) -> str:
    """SHA-256 over the relative names and contents of every file under ``folder``."""
    return combined_digest(file_digests(folder))


def within(root: str | Path, path: str | Path) -> Path:
    """``path``, a path under the run folder ``root``, when it stays inside ``root``; an
    InputError when it is, or passes through, a symbolic link leading outside it (in a
    group-writable run folder such a link would send a run's writes elsewhere).  Links that
    stay inside the folder, and ``root`` itself being a link, are fine."""
    real_root, real = os.path.realpath(root), os.path.realpath(path)
    if real != real_root and not real.startswith(real_root.rstrip(os.sep) + os.sep):
        raise InputError(path, f"is a symbolic link (or inside one) leading outside the run "
                         f"folder {root} (to {real}); refusing to write there: remove the link")
    return Path(path)


def _json_default(obj: Any) -> Any:
    np = sys.modules.get("numpy")   # a numpy value comes only from code that imported numpy
    if np is not None and isinstance(obj, np.generic):
        return obj.item()
    if np is not None and isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serializable: {type(obj).__name__}")


def to_json(data: Any) -> str:
    """Deterministic JSON (sorted keys); numpy values and paths are converted."""
    return json.dumps(data, sort_keys=True, indent=1, default=_json_default)


def one_line(exc: BaseException) -> str:
    """An exception as results record it: a PhyscompError's message (it names the file and
    the problem), another exception's type and message; white space folded to one line."""
    text = " ".join(str(exc).split())
    if isinstance(exc, PhyscompError):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def cache_key(payload: Any) -> str:
    """SHA-256 of the canonical JSON of ``payload`` (file digests, settings, stage name)."""
    return hashlib.sha256(to_json(payload).encode()).hexdigest()


@dataclass(frozen=True)
class StageRecord:
    """What one stage did for one entry (stored as ``<stage>.json``)."""

    entry_id: str
    stage: str
    status: str                      # OK or FAILED
    key: str                         # cache key of the inputs and settings
    digest: str = ""                 # hash of its keyed output files ("" when failed)
    result: dict = field(default_factory=dict)   # the stage function's JSON-safe summary
    error: str = ""                  # one-line error ("" when ok)
    traceback: str = ""              # traceback of an unexpected error (not a PhyscompError)
    wall_s: float = 0.0              # wall time of the stage [s]
    cpu_s: float = 0.0               # CPU time of the process running it and its children [s]
    finished_at: float = 0.0         # UNIX time the record was written [s]
    inputs: dict = field(default_factory=dict)    # what the key was computed from
    files: dict = field(default_factory=dict)     # {relative name: SHA-256} of its output files

    @property
    def ok(self) -> bool:
        return self.status == OK


class Store:
    """The results store rooted at a run folder (see the module docstring for the layout)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def entry_dir(self, entry_id: str) -> Path:
        """``root/entries/<entry_id>``; an InputError when it leads outside the root
        through a symbolic link (:func:`within`): every path of an entry is made here."""
        return within(self.root, self.root / "entries" / entry_id)

    def stage_dir(self, entry_id: str, stage: str) -> Path:
        return self.entry_dir(entry_id) / stage

    def record_path(self, entry_id: str, stage: str) -> Path:
        return self.entry_dir(entry_id) / f"{stage}.json"

    def load(self, entry_id: str, stage: str) -> StageRecord | None:
        """The record of a stage, or None when it has none (never ran, or interrupted)."""
        return _read_record(self.record_path(entry_id, stage))

    def records(self) -> Iterator[StageRecord]:
        """Every record in the store, sorted by entry id and then stage name."""
        for path in sorted(self.root.glob("entries/*/*.json")):
            record = _read_record(path)
            if record is not None:
                yield record

    @contextlib.contextmanager
    def workdir(self, entry_id: str, stage: str) -> Iterator[Path]:
        """A fresh temporary folder beside the stage's final folder, removed afterwards.

        Commit it with :meth:`commit` inside the ``with`` block.  Leftovers of a
        killed run (an entry is only ever run by one process at a time) are removed.
        """
        parent = ensure_folder(self.entry_dir(entry_id))
        for stale in (*parent.glob(f".{stage}.*.tmp"), *parent.glob(f".{stage}.*.old")):
            shutil.rmtree(stale, ignore_errors=True)
        tmp = parent / f".{stage}.{secrets.token_hex(6)}.tmp"
        tmp.mkdir()              # mode 0777 less the umask (tempfile.mkdtemp would give 0700)
        try:
            yield tmp
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def commit(self, record: StageRecord, workdir: Path,
               unkeyed: tuple[str, ...] = ()) -> StageRecord:
        """Move ``workdir`` into the stage folder and write its record (both atomic).

        ``files`` holds every file; ``digest`` all but those named in ``unkeyed`` (files of
        times and provenance, which differ on every run).  The old record is removed first,
        so that at no moment a record points at files it did not describe.
        """
        final = self.stage_dir(record.entry_id, record.stage)
        self._drop_record(record)
        if final.exists():
            trash = final.with_name(f".{final.name}.{os.getpid()}.old")
            os.replace(final, trash)
            os.replace(workdir, final)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(workdir, final)
        files = file_digests(final)
        keyed = {name: sha for name, sha in files.items() if name not in unkeyed}
        record = dataclasses.replace(record, digest=combined_digest(keyed), files=files)
        return self._write(record)

    def damage(self, record: StageRecord) -> str:
        """What is wrong with the files of an ``ok`` record ("" when they are intact): a
        file changed, truncated or removed since the record was written, or a stray one.
        A record of an older format (no ``files``) is checked by its ``digest``."""
        folder = self.stage_dir(record.entry_id, record.stage)
        if not folder.is_dir():
            return f"its output folder {folder} is missing"
        found = file_digests(folder)
        if not record.files:
            return "" if combined_digest(found) == record.digest else \
                f"its files in {folder} differ from the recorded digest"
        changed = sorted(n for n in record.files if found.get(n) != record.files[n])
        extra = sorted(set(found) - set(record.files))
        if not changed and not extra:
            return ""
        name = (changed or extra)[0]
        what = ("is missing" if name not in found else "is not the recorded file (sha256 "
                "differs: changed or truncated)") if changed else "was not written by the stage"
        more = len(changed) + len(extra) - 1
        return f"{folder / name} {what}" + (f" (and {more} more)" if more else "")

    def fail(self, record: StageRecord) -> StageRecord:
        """Record a failed stage; its old outputs are removed."""
        self._drop_record(record)
        shutil.rmtree(self.stage_dir(record.entry_id, record.stage), ignore_errors=True)
        return self._write(record)

    def _drop_record(self, record: StageRecord) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.record_path(record.entry_id, record.stage))

    def _write(self, record: StageRecord) -> StageRecord:
        record = dataclasses.replace(record, finished_at=time.time())
        write_text(self.record_path(record.entry_id, record.stage),
                   to_json(dataclasses.asdict(record)))
        return record


def _read_record(path: Path) -> StageRecord | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    names = {f.name for f in dataclasses.fields(StageRecord)}
    if not isinstance(data, dict) or not {"entry_id", "stage", "status", "key"} <= set(data):
        return None
    return StageRecord(**{k: v for k, v in data.items() if k in names})
