"""``servoid bench``: speed measured side by side on this machine, printed with ratios.

1. ns per sample of each on-line update alone (compiled loops over one record), the cost
   of one ``update()`` call from Python, and the same RLS work in a plain numpy loop and,
   when installed (``pip install 'servoid[bench]'``), padasip's ``FilterRLS`` and filterpy's
   ``KalmanFilter``;
2. ns per sample of the full closed loop with identification (plant, controller, sensor,
   differentiator, estimation system, update: the fused kernel), the same in the
   Python pipeline, and an independent yardstick: the same loop hand-written for the servo
   benchmark alone (:mod:`servoid.experiments.bench_reference`), with both ratios to it;

every figure of 1 and 2 printed with its ratio to the peers measured in the same run (the
numpy loop, padasip, filterpy: "absent" when not installed);
3. Monte Carlo throughput (samples per second) on 1 core and on all cores, each after a warm-up sweep
   (the workers' compiling or loading of the kernel is part 4's start-up, not throughput), and the peak memory
   of a one-process sweep of two numbers of trials, each in a fresh process that reports its own peak
   (:func:`own_peak_mib`; flat in the number of trials);
4. start-up: ``import servoid`` and ``import servoid.cli`` (best of 5 fresh processes reading cached
   bytecode, as an installed package does, and, where the environment keeps none, also as it imports; with the
   heavy dependencies they loaded: none is expected, numba and scipy come with the first kernel
   or filter); cold and warm start (first run compiling the kernels into a fresh cache, then
   loading it), for one sweep trial and for the first ``identify`` with the kernels compiled
   in each run (the warm run should compile none).
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..api import example_path, load_config, simulate
from ..assessment import clear_memo
from ..estimators.information import forgetting_constants
from ..atomic import atomic_write_json
from ..identification import build_estimator, derivatives_for, identify
from ..estimators.registry import METHODS
from ..io.config import parse_config
from ..parallel import check_cores
from ..progress import Progress
from .bench_kernels import loop_gradient, loop_information, loop_proposed
from .bench_reference import reference_run
from .montecarlo import SweepSpec, run_sweep
from .report import check_readme, update_readme
from ..tables import Table

__all__ = ["run_bench", "bench_table", "peer_ratios", "REFERENCE_ROW", "UPDATE_LEGEND"]

#: Part 1's rows named (the output said "exact hold step" and what it was nowhere)
UPDATE_LEGEND = ("   (exact hold step: one least-squares-with-forgetting update over a sample held, X <- d X + c phi phi^T,\n"
                 "    F <- d F + c phi y, theta = X^-1 F (docs/method.md), the work of one RLS or proposed update;\n"
                 "    gradient step: one on-line gradient update; the proposed identifier adds its estimation system;\n"
                 "    the peers run the same regression: a numpy RLS loop, padasip's FilterRLS, filterpy's Kalman filter)")

#: Part 2's row of the independent reference loop (:mod:`servoid.experiments.bench_reference`).
REFERENCE_ROW = "independent reference: the loop hand-written for this plant (no checks, faults, refusals)"


def _best(fn, repeat=5) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _numpy_rls(Phi, Y, P0, lam):
    """RLS with forgetting in plain numpy, one sample at a time (the reference loop)."""
    P, theta = P0.copy(), np.zeros(Phi.shape[1])
    for k in range(Y.shape[0]):
        phi = Phi[k]
        g = P @ phi
        den = lam + phi @ g
        theta = theta + g * (Y[k] - phi @ theta) / den
        P = (P - np.outer(g, g) / den) / lam
    return theta


def _startup(cfg_path: str, cache: str) -> float:
    code = ("import time; t = time.perf_counter(); import servoid; from servoid.experiments.montecarlo import "
            "SweepSpec, run_sweep; raw = servoid.load_config(%r).raw; raw['simulation']['duration'] = 1.0; "
            "run_sweep(SweepSpec(raw, trials=1), cores=1, progress=None); print(time.perf_counter() - t)") % cfg_path
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


#: Dependencies that ``import servoid`` should not load (numba and scipy come with the first kernel or filter).
HEAVY_MODULES = ("numba", "scipy", "scipy.signal", "matplotlib")
#: the per-method sweeps of part 3 run this many times the bench's trials (200 by default: the pool's start-up,
#: about 0.3 s, is then a few per cent of a run)
SWEEP_TRIALS_FACTOR = 5


def bytecode_env(prefix: str) -> dict:
    """This environment, with bytecode written to and read from ``prefix`` (``PYTHONPYCACHEPREFIX``) even where
    ``PYTHONDONTWRITEBYTECODE`` is set."""
    env = dict(os.environ, PYTHONPYCACHEPREFIX=str(prefix))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _import_time(module: str, repeat: int = 5, *, bytecode: bool = True) -> tuple[float, list]:
    """Best of ``repeat`` fresh processes: seconds to ``import module``, and the heavy modules it loaded.

    With ``bytecode`` (what a user's installed package has: pip writes the ``.pyc`` files when it installs),
    the processes read their bytecode from a temporary ``PYTHONPYCACHEPREFIX`` that one untimed import fills
    first, whatever this environment says (``PYTHONDONTWRITEBYTECODE`` made every timed import compile
    servoid's 90 modules from source, 0.15 of 0.34 s); nothing is written into the installed package.  Without
    it, the environment as it is.
    """
    code = ("import sys, time; t = time.perf_counter(); import %s; t = time.perf_counter() - t; "
            "print(t, *[m for m in %r if m in sys.modules])") % (module, HEAVY_MODULES)
    with tempfile.TemporaryDirectory() as prefix:
        env = bytecode_env(prefix) if bytecode else dict(os.environ)
        if bytecode:
            subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        best, heavy = np.inf, []
        for _ in range(repeat):
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                 check=True).stdout.split()
            best, heavy = min(best, float(out[0])), sorted(set(heavy) | set(out[1:]))
    return best, heavy


def _first_identify(cfg_path: str, cache: str) -> tuple[float, dict]:
    """Seconds from ``import servoid`` to the first ``identify`` of a 1 s simulated run, and the kernels compiled."""
    code = ("import time; t = time.perf_counter(); import servoid; from servoid import _jit; "
            "from servoid.io.config import parse_config; raw = servoid.load_config(%r).raw; "
            "raw['simulation']['duration'] = 1.0; raw['identifier']['uncertainty'] = 'none'; "
            "cfg = parse_config(raw); servoid.identify(servoid.simulate(cfg), cfg); "
            "c = _jit.cache_counts(); print(time.perf_counter() - t, c['compiled'], c['from_cache'])") % cfg_path
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    t, compiled, loaded = out.stdout.split()[-3:]
    return float(t), {"compiled": int(compiled), "from_cache": int(loaded)}


def bench_table(res: dict) -> Table:
    """The README's summary of one ``servoid bench`` run."""
    rows = [[k, v] for k, v in res["update_ns"].items()]
    rows += [[k, v] for k, v in res["closed_loop_ns"].items()]
    mc = res["monte_carlo_samples_per_s"]
    trials = res.get("trials")
    few = f", {trials} trials" if trials else ""
    many = f", {SWEEP_TRIALS_FACTOR * trials} trials" if trials else ""
    rows += [[f"Monte Carlo on {k} core(s){few}, samples per second", v] for k, v in mc.items() if k != "per_method"]
    rows += [[f"sweep on {res['machine']['cores']} core(s){many}, {m}, samples per second", v]
             for m, v in mc.get("per_method", {}).items()]
    rows += [[f"peak memory, {k} trials (MiB)", v] for k, v in res["peak_rss_mib"].items()]
    rows += [["start-up, cold (s)", res["startup_s"]["cold"]], ["start-up, warm (s)", res["startup_s"]["warm"]]]
    if "import" in res["startup_s"]:
        rows += [["import servoid (s, best of 5, bytecode cached)", res["startup_s"]["import"]],
                 ["first identify, cold (s)", res["startup_s"]["identify_cold"]],
                 ["first identify, warm (s)", res["startup_s"]["identify_warm"]]]
    return Table("bench", f"servoid bench on this machine ({res['machine']['cores']} cores; ns per sample unless "
                 "stated)", ["workload", "value"], rows)


#: where ``--update-readme`` puts the speed table
BENCH_MARKERS = ("<!-- bench:begin -->", "<!-- bench:end -->")


def run_bench(*, trials: int = 40, cores: int | None = None, echo=print, json_path=None, readme=None,
              progress=None) -> dict:
    """Measure and print every speed; ``progress`` is a stream for progress lines (e.g. ``sys.stderr``) or None."""
    if readme:
        check_readme(readme, *BENCH_MARKERS)
    bar = Progress(4, "bench", unit="parts", stream=progress)
    try:
        return _run_bench(trials, cores, echo, json_path, readme, bar)
    finally:
        bar.close()


def _bench_update(cfg, log, vel, acc, echo) -> dict:
    """Part 1: the on-line update alone, compiled and from Python, against numpy and other libraries (ns/sample)."""
    n = len(log)
    ok = np.isfinite(vel)
    Phi = np.ascontiguousarray(cfg.plant.phi(log.position[ok], vel[ok], log.input[ok]))
    Y = np.ascontiguousarray(acc[ok])
    m, p = Y.shape[0], Phi.shape[1]
    h = log.sample_time
    d, c = forgetting_constants(0.9999, 0.1, h)
    X0 = np.eye(p) * 1e-4
    t_info = _best(lambda: loop_information(Phi, Y, X0.copy(), np.zeros(p), np.zeros(p), d, c)) / m
    t_grad = _best(lambda: loop_gradient(Phi, Y, np.zeros(p), np.full(p, 1e-3), -1.0, 1.0)) / m
    est = build_estimator(cfg, h, "proposed")
    rv = log.reference_velocity
    t_prop = _best(lambda: loop_proposed(log.position, vel, acc, log.input, log.reference, rv, est.codes, est.params,
                                         est._settings, est._ccfg, est.theta0.copy(), est.info.X0.copy(),
                                         est.info.X0 @ est.theta0)) / n
    short = min(m, 4000)
    t_np = _best(lambda: _numpy_rls(Phi[:short], Y[:short], 1e4 * np.eye(p), 0.9999 ** (h / 0.1)), repeat=2) / short
    rows = [("exact hold step (RLS / proposed update)", t_info), ("gradient step", t_grad),
            ("proposed identifier per sample (estimation system + update)", t_prop),
            ("numpy reference RLS loop", t_np)]
    try:
        import padasip

        f = padasip.filters.FilterRLS(n=p, mu=0.9999 ** (h / 0.1), eps=1e-4)
        t_pa = _best(lambda: [f.adapt(Y[k], Phi[k]) for k in range(short)], repeat=2) / short
        rows.append(("padasip FilterRLS.adapt", t_pa))
    except ImportError:
        t_pa = None
    try:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=p, dim_z=1)
        kf.P *= 1e4
        kf.R = np.array([[1.0]])

        def run_kf():
            for k in range(short):
                kf.predict()
                kf.update(Y[k], H=Phi[k][None, :])
        t_kf = _best(run_kf, repeat=2) / short
        rows.append(("filterpy KalmanFilter predict+update", t_kf))
    except ImportError:
        t_kf = None
    xs, vs, as_, us, rs, rvs = (col.tolist() for col in (log.position, vel, acc, log.input, log.reference, rv))
    def run_calls():
        est.reset()
        for k in range(n):
            est.update(xs[k], vs[k], as_[k], us[k], rs[k], rvs[k])
    # best of 2 after an untimed run, as every other figure: the first call's compiling (or loading from the cache)
    # of update()'s kernel read as a per-sample cost (760309 ns after a fresh install, 2556 warm)
    t_call = _best(run_calls, repeat=2) / n
    rows.append(("ProposedIdentifier.update() called from Python", t_call))
    echo("1. on-line update alone (ns per sample; peers' time / this figure, measured in this run)")
    echo(UPDATE_LEGEND)
    peers = {"numpy RLS": t_np, "padasip": t_pa, "filterpy": t_kf}
    for name, v in rows:
        echo(f"   {name:<62}{v * 1e9:>12.0f}" + ("" if name in _PEER_ROWS else f"   {peer_ratios(v, peers)}"))
    return {k: v * 1e9 for k, v in rows}


#: The peers' rows of part 1 (printed without a ratio to themselves) under their short names.
_PEER_ROWS = {"numpy reference RLS loop": "numpy RLS", "padasip FilterRLS.adapt": "padasip",
              "filterpy KalmanFilter predict+update": "filterpy"}


def peer_ratios(t: float, peers: dict) -> str:
    """``"numpy RLS 41x, padasip 54x, filterpy absent"``: each peer's time per sample over ``t``."""
    return ", ".join(f"{name} absent" if v is None else f"{name} {v / t:.3g}x" for name, v in peers.items())


def _bench_closed_loop(cfg, n: int, echo, update_ns: dict) -> dict:
    """Part 2: the whole closed loop with identification, fused kernel against the Python pipeline (ns/sample).

    Each figure is also given as the ratio of part 1's peers (``update_ns``) to it.
    """
    peers = {short: update_ns.get(row) for row, short in _PEER_ROWS.items()}
    echo("\n2. full closed loop with identification (ns per sample; peers' update alone / this figure)")
    loop = {}
    for sub in (4, 1):
        raw = copy.deepcopy(cfg.raw)
        raw["simulation"]["substeps"] = sub
        raw["identifier"]["proposed"]["substeps"] = sub
        spec = SweepSpec(raw, trials=4, seed=0)
        run_sweep(spec, cores=1, progress=None)
        tt = _best(lambda: run_sweep(spec, cores=1, progress=None), repeat=2) / (4 * n)
        loop[f"fused kernel, RK4 {sub} substep(s)"] = tt
    pcfg = parse_config(copy.deepcopy(cfg.raw))
    raw = copy.deepcopy(cfg.raw)
    raw["identifier"]["uncertainty"] = "none"
    bare = parse_config(raw)
    # _best runs once untimed first: scipy (the uncertainty) is imported by the first identify, not by import
    # servoid.  identify memoises its comparison batch LS by the record's content (and this record, an encoder
    # without noise, is the same for any seed): the memo is cleared before each timed run, which then costs what
    # a user's first identify of a new record costs.  The best of three such runs (one run alone moved by
    # 10-25 % between runs on a shared machine; the fused rows above are the best of two).

    def new_record(c):
        clear_memo()
        identify(simulate(c), c)

    for name, c in (("Python pipeline, a new record (simulate, then identify with its assessment)", pcfg),
                    ("Python pipeline, a new record, uncertainty = 'none' (no twins, no comparison)", bare)):
        loop[name] = _best(lambda c=c: new_record(c), repeat=3) / n
    # the independent yardstick: the same closed loop and identifier hand-written for this one plant from the
    # paper and the documents, sharing no code with servoid's kernels (bench_reference.py)
    ref = reference_run(n, repeats=3)
    loop[REFERENCE_ROW] = ref.seconds / n
    width = max(len(name) for name in loop)
    for name, v in loop.items():
        echo(f"   {name:<{width}}{v * 1e9:>10.0f}   {peer_ratios(v * 1e9, peers)}")
    echo(f"   the reference's final estimates {np.array2string(ref.theta, precision=6)}, the configured truth "
         f"{np.array2string(np.asarray(cfg.plant.theta, float), precision=6)}")
    for short, name in (("fused kernel, 1 substep", "fused kernel, RK4 1 substep(s)"),
                        ("Python pipeline (uncertainty = 'none')",
                         "Python pipeline, a new record, uncertainty = 'none' (no twins, no comparison)")):
        echo(f"   ratio {short} / the independent reference: {loop[name] / loop[REFERENCE_ROW]:.2f}x")
    base = loop["fused kernel, RK4 4 substep(s)"]
    full = loop["Python pipeline, a new record (simulate, then identify with its assessment)"]
    echo(f"   ratio Python pipeline (with its assessment) / fused kernel: {full / base:.1f}x")
    # the public API's own cost, free of the machine's speed: both at the benchmark's one RK4 substep
    bare_ns = loop["Python pipeline, a new record, uncertainty = 'none' (no twins, no comparison)"]
    echo(f"   ratio Python pipeline (uncertainty = 'none') / fused kernel, 1 substep: "
         f"{bare_ns / loop['fused kernel, RK4 1 substep(s)']:.2f}x")
    return {k: v * 1e9 for k, v in loop.items()}


def own_peak_mib() -> float:
    """This process's own peak resident memory (MiB): Linux's ``VmHWM``, the high-water mark of the memory the
    process has mapped since its ``execve``.  Not ``ru_maxrss``: Linux keeps that across ``execve``, so a child
    started by ``subprocess`` reports at least its parent's resident memory at the fork (``servoid bench``'s
    10- and 40-trial sweeps both read the bench process's 417.2 MiB, against 166.1 MiB run alone).  Elsewhere
    ``ru_maxrss`` (kilobytes on Linux, bytes on macOS); NaN where neither is there (Windows has no ``resource``
    module: imported at the top, it stopped ``servoid bench`` before its first line)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    try:
        import resource
    except ImportError:
        return float("nan")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024


def _bench_monte_carlo(cfg, n: int, trials: int, cores: int, echo):
    """Part 3: Monte Carlo throughput on 1 and all cores (samples/s) and peak memory (MiB)."""
    echo(f"\n3. Monte Carlo, {trials} trials x {n} samples")
    mc = {}
    for k in sorted({1, cores}):
        # a warm-up sweep of k trials first: workers in a fresh cache compile (or load) the fused kernel, which is
        # not the throughput (a fresh machine's first bench measured 0.18 against 1.05 M samples/s on 2 cores)
        run_sweep(SweepSpec(copy.deepcopy(cfg.raw), trials=k, seed=0), cores=k, progress=None)
        spec = SweepSpec(copy.deepcopy(cfg.raw), trials=trials, seed=0)
        r = run_sweep(spec, cores=k, progress=None)
        mc[k] = trials * n / r.seconds
        echo(f"   {k} core(s): {mc[k] / 1e6:8.2f} M samples/s ({r.seconds:.2f} s)")
    # every on-line method through the sweep on all cores (the fused kernel where it covers the method)
    per_method = {}
    many = SWEEP_TRIALS_FACTOR * trials
    echo(f"   every on-line method, {many} trials on {cores} core(s):")
    for method in (name for name, entry in METHODS.items() if entry.online):
        run_sweep(SweepSpec(copy.deepcopy(cfg.raw), trials=cores, seed=0, method=method), cores=cores, progress=None)
        r = run_sweep(SweepSpec(copy.deepcopy(cfg.raw), trials=many, seed=0, method=method), cores=cores,
                      progress=None)
        per_method[method] = many * n / r.seconds
        path = "fused kernel" if "fused kernel" in r.backend else "Python pipeline"
        echo(f"     {method:<22}{per_method[method] / 1e6:8.2f} M samples/s ({r.seconds:.2f} s, {path})")
    mc["per_method"] = per_method
    rss = {}
    for ntr in (trials // 4 or 1, trials):
        code = ("import servoid; from servoid.experiments.bench import own_peak_mib; "
                "from servoid.experiments.montecarlo import SweepSpec, run_sweep; "
                f"run_sweep(SweepSpec(servoid.load_config({str(example_path('servo-benchmark'))!r}).raw, "
                f"trials={ntr}), cores=1, progress=None); print(own_peak_mib())")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        rss[ntr] = float(out.stdout.strip().splitlines()[-1])
        echo(f"   peak memory, {ntr:>4} trials in one process: {rss[ntr]:7.1f} MiB")
    echo(f"   1000 trials x 20 s at 1 kHz would take {1000 * 20001 / mc[cores]:.1f} s on {cores} core(s)")
    return mc, rss


def _bench_startup(echo) -> tuple[dict, dict, dict]:
    """Part 4: start-up: the imports (best of 5 fresh processes); import and one 1 s trial, import and
    the first identify, each cold (fresh compile cache) and warm.

    Returns the seconds, the heavy modules each import loaded, and the kernel signatures compiled
    and loaded from the cache by the first identify, cold and warm.
    """
    echo("\n4. start-up (fresh processes)")
    out, loads = {}, {}
    for module, key in (("servoid", "import"), ("servoid.cli", "import_cli")):
        out[key], loads[key] = _import_time(module)
        loaded = ", ".join(loads[key]) if loads[key] else "none of " + ", ".join(HEAVY_MODULES)
        echo(f"   import {module:<12} {out[key]:6.3f} s (best of 5, bytecode cached); loads {loaded}")
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        # this environment keeps no bytecode: what its own imports cost (every module compiled from source)
        out["import_from_source"] = _import_time("servoid", bytecode=False)[0]
        echo(f"   import servoid      {out['import_from_source']:6.3f} s (best of 5) as this environment imports it: "
             "PYTHONDONTWRITEBYTECODE is set, so servoid's modules compile from source in every process")
    path = str(example_path("servo-benchmark"))
    with tempfile.TemporaryDirectory() as cache:
        out["cold"] = _startup(path, cache)
        out["warm"] = _startup(path, cache)
    echo(f"   import + one 1 s trial: cold {out['cold']:.2f} s (compiling into a fresh cache), warm {out['warm']:.2f} s")
    with tempfile.TemporaryDirectory() as cache:
        out["identify_cold"], cold_counts = _first_identify(path, cache)
        out["identify_warm"], warm_counts = _first_identify(path, cache)
    echo(f"   import + first identify (1 s run): cold {out['identify_cold']:.2f} s ({cold_counts['compiled']} kernel "
         f"signatures compiled), warm {out['identify_warm']:.2f} s ({warm_counts['compiled']} compiled, "
         f"{warm_counts['from_cache']} loaded from the cache)")
    return out, loads, {"cold": cold_counts, "warm": warm_counts}


def _run_bench(trials, cores, echo, json_path, readme, bar) -> dict:
    cores = check_cores(cores)
    bar.stage("1/4 on-line update alone")
    cfg = load_config(example_path("servo-benchmark"))
    log = simulate(cfg)
    n = len(log)
    vel, acc = derivatives_for(log, cfg)
    p = cfg.plant.size
    res: dict = {"samples": n, "parameters": p, "trials": trials, "machine": {"cores": os.cpu_count()}}
    echo(f"servoid bench: servo benchmark, {p} parameters, {n} samples per run, {os.cpu_count()} cores\n")
    res["update_ns"] = _bench_update(cfg, log, vel, acc, echo)
    bar.advance()
    bar.stage("2/4 closed loop")
    res["closed_loop_ns"] = _bench_closed_loop(cfg, n, echo, res["update_ns"])
    bar.advance()
    bar.stage("3/4 Monte Carlo throughput and memory")
    res["monte_carlo_samples_per_s"], res["peak_rss_mib"] = _bench_monte_carlo(cfg, n, trials, cores, echo)
    bar.advance()
    bar.stage("4/4 start-up, cold and warm")
    res["startup_s"], res["startup_loads"], res["startup_compiled"] = _bench_startup(echo)
    bar.advance()
    echo(f"\npeak memory of this process: {own_peak_mib():.1f} MiB")
    if json_path:
        atomic_write_json(json_path, res)
    if readme:
        update_readme(readme, [bench_table(res)], *BENCH_MARKERS)
        echo(f"updated {readme}")
    return res
