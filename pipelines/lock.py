"""One writer per run folder: a lock file naming its holder, with stale-lock recovery.

``physcomp run`` (and ``evaluate``) hold ``OUT/run.lock`` while they run; ``physcomp
report`` holds it on its destination while it writes the tables.  A shard of a job
array holds ``OUT/run-shard-I-of-N.lock`` instead, so that the shards of one split may
share a run folder (their entries are disjoint) while a whole run, another split (a
different N) or the same shard twice are refused.  The lock file is JSON::

    {"host": "node17", "pid": 4242, "process_start": 123456, "started_at": "2026-...Z",
     "shard": [0, 1], "command": "physcomp run m.yaml -o results"}

Taking it is atomic also on NFS: the holder's record is written to a private file that
is then hard-linked to the lock's name (``os.link`` fails when the name exists).  A
second writer gets :class:`RunLocked`, one line naming the holder.

A lock is **stale** (its holder is gone without releasing it: SIGKILL, a node crash) when

- its holder ran on this host and its pid is no longer running (or is now another
  process: the start time in ``/proc`` differs), or
- its holder ran on another host and the lock file has not been refreshed for
  :attr:`LockSettings.stale_after_s`: the holder touches it every
  :attr:`LockSettings.heartbeat_s` from a background thread.  This needs the hosts'
  clocks to agree to well within ``stale_after_s`` (NTP on a cluster);

a stale lock is taken over with a warning.  ``--break-lock`` takes over any lock (for a
holder known to be dead before the age rule says so).  The lock is released on every way
out of the ``with`` block: normal end, an error, KeyboardInterrupt, and SIGTERM (what
SLURM sends at a time limit or ``scancel``), which is turned into :class:`Terminated`
(a SystemExit with code 143) while the lock is held.  Only SIGKILL and a crash of the
machine leave it behind.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import secrets
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from physcomp.errors import PhyscompError

#: The lock of a writer of the whole folder (a run of the whole manifest, a report).
WHOLE = "run.lock"


class Terminated(SystemExit):
    """SIGTERM received while a lock is held (a scheduler's time limit or cancel): ends the
    process like Ctrl-C does, through the ``with`` blocks; its code is 128 + 15."""


@dataclass(frozen=True)
class LockSettings:
    """How a run folder's lock is kept alive and when another host's lock counts as stale."""

    heartbeat_s: float = 30.0
    """Interval at which the holder refreshes its lock file's modification time [s]."""
    stale_after_s: float = 900.0
    """A lock held from another host and not refreshed for this long is taken over [s];
    much longer than ``heartbeat_s``, and than the clock differences between hosts."""

    def __post_init__(self):
        if not 0 < self.heartbeat_s < self.stale_after_s:
            raise ValueError("lock: need 0 < heartbeat_s < stale_after_s")


class RunLocked(PhyscompError):
    """The run folder is locked by another live writer."""


@dataclass(frozen=True)
class Holder:
    """Who holds a lock (the lock file's content)."""

    host: str
    pid: int
    process_start: int | None
    started_at: str
    shard: tuple[int, int]
    command: str

    def describe(self) -> str:
        what = "a whole-folder writer" if self.shard[1] == 1 else \
            f"shard {self.shard[0]}/{self.shard[1]}"
        return (f"{what} ({self.command!r}) on host {self.host}, pid {self.pid}, since "
                f"{self.started_at}")


def lock_name(shard: tuple[int, int]) -> str:
    """The lock file name of a writer of ``shard`` (index, count); (0, 1) is the whole."""
    return WHOLE if shard[1] == 1 else f"run-shard-{shard[0]}-of-{shard[1]}.lock"


def conflicts(a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether writers of shards ``a`` and ``b`` may touch the same entries."""
    return a[1] == 1 or b[1] == 1 or a[1] != b[1] or a[0] == b[0]


def _process_start(pid: int) -> int | None:
    """Start time of process ``pid`` in clock ticks since boot (None where unknown)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def _alive(holder: Holder) -> bool:
    """Whether the holder's process (on this host) still runs."""
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass                             # runs, as another user
    start = _process_start(holder.pid)
    return holder.process_start is None or start is None or start == holder.process_start


def _read(path: Path) -> Holder | None:
    try:
        data = json.loads(path.read_text())
        return Holder(str(data["host"]), int(data["pid"]), data.get("process_start"),
                      str(data["started_at"]), tuple(data["shard"]), str(data["command"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_holder(path: Path, holder: Holder) -> None:
    """Create ``path`` (it must not exist) holding ``holder``."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    with os.fdopen(fd, "w") as f:
        json.dump(holder.__dict__, f)


def stale_reason(path: Path, holder: Holder, host: str, settings: LockSettings,
                 break_lock: bool = False) -> str | None:
    """Why the lock file ``path`` of ``holder`` may be taken over by a writer on ``host``,
    or None while it holds: --break-lock; an unreadable file older than a heartbeat; a
    holder on this host whose process is gone; one elsewhere not refreshed for
    ``settings.stale_after_s``."""
    if break_lock:
        return "--break-lock"
    if holder.host == host and holder.pid != -1:
        return None if _alive(holder) else f"its process {holder.pid} is gone"
    try:
        age = time.time() - path.stat().st_mtime
    except FileNotFoundError:
        return "released"
    if holder.pid == -1:
        return f"unreadable lock file, {age:.0f} s old" if age > settings.heartbeat_s else None
    if age > settings.stale_after_s:
        return f"not refreshed for {age:.0f} s (> LockSettings.stale_after_s)"
    return None


class RunLock:
    """The lock of one writer of a run folder; use as a context manager.

    ``folder`` must exist.  :attr:`warnings` collects one line per lock taken over.
    """

    def __init__(self, folder: str | Path, shard: tuple[int, int] = (0, 1), *,
                 break_lock: bool = False, settings: LockSettings = LockSettings()):
        self.folder = Path(folder)
        self.shard = tuple(shard)
        self.path = self.folder / lock_name(self.shard)
        self.break_lock = break_lock
        self.settings = settings
        self.warnings: list[str] = []
        self.me = Holder(platform.node(), os.getpid(), _process_start(os.getpid()),
                         datetime.datetime.now(datetime.timezone.utc).isoformat(
                             timespec="seconds"), self.shard,
                         " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sigterm: tuple | None = None     # (the handler replaced,) while trapped

    # --- taking and releasing ----------------------------------------------------------------

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> None:
        """Take the lock or raise :class:`RunLocked` naming the live holder."""
        for _ in range(5):
            if self._link():
                break
            self._clear(self.path)
        else:
            raise RunLocked(f"{self.folder}: cannot take the lock {self.path.name} "
                            "(it keeps being replaced by other writers)")
        try:
            for other in sorted(self.folder.glob("run*.lock")):
                holder = _read(other) if other != self.path else None
                if holder is not None and conflicts(self.shard, holder.shard):
                    self._clear(other)
        except BaseException:
            self._unlink_own()
            raise
        self._start_heartbeat()
        self._trap_sigterm()

    def release(self) -> None:
        """Give the lock up (only if it is still this writer's)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._sigterm is not None:
            previous = self._sigterm[0]
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
            self._sigterm = None
        self._unlink_own()

    def _link(self) -> bool:
        """Create the lock file holding :attr:`me` atomically; False when it exists."""
        private = self.folder / f".{self.path.name}.{secrets.token_hex(6)}"
        _write_holder(private, self.me)
        try:
            os.link(private, self.path)
            return True
        except FileExistsError:
            return False
        except OSError:
            # NFS may report an error for a link that was made (a retransmitted request).
            if os.stat(private).st_nlink == 2:
                return True
        finally:
            os.unlink(private)
        try:        # a file system without hard links: exclusive creation instead
            _write_holder(self.path, self.me)
            return True
        except FileExistsError:
            return False

    def _clear(self, path: Path) -> None:
        """Remove the conflicting lock ``path`` when it is stale (or --break-lock), else raise
        RunLocked naming its holder."""
        holder = _read(path)
        if holder is None:
            if not path.exists():
                return                   # released meanwhile
            holder = Holder("?", -1, None, "?", (0, 1), "?")   # unreadable: a crash mid-write
        reason = stale_reason(path, holder, self.me.host, self.settings, self.break_lock)
        if reason is None:
            raise RunLocked(f"{self.folder}: locked by {holder.describe()}; wait for it to end, "
                            "or pass --break-lock if it is dead")
        # Rename first: only the lock judged stale is removed, never one taken meanwhile.
        moved = path.with_name(f".{path.name}.stale.{secrets.token_hex(6)}")
        try:
            os.replace(path, moved)
        except FileNotFoundError:
            return
        if _read(moved) != (None if holder.pid == -1 else holder):
            with contextlib.suppress(OSError):
                os.link(moved, path)     # someone else's fresh lock: put it back
            os.unlink(moved)
            raise RunLocked(f"{self.folder}: another writer took the lock meanwhile")
        os.unlink(moved)
        self.warnings.append(f"{self.folder}: took over the lock of {holder.describe()}: "
                             f"{reason}")

    def _unlink_own(self) -> None:
        if _read(self.path) == self.me:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)

    # --- while held ----------------------------------------------------------------------------

    def _start_heartbeat(self) -> None:
        self._stop.clear()

        def beat():
            while not self._stop.wait(self.settings.heartbeat_s):
                with contextlib.suppress(OSError):
                    os.utime(self.path)

        self._thread = threading.Thread(target=beat, name="physcomp-lock-heartbeat",
                                        daemon=True)
        self._thread.start()

    def _trap_sigterm(self) -> None:
        """SIGTERM ends the process through the ``with`` block (releasing the lock)."""
        if threading.current_thread() is not threading.main_thread():
            return

        def terminate(signum, frame):
            raise Terminated(128 + signum)

        self._sigterm = (signal.signal(signal.SIGTERM, terminate),)
