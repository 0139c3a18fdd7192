"""``servoid bench``: the peers' ratios printed beside each figure; the start-up probes (imports, compile cache)."""

import pytest
from conftest import JIT_DISABLED

import servoid
from servoid.experiments.bench import peer_ratios


def test_peer_ratios_name_each_peer_or_say_absent():
    assert peer_ratios(100.0, {"numpy RLS": 4000.0, "padasip": 5400.0, "filterpy": None}) == \
        "numpy RLS 40x, padasip 54x, filterpy absent"


def test_import_time_reports_the_heavy_modules_an_import_loads():
    from servoid.experiments.bench import _import_time

    seconds, heavy = _import_time("servoid", repeat=1)
    assert seconds > 0 and heavy == []
    # the same probe names them when they are loaded (as the environment imports: no prefix to fill)
    assert _import_time("scipy.signal", repeat=1, bytecode=False)[1] == ["scipy", "scipy.signal"]


def test_import_time_reads_cached_bytecode_and_writes_none_into_the_package(monkeypatch, tmp_path):
    # an installed package has its .pyc files; an environment that keeps none (PYTHONDONTWRITEBYTECODE) timed the
    # compilation of every module instead.  The probe's processes keep their bytecode in a prefix of their own
    import pathlib
    import subprocess
    import sys

    from servoid.experiments.bench import _import_time, bytecode_env

    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    package = pathlib.Path(servoid.__file__).parent
    before = set(package.rglob("*.pyc"))
    subprocess.run([sys.executable, "-c", "import servoid"], env=bytecode_env(tmp_path), check=True)
    assert any(tmp_path.rglob("servoid/identification*.pyc"))
    assert _import_time("servoid", repeat=1)[0] > 0
    assert set(package.rglob("*.pyc")) == before


@pytest.mark.skipif(JIT_DISABLED, reason="without the JIT nothing is compiled or cached")
def test_a_second_process_compiles_no_kernel(tmp_path):
    # numba's on-disk cache (cache=True on every kernel): the first identify in a fresh cache compiles,
    # the next process loads every kernel it needs from the cache
    from servoid.experiments.bench import _first_identify

    path = str(servoid.example_path("servo-benchmark"))
    _, cold = _first_identify(path, str(tmp_path))
    _, warm = _first_identify(path, str(tmp_path))
    assert cold["compiled"] > 0 and cold["from_cache"] == 0
    assert warm["compiled"] == 0 and warm["from_cache"] > 0


def test_part_2_prints_the_independent_reference_and_both_ratios():
    # a 0.5 s benchmark record: the rows and ratios are printed, not timed here
    from conftest import config_from

    from servoid.experiments.bench import REFERENCE_ROW, _bench_closed_loop

    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    lines = []
    out = _bench_closed_loop(cfg, 501, lines.append, {})
    text = "\n".join(lines)
    assert REFERENCE_ROW in out and out[REFERENCE_ROW] > 0
    assert "ratio fused kernel, 1 substep / the independent reference" in text
    assert "ratio Python pipeline (uncertainty = 'none') / the independent reference" in text
    # one width for every row, the longest name's: the figures and the peers' ratios line up
    rows = [next(line for line in lines if line.startswith("   " + name)) for name in out]
    assert len(rows) == 5 and len({line.index("numpy RLS") for line in rows}) == 1


def test_the_peak_memory_of_a_child_is_its_own_not_its_parents():
    # ru_maxrss survives execve on Linux: a child of a 300 MiB parent reported >= 300 MiB (bench's 10- and
    # 40-trial sweeps both read the bench process's own 417.2 MiB)
    import subprocess
    import sys

    from servoid.experiments.bench import own_peak_mib

    big = bytearray(300 * 2**20)
    big[::4096] = b"\1" * len(big[::4096])
    assert own_peak_mib() >= 300
    code = "from servoid.experiments.bench import own_peak_mib; print(own_peak_mib())"
    child = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert 5 < child < 150
    del big


def test_part_1_leaves_the_first_calls_one_off_cost_out_and_names_absent_peers(monkeypatch):
    """update() called from Python is timed after an untimed run, as every other figure: a first call that compiles
    its kernel (a fresh install) read 760309 ns per sample against 2556 warm.  Without padasip and filterpy their
    rows are left out and each ratio says 'absent'."""
    import sys
    import time

    from conftest import config_from

    import servoid.experiments.bench as bench
    from servoid.identification import derivatives_for

    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    real = bench.build_estimator
    first = []

    def slow_first_call(*a, **k):
        est = real(*a, **k)
        update = est.update

        def once_slow(*args):
            if not first:
                first.append(1)
                time.sleep(0.5)          # a one-off cost: 1 ms per sample of this 501-sample record
            return update(*args)
        est.update = once_slow
        return est

    monkeypatch.setattr(bench, "build_estimator", slow_first_call)
    monkeypatch.setitem(sys.modules, "padasip", None)             # import padasip raises ImportError
    monkeypatch.setitem(sys.modules, "filterpy", None)
    monkeypatch.setitem(sys.modules, "filterpy.kalman", None)
    lines = []
    out = bench._bench_update(cfg, log, vel, acc, lines.append)
    assert out["ProposedIdentifier.update() called from Python"] < 0.5e9 / 501 / 2
    assert "padasip FilterRLS.adapt" not in out and "filterpy KalmanFilter predict+update" not in out
    text = "\n".join(lines)
    assert "padasip absent, filterpy absent" in text


def test_part_1_says_what_a_hold_step_and_its_peers_are():
    """Part 1 printed 'exact hold step (RLS / proposed update)' and said nowhere what a hold step was: it prints
    the update's equations and names the peers' work."""
    from conftest import config_from

    import servoid.experiments.bench as bench
    from servoid.identification import derivatives_for

    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    log = servoid.simulate(cfg)
    lines = []
    out = bench._bench_update(cfg, log, *derivatives_for(log, cfg), lines.append)
    text = "\n".join(lines)
    assert bench.UPDATE_LEGEND in lines and text.index(bench.UPDATE_LEGEND) < text.index("exact hold step (RLS")
    for term in ("X <- d X + c phi phi^T", "theta = X^-1 F", "gradient step:", "padasip's FilterRLS",
                 "filterpy's Kalman filter"):
        assert term in bench.UPDATE_LEGEND, term
    assert all(name.split(" (")[0] in bench.UPDATE_LEGEND for name in ("exact hold step", "gradient step"))
    assert "exact hold step (RLS / proposed update)" in out


def test_bench_runs_where_there_is_no_resource_module_and_reports_no_peak():
    # Windows has no ``resource`` module (nor /proc): imported at the top, it stopped ``servoid bench`` at its
    # import with "No module named 'resource'"
    import subprocess
    import sys

    code = ("import builtins, sys\n"
            "sys.modules['resource'] = None\n"
            "from servoid.experiments.bench import bench_table, own_peak_mib\n"
            "real = builtins.open\n"
            "def no_proc(file, *args, **kwargs):\n"
            "    if str(file).startswith('/proc/'):\n"
            "        raise FileNotFoundError(file)\n"
            "    return real(file, *args, **kwargs)\n"
            "builtins.open = no_proc\n"
            "print(own_peak_mib())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-1500:]
    assert out.stdout.split() == ["nan"]
