"""Where a study's jobs run: this process, local worker processes or a Dask cluster, with one BLAS thread each.

Every study (the zoo, sweeps, tuning, the accuracy and load-change studies, ``servoid reproduce``) is a list
of independent jobs whose work is closed-loop simulation and regressions of a few columns: matrices of
``N x p`` with ``p <= 8``.  A multithreaded BLAS gains nothing on them, and two worker processes each
spinning a BLAS thread per core on a 2-core machine fight over the cores: the 48-plant zoo took 93-105 s
with numpy's and scipy's OpenBLAS at their default of one thread per core and 41 s with one thread per
process, to the same last digit (``docs/performance.md``).  So every job runs with one BLAS thread:

- in this process, inside :func:`one_blas_thread` (the caller's setting is restored after);
- in each local worker process, set once by the pool's initializer, for the libraries already loaded
  (``threadpoolctl``) and for those loaded later (``OPENBLAS_NUM_THREADS`` and its kin);
- on Dask, inside :func:`one_blas_thread` around each job.

Every ``servoid`` command runs inside :func:`one_blas_thread` too: one process of it identifies a 25 s zoo
record 7-11 % faster with one BLAS thread than with two.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from .extras import require

__all__ = ["limit_to_one_blas_thread", "one_blas_thread", "parallel_map"]

#: The variables the BLAS and OpenMP runtimes read when they are loaded.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def one_blas_thread():
    """Within the block, one BLAS thread: for the libraries loaded now (``threadpoolctl``) and for those
    loaded inside it (the variables of :data:`THREAD_VARIABLES`); both are restored after.  A library first
    loaded inside the block keeps its one thread."""
    from threadpoolctl import threadpool_limits

    saved = {var: os.environ.get(var) for var in THREAD_VARIABLES}
    os.environ.update({var: "1" for var in THREAD_VARIABLES})
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def limit_to_one_blas_thread() -> None:
    """One BLAS thread for the rest of this process's life (a local worker's initializer, a test session)."""
    from threadpoolctl import threadpool_limits

    os.environ.update({var: "1" for var in THREAD_VARIABLES})
    threadpool_limits(limits=1, user_api="blas")


class _OneThread:
    """``fn(job)`` inside :func:`one_blas_thread` (a job run in this process, or a Dask task; picklable)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def __call__(self, job):
        with one_blas_thread():
            return self.fn(job)


def parallel_map(fn: Callable, jobs: Iterable, *, cores: int | None = None, dask: str | None = None) -> Iterator:
    """``fn(job)`` for every job, each computed with one BLAS thread.

    Parameters
    ----------
    fn : callable
        A module-level function of one job (picklable, as the jobs are).
    jobs : iterable
    cores : int, optional
        Local worker processes (default: every core).  With one, or a single job, the jobs run in this
        process, in order.
    dask : str, optional
        A Dask scheduler's address, or ``"local"`` for a local cluster of ``cores`` worker processes.
        Results then come in the order they finish; callers that need the jobs' order sort them.

    Returns
    -------
    iterator
        Of ``fn(job)``: in the jobs' order, except on Dask.  A missing Dask extra raises at the call.
    """
    jobs = list(jobs)
    cores = cores or os.cpu_count() or 1
    if dask is not None:
        # imported here, before any job runs: a missing extra is said at once
        return _dask_map(fn, jobs, cores, dask, require("dask.distributed", "dask", "--dask"))
    if cores == 1 or len(jobs) <= 1:
        return map(_OneThread(fn), jobs)
    return _pool_map(fn, jobs, cores)


def _pool_map(fn, jobs, cores):
    from concurrent.futures import ProcessPoolExecutor

    # the default start method on Linux forks: workers inherit the kernels the caller compiled or loaded
    with ProcessPoolExecutor(max_workers=min(cores, len(jobs)), initializer=limit_to_one_blas_thread) as pool:
        yield from pool.map(fn, jobs)


def _dask_map(fn, jobs, cores, dask, distributed):
    cluster = distributed.LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                                       dashboard_address=None) if dask == "local" else None
    try:
        with distributed.Client(cluster if cluster is not None else dask) as client:
            futures = client.map(_OneThread(fn), jobs, pure=False)
            for fut in distributed.as_completed(futures):
                yield fut.result()
    finally:
        if cluster is not None:
            cluster.close()
