"""Batch engine: N independent simulate-and-identify trials on all cores (or Dask).

Each trial ``i`` of cell ``c`` draws everything random from its own generator, child ``i``
of :class:`numpy.random.SeedSequence` ``([seed, c])``: the true parameters
(perturbed by ``perturb`` relative standard deviation), then the sensor noise inside the
loop.  So a trial's result depends only on ``(seed, i)`` and the grid cell, never on how
trials are chunked or where they run: the local and the Dask runs give identical numbers.

Every on-line method (proposed, rls, rmc, gradient, normalized-gradient, matched,
proposed-filtered, kalman with the algebraic differentiator or the exact derivatives; and
proposed-corrected, which ``proposed`` runs as on the ``auto`` source) runs in a fused compiled
kernel (:func:`servoid.simulation.kernels.trial`, :func:`~servoid.simulation.kernels.corrected_trial`,
prepared by :mod:`servoid.experiments.fused`): closed loop, derivative source and identifier in
one pass, O(1) memory per trial, the same numbers as the Python pipeline.  The rest (the other
derivative sources, ``[faults]``, ``[identifier.change]``, rls's and kalman's friction velocity
observer) runs through the Python pipeline (``simulate`` then ``identify``), with the same seeds;
:func:`fused_reason` says which path a cell takes.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from contextlib import closing
from dataclasses import dataclass, replace

import numpy as np

from ..api import simulate
from ..errors import ConfigError, ServoidError
from ..estimators.registry import online_methods
from ..identification import identify
from ..io.config import Config, parse_config
from ..parallel import check_cores, parallel_map
from ..progress import STDERR, Progress
from ..simulation.closed_loop import lost_track, simulate_closed_loop
from .fused import fused_reason, prepare_trial
from .metrics import time_to_band
from ..tables import Table
from ..validators import is_real, is_whole

__all__ = ["SweepSpec", "TrialResult", "SweepResult", "run_sweep", "run_trial", "trial_record", "summarize",
           "trial_results", "perturbed", "cell_label", "sensor_label", "STATUS_TEXT"]

#: a trial's ``status`` in words, as ``trials.csv`` gives it beside the number
STATUS_TEXT = {0: "ok", 1: "failed: the loop diverged or lost the reference",
               2: "ok, updates refused on some samples", 3: "failed: the estimates diverged or are not finite"}


@dataclass(frozen=True)
class SweepSpec:
    """A grid of cells (noise x encoder step) with ``trials`` trials each.

    ``noise_std`` and ``encoder_ppr`` (an encoder's pulses per revolution: a step of ``2 pi / ppr`` rad) or
    ``resolution`` (a step in the position's own units: metres on a linear axis) are lists (``None``: the config's
    value; give at most one of the two sensor lists);
    ``perturb`` is the relative standard deviation of the true parameters around the
    config's; ``every`` keeps one estimate per ``every`` samples for the time to the 2 % band
    (and in :attr:`TrialResult.history` with ``keep_history``); ``method`` is the method every trial runs, None
    (default) the configuration's ``[identifier] method`` (``proposed`` where it names none), as ``servoid sweep``
    runs it without ``--method``.
    """

    raw: dict
    trials: int = 100
    seed: int = 0
    noise_std: tuple = (None,)
    encoder_ppr: tuple = (None,)
    resolution: tuple = (None,)
    perturb: float = 0.0
    method: str | None = None
    every: int = 10
    keep_history: bool = False

    def __post_init__(self):
        if self.method is None:
            # the configuration's method, as the command line runs it (before 2026-12-25 a config of rls was swept,
            # and its trials.csv rows rerun by run_trial, as proposed unless method= was given)
            ident = self.raw.get("identifier") if isinstance(self.raw, dict) else None
            object.__setattr__(self, "method", ident.get("method", "proposed") if isinstance(ident, dict) else "proposed")
        for key, v, lo in (("trials", self.trials, 1), ("seed", self.seed, 0), ("every", self.every, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ServoidError(f"--{key} {v!r}: give a whole number >= {lo}")
        if not (isinstance(self.perturb, (int, float)) and math.isfinite(self.perturb) and self.perturb >= 0):
            raise ServoidError(f"--perturb {self.perturb!r}: give a relative standard deviation >= 0")
        for p in self.encoder_ppr:
            if p is not None and (not float(p).is_integer() or p < 0):
                raise ServoidError(f"--encoder-ppr {p!r}: give whole numbers of pulses per revolution >= 0")
        for q in self.resolution:
            if q is not None and not (math.isfinite(q) and q > 0):
                raise ServoidError(f"--resolution {q!r}: give sensor steps > 0 in the position's units")
        if any(p is not None for p in self.encoder_ppr) and any(q is not None for q in self.resolution):
            raise ServoidError("--encoder-ppr and --resolution: give one of them (pulses per revolution for a rotary "
                               "axis in rad, or the step in the position's units, e.g. metres for a linear axis)")
        for n in self.noise_std:
            if n is not None and not (math.isfinite(n) and n >= 0):
                raise ServoidError(f"--noise-std {n!r}: give standard deviations >= 0")

    def cells(self) -> list[dict]:
        resolution = self.resolution
        if all(p is None for p in self.encoder_ppr) and all(q is None for q in resolution):
            # the config's sensor named as the config gives it: a step in the position's units ("step 1e-06" on a
            # linear stage in metres), not "ppr cfg"; the cell's config is the same
            sensor = self.raw.get("sensor") or {}
            given = sensor.get("resolution")
            if "encoder_ppr" not in sensor and is_real(given) and math.isfinite(given) and given > 0:
                resolution = (float(given),)
        return [{"noise_std": n, "encoder_ppr": p, "resolution": q}
                for n, p, q in itertools.product(self.noise_std, self.encoder_ppr, resolution)]

    def sensor_labels(self) -> list[str]:
        """Each cell's sensor as the table and the figure name it (:func:`sensor_label`)."""
        return [sensor_label(c) for c in self.cells()]

    def cell_labels(self) -> list[str]:
        """Each cell as the table and the figure name it (:func:`cell_label`: ``"noise 0, ppr cfg"``)."""
        return [cell_label(c) for c in self.cells()]

    def cell_config(self, cell: dict) -> Config:
        raw = copy.deepcopy(self.raw)
        sensor = raw.setdefault("sensor", {})
        if cell["noise_std"] is not None:
            sensor["noise_std"] = float(cell["noise_std"])
        if cell["encoder_ppr"] is not None:
            sensor.pop("resolution", None)
            sensor["encoder_ppr"] = int(cell["encoder_ppr"])
        if cell.get("resolution") is not None:
            sensor.pop("encoder_ppr", None)
            sensor["resolution"] = float(cell["resolution"])
        return parse_config(raw)


@dataclass(frozen=True)
class TrialResult:
    cell: int
    index: int
    theta_true: np.ndarray
    theta: np.ndarray
    time_to_band: np.ndarray
    status: int
    history: np.ndarray | None = None


def _pipeline_config(spec: SweepSpec, cell_index: int) -> Config:
    """A cell's configuration for the Python pipeline's trials."""
    cfg = spec.cell_config(spec.cells()[cell_index])
    # a trial keeps the estimates and their history only: no twins, no comparison, no warnings to compute; and
    # the rule's weights, as the fused trials run them (no weights chosen on twins of each trial's record)
    return replace(cfg, identifier=replace(cfg.identifier, uncertainty="none", weights="rule"))


def _pipeline_trial(spec: SweepSpec, cfg: Config, cell_index: int, i: int, rng, truth, end):
    """One trial through ``simulate`` and ``identify``: ``(theta_hat, band, status, history)``, or None when the
    loop diverged.  An identification that raises names the trial, its cell and the seed (raised in a worker
    process, it reached the user as the bare message)."""
    try:
        log = simulate_closed_loop(cfg.plant, cfg.controller, cfg.reference, cfg.sensor, cfg.simulation,
                                   rng=rng, theta=truth)
    except ConfigError:
        return None                         # the loop diverged (a non-finite state): a failed trial
    try:
        res = identify(log, cfg, spec.method)
    except ServoidError as exc:
        raise ServoidError(f"sweep trial {i} of cell {cell_label(spec.cells()[cell_index])!r} (seed {spec.seed}, "
                           f"method {spec.method}): {exc}") from None
    band = time_to_band(res.t[:: spec.every], res.history.theta[:: spec.every], end)
    status = 3 if res.history.diverged else (2 if res.settings.get("refused_updates") else 0)
    if lost_track(log.t, log.true_position, log.reference, float(log.true_position[0]), cfg.sensor.step):
        status = 1
    history = res.history.theta[:: spec.every].copy() if spec.keep_history else None
    return res.theta.copy(), band, status, history


def _run_chunk(args) -> list[TrialResult]:
    spec, cell_index, indices, kernel = args
    fused = kernel is not None
    cfg = _pipeline_config(spec, cell_index)
    theta_nom = kernel.theta if fused else np.array(cfg.plant.theta, dtype=float)
    # a plant that changes mid-run ([simulation] change_time, change_theta) ends at change_theta: the final estimates
    # and the 2 % band are judged against it, as identify's table does (they were judged against theta, the plant
    # before the change: a halved b identified to +34 % of its new value read -33 %)
    change = cfg.simulation.change_theta
    final = None if change is None else np.asarray(change, dtype=float)
    children = np.random.SeedSequence([spec.seed, cell_index]).spawn(max(indices) + 1)
    out = []
    if fused:
        rows = (kernel.samples + spec.every - 1) // spec.every
        hist = np.empty((rows, theta_nom.size))
        t_hist = kernel.t[:: spec.every]
        theta0 = np.asarray(cfg.theta0(), dtype=float)

    def draw(i):
        return _trial_draw(children[i], theta_nom, spec.perturb)

    for i in indices:
        rng, truth = draw(i)
        end = truth if final is None else final
        if fused:
            th, status = kernel.run(truth, rng, spec.every, hist)
            if status in (0, 2) and np.array_equal(th, theta0):
                # no update in the whole record (a record shorter than the derivative source's or the filter's
                # start-up): identify refuses it, the fused trial read as a run that ended at theta0 (a 40 % "bias",
                # no trial failed); the trial again through identify, for its message
                _pipeline_trial(spec, cfg, cell_index, i, *draw(i), end)
            band = time_to_band(t_hist, hist, end)
            history = hist.copy() if spec.keep_history else None
        else:
            ran = _pipeline_trial(spec, cfg, cell_index, i, rng, truth, end)
            if ran is None:
                nan = np.full(theta_nom.size, np.nan)
                out.append(TrialResult(cell_index, i, end, nan, np.full(theta_nom.size, np.inf), 1, None))
                continue
            th, band, status, history = ran
        if status in (0, 2) and not np.all(np.isfinite(th)):
            status = 3                          # the estimates left the finite numbers
        out.append(TrialResult(cell_index, i, end, th, band, status, history))
    return out


def _trial_draw(child: np.random.SeedSequence, theta_nom: np.ndarray, perturb: float):
    """A trial's generator and true parameters: the perturbation first, the sensor noise after it from the same
    generator."""
    rng = np.random.Generator(np.random.PCG64(child))
    return rng, (perturbed(theta_nom, perturb, rng) if perturb else theta_nom)


def perturbed(theta: np.ndarray, perturb: float, rng: np.random.Generator) -> np.ndarray:
    """``theta`` times ``1 + perturb z`` per parameter, ``z`` standard normal, drawn again until the factor is
    inside (0, 2): a perturbation never flips a parameter's sign (a negative input gain is positive feedback, a
    negative damping an unstable plant) nor moves it by more than its own size.  At ``perturb = 0.2`` a
    redraw happens once in 1.7 million parameters, and the draws are those of the plain Gaussian otherwise."""
    z = rng.standard_normal(theta.size)
    while True:
        out = ~(np.abs(perturb * z) < 1.0)
        if not out.any():
            return theta * (1.0 + perturb * z)
        z[out] = rng.standard_normal(int(out.sum()))


def _chunks(spec: SweepSpec, chunk: int, kernels: list):
    for c in range(len(spec.cells())):
        for s in range(0, spec.trials, chunk):
            yield (spec, c, list(range(s, min(s + chunk, spec.trials))), kernels[c])


def _fused_cells(spec: SweepSpec) -> list:
    """Per cell its prepared fused trial (:func:`~servoid.experiments.fused.prepare_trial`), or None (Python path)."""
    out = []
    for cell in spec.cells():
        cfg = spec.cell_config(cell)
        out.append(prepare_trial(cfg, spec.method) if fused_reason(cfg, spec.method) is None else None)
    return out


@dataclass
class SweepResult:
    spec: SweepSpec
    parameters: tuple
    trials: list
    seconds: float
    backend: str
    #: of ``seconds``, those spent compiling the kernels (a first run) or loading them from numba's disk cache
    load_seconds: float = 0.0

    def __repr__(self) -> str:
        # a notebook's echo (run_sweep(...)): what ran and how it went, not the spec's configuration and every trial
        n, cells = len(self.trials), len(self.spec.cells())
        failed = sum(r.status in (1, 3) for r in self.trials)
        return (f"<SweepResult: method {self.spec.method}, {n} trial{'' if n == 1 else 's'} in {cells} "
                f"cell{'' if cells == 1 else 's'}, {failed} failed, {self.seconds:.1f} s on {self.backend}; "
                ".table() shows it>")

    def table(self) -> Table:
        return summarize(self)


def run_sweep(spec: SweepSpec, *, cores: int | None = None, dask: str | None = None, chunk: int | None = None,
              progress=STDERR) -> SweepResult:
    """Run every trial of ``spec`` on ``cores`` local processes, or on Dask (an address or ``"local"``).

    A cell runs in the fused compiled kernel when :func:`~servoid.experiments.fused.fused_reason`
    allows it (every on-line method, with the algebraic differentiator or the exact derivatives where it
    reads a source, without ``[faults]`` or change detection), else through ``simulate`` and
    ``identify``; both give the same estimates (``tests/test_fused.py``).  A trial's ``status``: 0 ok,
    1 the plant diverged, 2 the update was refused on some samples, where the information matrix would have lost
    definiteness (those samples unused, the run goes on), 3 the estimation system diverged (fused proposed-corrected also: its shadow's position
    left the finite numbers, where the Python path raises).
    """
    cfg = spec.cell_config(spec.cells()[0])
    if cfg.plant.theta is None:
        raise ConfigError("plant.theta", None, "a sweep simulates: give the true parameters")
    if cfg.reference is None:
        raise ConfigError("reference", None, "a sweep simulates: give a [reference] section")
    if spec.trials < 1:
        raise ServoidError(f"--trials {spec.trials}: give at least one trial")
    if spec.perturb and cfg.simulation.change_theta is not None:
        # the simulators perturb the plant before the change only: the plant every trial ends at is change_theta
        raise ServoidError(f"--perturb {spec.perturb:g}: the config's plant changes at [simulation] change_time to "
                           "change_theta, which is not perturbed (every trial would end at the same plant); leave "
                           "--perturb out, or remove change_time and change_theta")
    samples = cfg.simulation.samples
    if spec.every >= samples:
        # the decimated history is then the first sample alone (theta0): every trial read "outside the 2 % band at
        # the end" whatever its final estimate (a stage's 0.2 % final error: 0 % in the band)
        raise ServoidError(f"--every {spec.every}: the record has {samples} samples ([simulation] duration / "
                           f"sample_time + 1), so one estimate per {spec.every} keeps only the first; give --every "
                           f"below {samples} (default 10)")
    if not spec.perturb:
        # every trial of a cell simulates its configured plant: a loop that diverges or loses the reference there
        # fails them all (a user's axis at h = 1 s: 4 trials failed in 24 s, a table of blanks, no cause); one
        # simulation per cell refuses it as simulate does, naming the gains and the fix
        for cell in spec.cells():
            simulate(spec.cell_config(cell))
    cores = check_cores(cores)
    total = spec.trials * len(spec.cells())
    chunk = chunk or max(1, min(64, math.ceil(spec.trials / (4 * cores))))
    t0 = time.perf_counter()
    # each cell's constants once; the kernel compiled (or loaded from the disk cache) here, before the
    # local workers are forked, so that they inherit it
    kernels = _fused_cells(spec)
    for k in kernels:
        if k is not None:
            k.load()
    loaded = time.perf_counter() - t0
    jobs = list(_chunks(spec, chunk, kernels))
    results = []
    parts = parallel_map(_run_chunk, jobs, cores=cores, dask=dask, purpose="sweep --dask")
    with closing(parts), Progress(total, "sweep", unit="trials", stream=progress) as bar:
        for part in parts:
            results += part
            bar.advance(len(part))
    backend = f"dask ({dask})" if dask is not None else "1 process" if cores == 1 or len(jobs) == 1 \
        else f"{min(cores, len(jobs))} processes"
    results.sort(key=lambda r: (r.cell, r.index))
    reason = fused_reason(cfg, spec.method)
    backend += ", fused kernel" if reason is None else f", Python pipeline: {reason}"
    return SweepResult(spec, cfg.plant.parameters, results, time.perf_counter() - t0, backend, loaded)


def _check_trial(spec: SweepSpec, cell, index, what: str) -> list[dict]:
    """The sweep's cells, once ``cell`` and ``index`` are known to name one of its trials."""
    cells = spec.cells()
    for key, v, n in (("cell", cell, len(cells)), ("index", index, spec.trials)):
        if not is_whole(v) or not 0 <= v < n:
            raise ServoidError(f"{what} {key} = {v!r}: give a whole number from 0 to {n - 1} (the sweep has "
                               f"{len(cells)} cells of {spec.trials} trials)")
    return cells


def run_trial(spec: SweepSpec, cell: int, index: int) -> TrialResult:
    """Trial ``index`` of cell ``cell`` of the sweep ``spec``, run alone: the same numbers as in the whole sweep
    (its generator is child ``index`` of ``SeedSequence([spec.seed, cell])``), e.g. to rerun a row of
    ``trials.csv`` (its ``cell``, ``trial`` and ``seed`` columns) and study it."""
    cells = _check_trial(spec, cell, index, "run_trial")
    cfg = spec.cell_config(cells[cell])
    kernel = prepare_trial(cfg, spec.method) if fused_reason(cfg, spec.method) is None else None
    if kernel is not None:
        kernel.load()
    return _run_chunk((spec, int(cell), [int(index)], kernel))[0]


def trial_record(spec: SweepSpec, cell: int, index: int):
    """The record and the configuration of trial ``index`` of cell ``cell``, to study it as a log of one's own.

    Returns ``(log, raw)``: the :class:`~servoid.io.log.Log` the trial identified (the same generator as in the
    whole sweep: the perturbed parameters, then the sensor's noise) and the cell's configuration as a dict with
    ``[plant] theta`` the trial's true parameters and ``[identifier] method`` the sweep's, so that ``servoid
    identify`` judges its estimates against them.  The sweep's trials run without the assessment (``uncertainty =
    "none"``, the rule's weights); with those two keys set under ``[identifier]`` an identification of the log
    gives the trial's estimates of ``trials.csv`` to the last bit, without them it adds the std and the warnings
    (and the weights chosen on twins, so its estimates can differ).  A trial whose loop diverged has no record:
    :class:`~servoid.errors.ServoidError`.
    """
    cells = _check_trial(spec, cell, index, "trial")
    cfg = spec.cell_config(cells[int(cell)])
    child = np.random.SeedSequence([spec.seed, int(cell)]).spawn(int(index) + 1)[int(index)]
    rng, truth = _trial_draw(child, np.array(cfg.plant.theta, dtype=float), spec.perturb)
    try:
        log = simulate_closed_loop(cfg.plant, cfg.controller, cfg.reference, cfg.sensor, cfg.simulation,
                                   rng=rng, theta=truth)
    except ConfigError as exc:
        raise ServoidError(f"trial {index} of cell {cell_label(cells[int(cell)])!r} (seed {spec.seed}): its loop "
                           f"diverged, so it has no record to write ({exc})") from None
    raw = copy.deepcopy(cfg.raw)
    raw["plant"]["theta"] = [float(v) for v in truth]
    raw.setdefault("identifier", {})["method"] = spec.method
    return log, raw


def trial_results(result: SweepResult) -> Table:
    """Every trial's final estimates, one row per trial: its cell (index and label), trial index and the sweep's
    seed (which :func:`run_trial` reruns it from), its status (number and words) and its true and estimated
    parameters."""
    names = result.parameters
    cells = result.spec.cells()
    rows = [[r.cell, cell_label(cells[r.cell]), r.index, result.spec.seed, r.status, STATUS_TEXT[r.status],
             *r.theta_true, *r.theta] for r in result.trials]
    return Table("trials", "Monte Carlo trials",
                 ["cell", "cell label", "trial", "seed", "status", "status text", *[f"true {n}" for n in names],
                  *[f"est {n}" for n in names]], rows)


def summarize(result: SweepResult) -> Table:
    """Per cell and parameter: bias, std, RMS and max final error (%), median time to the 2 % band."""
    rows = []
    cells = result.spec.cells()
    zero_names: set = set()
    same = []
    # an off-line method (batch-ls) has one estimate for the whole record: its "history" is that estimate held from
    # t = 0, so a time to the 2 % band would read 0 s (instant convergence); NaN instead, with a sentence in the note
    online = result.spec.method in online_methods()
    for c, cell in enumerate(cells):
        if result.spec.perturb == 0 and result.spec.cell_config(cell).sensor.noise_std == 0:
            same.append(c)
        tr = [r for r in result.trials if r.cell == c]
        if not tr:
            continue
        # failed: the plant diverged or lost the reference, or the estimation system diverged or left the
        # finite numbers (status 1, 3): counted, and left out of the statistics; a trial with refused updates
        # (status 2) ran to its end and is counted apart in the trials table
        failed = sum(r.status in (1, 3) for r in tr)
        kept = [r for r in tr if r.status not in (1, 3)] or [None]
        # a true value of 0 (a plant without an offset) has no relative error: NaN, as identify's table shows it,
        # not inf (and no RuntimeWarning); its estimates are in trials.csv
        err = np.array([relative_error_percent(r.theta, r.theta_true) if r is not None
                        else np.full(len(result.parameters), np.nan) for r in kept])
        band = np.array([r.time_to_band if r is not None else np.full(len(result.parameters), np.inf) for r in kept])
        for i, name in enumerate(result.parameters):
            inside = np.isfinite(band[:, i])
            if all(r is not None and r.theta_true[i] == 0 for r in kept):
                zero_names.add(name)
                rows.append([cell_label(cell), name, len(tr), failed] + [float("nan")] * 6)
                continue
            rows.append([cell_label(cell), name, len(tr),
                         failed, float(np.mean(err[:, i])),
                         # the sample std (n - 1): the population one understated it by sqrt((n - 1) / n), 13 %
                         # at 4 trials; undefined (NaN) for one trial
                         float(np.std(err[:, i], ddof=1)) if err.shape[0] > 1 else float("nan"),
                         float(np.sqrt(np.mean(err[:, i] ** 2))), float(np.max(np.abs(err[:, i]))),
                         float(np.median(band[inside, i])) if inside.any() and online else float("nan"),
                         float(100.0 * inside.mean())])
    return Table("sweep", f"Monte Carlo, method {result.spec.method}: final errors over trials (%)",
                 ["cell", "parameter", "trials", "failed", "bias %", "std %", "RMS %", "max |error| %",
                  "median t2% (s)", "in 2 % band at end (%)"], rows,
                 note=f"{len(result.trials)} trials in {result.seconds:.1f} s on {result.backend}"
                      # a first run's compilation: "40 trials in 80.5 s" of which the trials took 1.2 s
                      + (f" ({result.load_seconds:.1f} s of it compiling or loading the kernels, once per process)"
                         if result.load_seconds >= 1.0 else "") + "; seed "
                      f"{result.spec.seed}, parameter perturbation {result.spec.perturb:g} (relative std, each "
                      "factor drawn inside (0, 2)). " + _COLUMNS_NOTE + " The statistics are over "
                      "the trials that did not fail (failed: "
                      "the loop diverged or lost the reference, or the estimates diverged or are not finite)."
                      + ("" if online else f" {result.spec.method} is off-line (one estimate of the whole record): "
                         "no time to the 2 % band.")
                      + _note_zero(zero_names) + _note_same(result, same))


#: the summary's columns and cells defined, in its note (the table printed "bias %" and "noise 1e-06, step 1e-06"
#: and said what neither was)
_COLUMNS_NOTE = ("A trial's error is 100 (estimate - true) / true per parameter at the end of the run: bias is its mean "
                 "over the trials, std its sample standard deviation (n - 1), RMS its root mean square, max |error| "
                 "its largest size; median t2% is the median, over the trials that end inside the band, of the time "
                 "after which the estimate stays within 2 % of the true value (read every --every samples), and in "
                 "2 % band at end the share of trials that end inside it. A cell's noise is the sensor noise's "
                 "standard deviation and its step the sensor's step (--resolution), both in the position's units "
                 "(m on a linear axis); ppr is an encoder's pulses per revolution, a step of 2 pi / ppr rad (cfg: the "
                 "config's value).")


def cell_label(cell: dict) -> str:
    """A grid cell as the table names it: ``"noise 0.0001, ppr 4096"`` (``cfg`` for the config's value; the
    encoder's pulses a whole number, not ``4096.0`` as the comma-separated option was parsed)."""
    # (as %g: a noise of 0 read "noise 0.0" beside "noise 1e-06")
    noise = f"{cell['noise_std']:g}" if cell["noise_std"] is not None else "cfg"
    return f"noise {noise}, {sensor_label(cell)}"


def sensor_label(cell: dict) -> str:
    """A cell's sensor: ``"ppr 4096"``, ``"step 1e-06"`` (``--resolution``) or ``"ppr cfg"`` (the config's)."""
    if cell.get("resolution") is not None:
        return f"step {cell['resolution']:g}"
    return f"ppr {int(cell['encoder_ppr']) if cell['encoder_ppr'] is not None else 'cfg'}"


def relative_error_percent(theta, truth) -> np.ndarray:
    """``100 (theta - truth) / truth`` per parameter, NaN where the truth is 0 (no relative error)."""
    theta, truth = np.asarray(theta, dtype=float), np.asarray(truth, dtype=float)
    return 100.0 * (theta - truth) / np.where(truth == 0, np.nan, truth)


def _note_zero(names) -> str:
    """The note's sentence for parameters whose true value is 0."""
    if not names:
        return ""
    return (f" True value 0 ({', '.join(sorted(names))}): no relative error or 2 % band, NaN in the table; their "
            "estimates are in trials.csv.")


def _note_same(result, cells) -> str:
    """The note's warning for cells whose trials are all the same run (no noise, no perturbation)."""
    if not cells or result.spec.trials < 2:
        return ""
    grid = result.spec.cells()
    labels = "; ".join(cell_label(grid[c]) for c in cells)
    one = len(cells) == 1
    return (f" Warning: {'cell' if one else 'cells'} {labels}: no sensor noise and no parameter perturbation, so "
            f"the {result.spec.trials} trials of {'it' if one else 'each'} are the same run and the seed changes "
            "nothing (std 0): give --noise-std or --perturb for a Monte Carlo.")
