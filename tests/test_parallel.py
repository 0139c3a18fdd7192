"""Where a study's jobs run (servoid.parallel): in order, and with one BLAS thread wherever they run."""

import os

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from servoid.errors import ServoidError
from servoid.parallel import THREAD_VARIABLES, one_blas_thread, parallel_map


def _blas_threads(job):
    """The job, the largest thread count of the BLAS libraries loaded, and the variables a later one reads."""
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, loaded in the worker if it was not yet)

    counts = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    return job, max(counts), {v: os.environ.get(v) for v in THREAD_VARIABLES}


@pytest.mark.parametrize("cores", [1, 2])
def test_every_job_runs_with_one_blas_thread_in_order_and_the_caller_keeps_its_own(cores, monkeypatch):
    # the caller's own settings, unlike the session's (tests/conftest.py sets one thread): 4, and one unset
    for var in THREAD_VARIABLES[1:]:
        monkeypatch.setenv(var, "4")
    monkeypatch.delenv(THREAD_VARIABLES[0], raising=False)
    with threadpool_limits(limits=2, user_api="blas"):
        before = max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        assert before == 2  # the premise: without the limit a job would see two threads
        env = {v: os.environ.get(v) for v in THREAD_VARIABLES}
        out = list(parallel_map(_blas_threads, range(5), cores=cores))
        assert [o[0] for o in out] == list(range(5))
        assert all(o[1] == 1 for o in out), out
        assert all(o[2] == {v: "1" for v in THREAD_VARIABLES} for o in out)
        # forked workers inherit the caller's two threads: only the pool's initializer brings them to one,
        # and the caller's own process is left as it was
        after = max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        assert after == before and {v: os.environ.get(v) for v in THREAD_VARIABLES} == env


@pytest.mark.parametrize("cores", [-1, 0])
def test_a_core_count_below_one_is_refused_by_name(cores):
    with pytest.raises(ServoidError, match=f"--cores {cores}: give at least 1 worker process"):
        parallel_map(_blas_threads, range(2), cores=cores)


def test_one_blas_thread_restores_the_variables_it_set(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with one_blas_thread():
        assert os.environ["OPENBLAS_NUM_THREADS"] == os.environ["OMP_NUM_THREADS"] == "1"
        assert all(i["num_threads"] == 1 for i in threadpool_info() if i["user_api"] == "blas")
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3" and "OMP_NUM_THREADS" not in os.environ


def _pid_after(seconds):
    """The worker's pid, after ``seconds`` of sleep (a long job)."""
    import time

    time.sleep(seconds)
    return os.getpid()


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (ended, not yet reaped) counts as ended
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads /proc")
def test_a_pool_loop_ended_early_ends_its_workers_at_once_not_after_their_jobs():
    # Ctrl-C (or SIGTERM, which the command line hands on as one) in the caller's loop: the pool's shutdown waited
    # for the jobs already handed to the workers (a zoo plant: tens of seconds), and a SIGTERM left them running
    import time

    from contextlib import closing

    parts = parallel_map(_pid_after, [0.0, 0.0, 30.0, 30.0, 30.0], cores=2)
    with closing(parts):
        first = next(parts)
        time.sleep(0.3)                         # the two workers have taken their 30 s jobs
        t0 = time.perf_counter()
    assert time.perf_counter() - t0 < 5.0
    assert wait_gone([first])


def children(pid):
    """The pids of the processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(d))
    return out


def wait_gone(pids, seconds=5.0):
    """Whether every process of ``pids`` has ended within ``seconds``."""
    import time

    deadline = time.perf_counter() + seconds
    while any(_alive(p) for p in pids) and time.perf_counter() < deadline:
        time.sleep(0.05)
    return not any(_alive(p) for p in pids)


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads /proc")
def test_a_caller_killed_outright_takes_its_workers_with_it():
    # kill -9 (or the OOM killer) of a caller left its workers waiting for jobs for ever; SIGTERM of a caller
    # without the command line's handler (a user's script) did the same
    import signal
    import subprocess
    import sys

    code = ("import sys, time\n"
            "from servoid.parallel import parallel_map\n"
            "def job(s):\n    time.sleep(s)\n    return s\n"
            "parts = parallel_map(job, [0.0, 60.0, 60.0], cores=2)\n"
            "next(parts)\nprint('running', flush=True)\ntime.sleep(60)\n")
    for sig in (signal.SIGKILL, signal.SIGTERM):
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        workers = []
        try:
            assert p.stdout.readline().strip() == "running"
            workers = children(p.pid)
            assert len(workers) == 2
            p.send_signal(sig)
            p.wait(timeout=30)
            assert wait_gone(workers), sig
        finally:
            p.kill()
            p.wait()
            p.stdout.close()
            for w in workers:                   # no orphans left behind when the test fails
                if _alive(w):
                    os.kill(w, signal.SIGKILL)


def test_a_worker_ignores_ctrl_c_and_ends_on_sigterm():
    # a forked worker inherits its caller's handlers: the command line's SIGTERM handler would have the worker take
    # the signal for its job's error and go on (and Ctrl-C is the caller's to handle: it ends its workers)
    import subprocess
    import sys

    code = ("import os, signal\n"
            "signal.signal(signal.SIGTERM, lambda *a: None)\n"
            "from servoid.parallel import _init_worker\n"
            "_init_worker(os.getppid())\n"
            "print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN, signal.getsignal(signal.SIGTERM) == "
            "signal.SIG_DFL)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["True", "True"], out.stderr
    # a worker whose caller has already gone (before its end could be tied to the caller's) ends at once
    code = "import os\nfrom servoid.parallel import _init_worker\n_init_worker(os.getppid() + 1)\nprint('ran')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "ran" not in out.stdout


def test_a_dask_address_without_its_port_is_refused_by_name():
    # `servoid sweep --dask 127.0.0.1` ended in a traceback: "ValueError: missing port number in address"
    pytest.importorskip("dask.distributed")
    with pytest.raises(ServoidError, match=r"--dask '127.0.0.1': not a Dask scheduler address .*tcp://HOST:PORT"):
        list(parallel_map(_blas_threads, range(2), dask="127.0.0.1"))


def _killed_at_two(job):
    """The job; job 2 kills its own worker (as the OOM killer would)."""
    import signal

    if job == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return job


def test_a_worker_killed_mid_run_is_said_in_words_with_the_fix():
    # a traceback ending in "BrokenProcessPool: A process in the process pool was terminated abruptly"
    with pytest.raises(ServoidError, match=r"a worker process ended abruptly .* \(--cores 1\)"):
        list(parallel_map(_killed_at_two, range(4), cores=2))


def test_a_ctrl_c_while_the_local_dask_cluster_starts_closes_the_cluster():
    # raised inside LocalCluster(...), the interrupt left a half-built cluster to Dask's exit handler, whose close
    # ended "servoid sweep --dask local" in a traceback (AssertionError: Status.init) after "servoid: interrupted"
    import signal
    import threading
    import types

    from servoid.parallel import _dask_map

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    closed = []

    class LocalCluster:
        def __init__(self, **kwargs):
            os.kill(os.getpid(), signal.SIGINT)         # Ctrl-C while the workers start
            self.up = True                              # the rest of the start-up

        def close(self):
            closed.append(self.up)

    def client(*a, **k):
        raise AssertionError("the jobs were handed to the cluster after the interrupt")

    fake = types.SimpleNamespace(LocalCluster=LocalCluster, Client=client)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            next(_dask_map(abs, [1, 2], 2, "local", fake))
    finally:
        signal.signal(signal.SIGINT, previous)
    assert closed == [True]
