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
