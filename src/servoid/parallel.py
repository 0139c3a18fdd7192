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
- on Dask, set once in every worker process.

Every ``servoid`` command runs inside :func:`one_blas_thread` too: one process of it identifies a 25 s zoo
record 7-11 % faster with one BLAS thread than with two.

Ending: an interrupt in the caller (Ctrl-C; SIGTERM, which the command line hands on as one), a job's error or a
loop that stops consuming ends the local workers at once (the jobs they run included); workers ignore SIGINT (the
caller decides), take SIGTERM's default action, and on Linux end with a caller killed outright.  A worker killed
mid-run is a :class:`~servoid.errors.ServoidError` that says so and how to avoid it.  A local Dask cluster
(``--dask local``) interrupted while it starts is closed once it is up (a second or two), before the interrupt is
raised.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from .atomic import signals_deferred
from .errors import ServoidError
from .extras import require

__all__ = ["check_cores", "limit_to_one_blas_thread", "one_blas_thread", "parallel_map"]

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


def _init_worker(caller: int) -> None:
    """A local worker's start: one BLAS thread; Ctrl-C (SIGINT) ignored, as the caller ends its workers itself
    (:func:`_pool_map`); SIGTERM's default action, not a handler a forked worker inherits from its caller (which
    would take the signal for the job's error and go on); and, on Linux, an end with the caller's: a caller
    killed outright (``kill -9``, the OOM killer) left its workers waiting for jobs for ever."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError, TypeError):  # pragma: no cover - not Linux
        prctl = None
    # PR_SET_PDEATHSIG = 1: SIGTERM when the process that forked this one ends; and if it ended before that line
    if prctl is not None and prctl(1, int(signal.SIGTERM), 0, 0, 0) == 0 and os.getppid() != caller:
        os._exit(1)
    limit_to_one_blas_thread()


def _end_workers(pool) -> None:
    """End ``pool``'s worker processes now, the jobs they run included (``terminate_workers`` from Python 3.14)."""
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:                    # pragma: no cover - Python 3.14
        terminate()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        if process.is_alive():
            process.terminate()


def check_cores(cores: int | None) -> int:
    """The number of local worker processes ``cores`` asks for: ``None`` is every core; anything below 1 (0
    included) is refused, with the same message from every command and study."""
    if cores is None:
        return os.cpu_count() or 1
    if cores < 1:
        raise ServoidError(f"--cores {cores}: give at least 1 worker process (or leave it out for every core)")
    return cores


def parallel_map(fn: Callable, jobs: Iterable, *, cores: int | None = None, dask: str | None = None,
                 purpose: str = "--dask") -> Iterator:
    """``fn(job)`` for every job, each computed with one BLAS thread.

    Parameters
    ----------
    fn : callable
        A module-level function of one job (picklable, as the jobs are).
    jobs : iterable
    cores : int, optional
        Local worker processes (default: every core; below 1 is refused).  With one, or a single job, the jobs run in this
        process, in order.
    dask : str, optional
        A Dask scheduler's address, or ``"local"`` for a local cluster of ``cores`` worker processes.
        Results then come in the order they finish; callers that need the jobs' order sort them.
    purpose : str
        What asks for Dask, for the message when its extra is missing (e.g. ``"sweep --dask"``).

    Returns
    -------
    generator
        Of ``fn(job)``: in the jobs' order, except on Dask.  Consume it inside ``contextlib.closing`` so that
        the pool (or cluster) ends with the loop even when the loop's body raises.  A missing Dask extra and
        a ``cores`` below 1 raise at the call.
    """
    jobs = list(jobs)
    cores = check_cores(cores)
    if dask is not None:
        # imported here, before any job runs: a missing extra is said at once
        return _dask_map(fn, jobs, cores, dask, require("dask.distributed", "dask", purpose))
    if cores == 1 or len(jobs) <= 1:
        return _serial_map(fn, jobs)
    return _pool_map(fn, jobs, cores)


def _serial_map(fn, jobs):
    with one_blas_thread():
        for job in jobs:
            yield fn(job)


def _pool_map(fn, jobs, cores):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    # forked workers inherit the kernels the caller compiled or loaded (fork is not every platform's default:
    # Python 3.14 starts workers from a server on Linux, and macOS and Windows spawn them)
    context = multiprocessing.get_context("fork") if "fork" in multiprocessing.get_all_start_methods() else None
    pool = ProcessPoolExecutor(max_workers=min(cores, len(jobs)), mp_context=context, initializer=_init_worker,
                               initargs=(os.getpid(),))
    try:
        try:
            yield from pool.map(fn, jobs)
        except BrokenProcessPool:
            # a worker killed (the OOM killer, kill -9): a traceback ending in "A process in the process pool was
            # terminated abruptly while the future was running or pending"
            raise ServoidError(f"a worker process ended abruptly (killed by a signal, or by the system when memory "
                               f"ran out) while it ran the jobs; run again with fewer worker processes (--cores "
                               f"{max(1, cores // 2)}), or watch the memory of the machine") from None
    except BaseException:
        # an interrupt (Ctrl-C; SIGTERM, which the command line raises as one), a job's error or the caller's loop
        # ended early (GeneratorExit): the workers end now.  The pool's own shutdown waited for the jobs already
        # handed to them (a zoo plant: tens of seconds), and a SIGTERM left them running after their caller
        _end_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_map(fn, jobs, cores, dask, distributed):
    cluster = None
    try:
        if dask == "local":
            # a Ctrl-C (or SIGTERM) while the cluster starts waits for it to be up, then ends it here: raised inside
            # the constructor, it left a half-built cluster to Dask's exit handler, whose close failed in a traceback
            # (AssertionError: Status.init) after "servoid: interrupted"
            with signals_deferred():
                cluster = distributed.LocalCluster(n_workers=cores, threads_per_worker=1, processes=True,
                                                   dashboard_address=None)
        try:
            client = distributed.Client(cluster if cluster is not None else dask)
        except OSError as exc:
            # a TimeoutError or a refused connection is an OSError: main's handler for files called it "check the
            # path and its permissions, and the free disk space"
            raise ServoidError(f"--dask {dask!r}: cannot reach the Dask scheduler ({exc}); check the address "
                               "(tcp://HOST:PORT) and that the scheduler is running, or use --dask local") from None
        except ValueError as exc:
            # an address Dask cannot parse ('127.0.0.1' without its port): a traceback ending in "ValueError: missing
            # port number in address '127.0.0.1'"
            raise ServoidError(f"--dask {dask!r}: not a Dask scheduler address ({exc}); give tcp://HOST:PORT, e.g. "
                               "tcp://127.0.0.1:8786, or --dask local for a cluster on this machine") from None
        with client:
            # once per worker process, not around each task: a worker of several threads runs tasks at once,
            # and one task's restoring of the limits would undo another's
            client.run(limit_to_one_blas_thread)
            futures = client.map(fn, jobs, pure=False)
            for fut in distributed.as_completed(futures):
                yield fut.result()
    finally:
        if cluster is not None:
            cluster.close()
