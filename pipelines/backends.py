"""Where entries run: in this process, in local joblib (loky) processes, or on a Dask cluster.

:func:`map_unordered` calls a picklable function on each item and yields the
results as they finish.  Each worker process gets ``cpus // jobs`` BLAS/OpenMP
threads (at least one), so ``--jobs K`` workers do not oversubscribe the cores:

- ``loky`` (default): joblib's process pool; the limits are set as environment
  variables (``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``,
  ``NUMBA_NUM_THREADS``, ...) when the workers start, through joblib's
  ``inner_max_num_threads``, and with threadpoolctl around each task (for pools
  already loaded).  ``jobs == 1`` runs in this process with every core.
- ``dask``: tasks go to an existing ``dask.distributed`` scheduler (``--scheduler
  ADDRESS``); threadpoolctl limits each task to the worker's cores divided by its
  task threads.  The workers must see the run folder (a shared file system on a
  cluster).

Code that starts threads of its own (the fTetWild mesher) asks :func:`worker_threads`.

The CPU count is the allocation, not the machine: ``SLURM_CPUS_PER_TASK`` when
set, else the CPUs this process may run on (``os.sched_getaffinity``), as the
mesher counts them (:func:`physcomp.mesh.tetrahedralize.allocated_threads`, the one
CPU counter).
"""

from __future__ import annotations

import functools
import typing
from typing import Callable, Iterable, Iterator, Literal, TypeVar

from physcomp.errors import ConfigError, PhyscompError
from physcomp.mesh.settings import allocated_threads as available_cpus

T = TypeVar("T")
R = TypeVar("R")

Backend = Literal["loky", "dask"]
BACKENDS: tuple[str, ...] = typing.get_args(Backend)


def threads_per_worker(jobs: int, cpus: int | None = None) -> int:
    """BLAS/OpenMP threads for each of ``jobs`` workers sharing ``cpus`` cores (>= 1)."""
    cpus = available_cpus() if cpus is None else cpus
    return max(1, cpus // max(1, jobs))


#: The thread share of the task running in this process (set by the worker wrapper).
_worker_threads: int | None = None


def worker_threads() -> int:
    """Threads the current task may use: its worker's share, else every allocated CPU."""
    return _worker_threads or available_cpus()


def map_unordered(func: Callable[[T], R], items: Iterable[T], *, backend: Backend = "loky",
                  jobs: int = 1, scheduler: str | None = None) -> Iterator[R]:
    """``func(item)`` for every item, yielded in order of completion.

    ``func`` and the items must be picklable (module-level functions, dataclasses).
    ``jobs`` is the number of local worker processes (loky); for dask the cluster
    decides and ``scheduler`` is its address (required).
    """
    items = list(items)
    check_backend(backend, jobs, scheduler)
    if backend == "loky":
        if jobs == 1 or len(items) <= 1:
            yield from map(func, items)
            return
        yield from _loky(func, items, jobs)
    else:
        yield from _dask(func, items, scheduler)


def check_backend(backend: str, jobs=1, scheduler: str | None = None) -> None:
    """ConfigError unless ``backend`` is one of :data:`BACKENDS`, ``jobs`` (``--jobs``) an
    integer >= 1 and, for dask, a ``scheduler`` address is given."""
    if backend not in BACKENDS:
        raise ConfigError(f"--backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"--jobs {jobs}: expected an integer >= 1")
    if backend == "dask" and not scheduler:
        raise ConfigError("--backend dask needs --scheduler ADDRESS of a running "
                          "dask.distributed scheduler (e.g. tcp://host:8786)")


def _loky(func, items, jobs: int):
    # heavy: the process backend, loaded when entries run in parallel
    import joblib
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    jobs = min(jobs, len(items))
    threads = threads_per_worker(jobs)
    task = functools.partial(_limited_call, func, threads)
    with joblib.parallel_config(backend="loky", inner_max_num_threads=threads):
        parallel = joblib.Parallel(n_jobs=jobs, return_as="generator_unordered")
        try:
            yield from parallel(joblib.delayed(task)(item) for item in items)
        except TerminatedWorkerError as exc:
            raise PhyscompError(f"a worker process died ({exc.__class__.__name__}; out of "
                                "memory?); the finished entries are kept: rerun to resume, "
                                "with fewer --jobs") from None


def _dask(func, items, scheduler: str):
    try:
        # optional (dask.distributed): the cluster backend
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--backend dask needs dask.distributed: "
                          "pip install 'physcomp[dask]'") from None
    try:
        client = Client(scheduler, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    with client:
        futures = client.map(functools.partial(_limited_call, func, None), items, pure=False)
        for future in as_completed(futures):
            yield future.result()


def _limited_call(func, threads: int | None, item):
    """``func(item)`` with BLAS/OpenMP pools limited to ``threads`` (None: the share of the
    Dask worker running it) and :func:`worker_threads` telling that share."""
    global _worker_threads
    # heavy: loaded when BLAS threads are capped
    from threadpoolctl import threadpool_limits

    if threads is None:
        # optional (dask.distributed): the cluster backend
        from distributed import get_worker

        threads = threads_per_worker(get_worker().state.nthreads)
    _worker_threads = threads
    with threadpool_limits(limits=threads):
        return func(item)
