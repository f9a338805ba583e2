"""Run a mesher in an isolated child process: own session, dies with its parent, bounded.

The meshers are C++ libraries that can crash (fTetWild segfaults on some degenerate
inputs), hang or allocate without bound. :func:`run_task` runs one task of
:data:`physcomp.mesh.tasks.TASKS` in a fresh Python process that

- starts a new session (``setsid``), so that a time-out kills its whole process group;
- asks the kernel for SIGKILL when its parent dies (``PR_SET_PDEATHSIG``), and exits at
  once if the parent is already gone, so a killed pipeline leaves no orphan mesher;
- limits its address space (``RLIMIT_AS``), so a runaway allocation fails that input with
  a memory error instead of taking the machine down; an inherited hard limit (a cluster
  scheduler's ``ulimit -v``) is kept when it is lower.

Arrays travel through ``.npz`` files in a private temporary folder, which is also the
child's working directory (fTetWild writes scratch files there). PR_SET_PDEATHSIG is
tied to the parent *thread*: call :func:`run_task` from a thread that outlives the task
(the main thread, or a pool thread).
"""

from __future__ import annotations

import ctypes
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from physcomp.errors import MeshingError
from physcomp.mesh.progress import PROGRESS

PARENT_ENV = "PHYSCOMP_MESHER_PARENT"
"""Environment variable holding the parent's pid, checked by the child after PR_SET_PDEATHSIG."""
_PR_SET_PDEATHSIG = 1
#: Exit code of a child whose task failed with a message (stderr's last line).
TASK_FAILED = 3
#: How often the parent looks for the child's progress lines [s].
_POLL_S = 0.5


@dataclass(frozen=True)
class ChildResult:
    """What a child run returned: its arrays and its cost."""

    arrays: dict
    """Output arrays by name."""
    info: dict
    """JSON-serializable details the task reported."""
    wall_s: float
    """Wall time of the child process [s]."""
    cpu_s: float
    """User + system CPU time of the child process [s]."""


def run_task(task: str, arrays: dict, options: dict, *, time_limit_s: float,
             memory_limit_gb: float, threads: int = 0,
             progress: Callable[[str], None] | None = None) -> ChildResult:
    """Run ``task`` on ``arrays`` (name -> ndarray) with ``options`` (JSON) in a child process.

    ``threads`` > 0 caps libigl's worker threads in the child (IGL_NUM_THREADS).
    ``progress`` gets the child's progress lines (physcomp.mesh.progress) as they come.
    MeshingError when the child fails (its last stderr line), crashes (signal), runs out
    of memory (``memory_limit_gb`` GiB of address space, 0 = unlimited) or passes
    ``time_limit_s`` wall seconds (then its whole process group is killed).
    """
    with tempfile.TemporaryDirectory(prefix="physcomp-mesher-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, **arrays)
        root = str(Path(__file__).resolve().parents[2])  # the child finds this physcomp
        env = {**os.environ, PARENT_ENV: str(os.getpid()), "PYTHONPATH": os.pathsep.join(
            p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        if threads > 0:
            env["IGL_NUM_THREADS"] = str(threads)
        cmd = [sys.executable, "-m", "physcomp.mesh.child", task, str(src), str(dst),
               json.dumps({"options": options, "memory_limit_gb": memory_limit_gb})]
        cpu0, t0 = _children_cpu(), time.perf_counter()
        with open(Path(tmp) / "stderr.txt", "w+") as err:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=err, env=env, cwd=tmp, start_new_session=True)
            try:
                code = _wait(proc, Path(tmp) / "stderr.txt", time_limit_s, progress)
            except subprocess.TimeoutExpired:
                raise MeshingError(f"{task} passed its time limit of {time_limit_s:g} s") from None
            finally:
                _kill_group(proc)
            err.seek(0)
            lines = [ln for ln in err.read().strip().splitlines() if not ln.startswith(PROGRESS)]
            message = (lines or ["no message"])[-1]
        wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
        if code < 0:
            raise MeshingError(f"{task} crashed (signal {-code})")
        if code != 0:
            raise MeshingError(message if code == TASK_FAILED else f"{task} failed: {message}")
        with np.load(dst) as out:
            result = {k: out[k] for k in out.files if k != "_info"}
            info = json.loads(str(out["_info"]))
        return ChildResult(result, info, wall, cpu)


def _wait(proc: subprocess.Popen, err_path: Path, time_limit_s: float,
          progress: Callable[[str], None] | None) -> int:
    """The child's exit code, its progress lines (in its stderr file ``err_path``) passed
    to ``progress`` every :data:`_POLL_S` meanwhile; TimeoutExpired after ``time_limit_s``."""
    if progress is None:
        return proc.wait(timeout=time_limit_s)
    deadline = time.monotonic() + time_limit_s
    with open(err_path, "rb") as err:
        while True:
            try:
                code = proc.wait(timeout=max(0.0, min(_POLL_S, deadline - time.monotonic())))
            except subprocess.TimeoutExpired:
                if time.monotonic() >= deadline:
                    raise
                code = None
            while (line := err.readline()).endswith(b"\n"):    # complete lines only
                text = line.decode(errors="replace").rstrip("\n")
                if text.startswith(PROGRESS):
                    progress(text[len(PROGRESS):])
            err.seek(-len(line), os.SEEK_CUR)              # a line still being written waits
            if code is not None:
                return code


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the child's process group (its session) if anything in it still runs."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _die_with_parent() -> None:
    """In the child: SIGKILL when the parent dies; exit now if it already has."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    parent = os.environ.get(PARENT_ENV)
    if parent is not None and os.getppid() != int(parent):
        os._exit(1)  # the parent died before the request took effect


def _limit_memory(gib: float) -> float:
    """Lower RLIMIT_AS to ``gib`` GiB (0: keep the inherited limit), never above the
    inherited hard limit (a scheduler's ``ulimit -v``), which a process may not raise.
    Returns the limit in force [GiB] (0: none)."""
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = int(gib * 2**30) if gib > 0 else resource.RLIM_INFINITY
    if hard != resource.RLIM_INFINITY and (limit == resource.RLIM_INFINITY or limit > hard):
        limit = hard
    if limit == resource.RLIM_INFINITY:
        return 0.0
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return limit / 2**30


def main(argv: list[str]) -> int:
    """Child entry: ``python -m physcomp.mesh.child TASK IN.npz OUT.npz JSON``."""
    _die_with_parent()
    task, src, dst, payload = argv[0], argv[1], argv[2], json.loads(argv[3])
    limit_gib = _limit_memory(payload["memory_limit_gb"])
    # heavy (physcomp.mesh.tasks: the mesher or solver stack): imported when used
    from physcomp.mesh.tasks import TASKS

    with np.load(src) as data:
        arrays = {k: data[k] for k in data.files}
    try:
        out, info = TASKS[task](arrays, payload["options"])
    except MemoryError:
        print(f"{task} ran out of memory (limit {limit_gib:g} GiB)",
              file=sys.stderr)
        return TASK_FAILED
    except MeshingError as exc:
        print(str(exc), file=sys.stderr)
        return TASK_FAILED
    np.savez(dst, _info=np.array(json.dumps(info)), **out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
