"""A load that changes: the inertia of zoo plants multiplied mid-run, every method with and without the detector.

Each plant of :func:`servoid.experiments.zoo.draw_plants` (and the servo benchmark, plant ``benchmark``) is
simulated twice from the same noise seed: constant, and with its inertia multiplied by ``factor`` at mid-run
(``theta -> theta / factor``, ``[simulation] change_time/change_theta``).  Each method identifies both
records with ``[identifier.change] enabled`` false and true (:mod:`servoid.estimators.change`), and once more
as an *oracle*: the estimates set to the true new values at the change instant, the method run on (the best
any change handling can do with that method: what it loses then is the method's own accuracy on the changed
plant).

Per (plant, method, detector):

* ``constant_percent``: worst final error on the constant plant, and ``false_alarms``: changes declared on it;
* ``settle``: seconds from the change until every estimate stays within ``band`` (2 %) of the new values
  (``inf`` if it never does before the record ends); ``entry``: seconds until every estimate is first inside
  it; ``after_percent``: the worst error from ``target`` (2 s) after the change to the end;
  ``delay``: seconds from the change to the first detection at or after it (NaN: not detected);
  ``constant_after_percent``: the constant record's worst error from ``target`` after mid-run to the end;
* the summary counts the plants whose estimates re-converge within ``target`` (and takes the medians of
  ``settle`` and ``after_percent``, and counts the constant-plant successes lost), among the plants the
  method identifies within ``band`` on the constant record without the detector (the others cannot
  re-converge to a band they never reach), and again among those whose constant record stays within ``band``
  over the span judged (``constant_after_percent``: the attainable ones); the median ``delay``, the plants with a
  false alarm and the raises are over all plants (a false alarm is one wherever it happens).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import math
import time
from contextlib import closing
from dataclasses import dataclass

import numpy as np

from ..api import example_path, identify, load_config, simulate
from ..assembly import build_estimator, inputs_for
from ..atomic import atomic_paths, atomic_write_json, atomic_write_text
from ..errors import ServoidError
from ..estimators.change import ChangeConfig
from ..estimators.rescale import ScaleProbe
from ..estimators.registry import change_methods
from ..io.config import parse_config
from ..parallel import parallel_map
from ..tables import Table
from .zoo import draw_plants

__all__ = ["LoadChangeRow", "LoadChangeResult", "run_load_change", "write_load_change", "LOAD_CHANGE_FILES",
           "settle_time", "entry_time", "worst_after", "MODES"]

#: Methods measured by default: the default method and the fastest re-converging baseline.
DEFAULT_METHODS = ("proposed", "rls")
#: Files written by :func:`write_load_change`.
LOAD_CHANGE_FILES = ("load-change.md", "load-change.csv", "load-change.json")


def settle_time(t: np.ndarray, theta: np.ndarray, truth: np.ndarray, t_change: float, band: float) -> float:
    """Seconds from ``t_change`` until ``max |theta / truth - 1| <= band`` for good (``inf`` if never)."""
    err = np.max(np.abs(theta / truth - 1.0), axis=1)
    after = t >= t_change
    bad = np.nonzero(after & ~(err <= band))[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] == len(t) - 1:
        return math.inf
    return float(t[bad[-1] + 1] - t_change)


def entry_time(t: np.ndarray, theta: np.ndarray, truth: np.ndarray, t_change: float, band: float) -> float:
    """Seconds from ``t_change`` until every estimate is first inside ``band`` (``inf`` if never)."""
    err = np.max(np.abs(theta / truth - 1.0), axis=1)
    inside = np.nonzero((t >= t_change) & (err <= band))[0]
    return float(t[inside[0]] - t_change) if len(inside) else math.inf


def worst_after(t: np.ndarray, theta: np.ndarray, truth: np.ndarray, t_from: float) -> float:
    """The worst relative error (%) of any estimate from ``t_from`` to the end (NaN if nothing is left)."""
    m = t >= t_from
    if not m.any():
        return math.nan
    return 100.0 * float(np.max(np.abs(theta[m] / truth[m] - 1.0)))


#: The detector settings of a row: off, on, and the oracle (the estimates set to the true new values at the change).
MODES = ("off", "on", "oracle")


@dataclass(frozen=True)
class LoadChangeRow:
    """One (plant, method, detector) of the study; times in seconds after the change, errors in %.

    ``detector = "oracle"``: at the change instant the estimates are set to the true new values (the
    information kept, a model-based method's estimation system restarted at the plant's state and, for a
    re-seeded method, the estimates held while it converges) and the method runs on.  What it then loses is
    the method's own accuracy on the changed plant, not the change handling's.
    """

    plant: str
    method: str
    detector: str
    constant_percent: float
    false_alarms: int
    settle: float
    entry: float
    after_percent: float
    delay: float
    final_percent: float
    raised: str = ""
    #: the worst error (%) of the constant record's estimates from ``target`` seconds after mid-run to the end: what
    #: the method itself holds on the unchanged plant over the span the re-convergence is judged on
    constant_after_percent: float = math.nan


def _cases(plants: int, seed: int):
    out = [("benchmark", load_config(example_path("servo-benchmark")).raw)]
    out += [(p.name, p.raw) for p in draw_plants(plants, seed)] if plants else []
    return out


def _oracle_theta(log, config, method: str, t_change: float, new_theta) -> np.ndarray:
    """The estimates of ``method`` over ``log``, set to ``new_theta`` when the sample it compares is the change.

    As after a detected change: the information is kept (``F = X theta``), a model-based method restarts its
    estimation system at the plant's state, and a re-seeded method (``rescale_on_change``) holds the estimates
    while that system converges (:meth:`~servoid.estimators.rescale.ScaleProbe.converge_time`).
    """
    est = build_estimator(config, log.sample_time, method)
    vel, acc, rv = inputs_for(log, config, est)
    # a method that compares the sample D behind (a delayed derivative source, a centred one) meets the change later
    lag = int(getattr(est, "D", 0) or getattr(est, "delay_samples", 0) or 0)
    k_change = int(np.searchsorted(log.t, t_change)) + lag
    held = 0
    if est.rescale_on_change:
        probe = ScaleProbe(config.plant.phi, log.sample_time, config.theta0(), kp=config.controller.kp,
                           kd=config.controller.kd)
        held = int(math.ceil(probe.converge_time(np.asarray(new_theta, dtype=float)) / log.sample_time))
    out = np.empty((len(log), est.p))
    est.reset()
    X_held = None
    for k in range(len(log)):
        if k == k_change:
            est.theta[:] = new_theta
            if est.info is not None:
                est.info.F[:] = est.info.X @ est.theta
                est.info.invalidate()
                X_held = est.info.X.copy()
            est._after_rollback(float(log.position[k]), float(vel[k]))
        out[k] = est.update(log.position[k], vel[k], acc[k], log.input[k], log.reference[k], rv[k])
        if X_held is not None and k_change <= k < k_change + held:
            est.theta[:] = new_theta
            est.info.X[:] = X_held
            est.info.F[:] = X_held @ est.theta
            est.info.invalidate()
            out[k] = est.theta
    return out


def _plant_rows(args) -> list[LoadChangeRow]:
    name, raw, methods, factor, band, target = args
    base = parse_config(copy.deepcopy(raw))
    theta = np.array(base.plant.theta)
    dur = base.simulation.duration
    tc = round(dur / 2.0, 3)
    changed = dataclasses.replace(base, simulation=dataclasses.replace(
        base.simulation, change_time=tc, change_theta=tuple(theta / factor)))
    logs = {"constant": simulate(base), "changed": simulate(changed)}
    t = logs["changed"].t
    truth = np.where(t[:, None] < tc, theta, theta / factor)
    rows = []
    for method in methods:
        const_off = None
        for mode in MODES:
            ident = dataclasses.replace(base.identifier, method=method, uncertainty="none",
                                        change=ChangeConfig(enabled=mode == "on"))
            try:
                # the oracle's constant record is the detector-off one
                const = const_off if mode == "oracle" and const_off is not None else identify(
                    logs["constant"], dataclasses.replace(base, identifier=ident))
                if mode == "off":
                    const_off = const
                if mode == "oracle":
                    est = _oracle_theta(logs["changed"], dataclasses.replace(changed, identifier=ident), method, tc,
                                        theta / factor)
                    times = []
                else:
                    res = identify(logs["changed"], dataclasses.replace(changed, identifier=ident))
                    est = res.history.theta
                    times = res.settings.get("change", {}).get("times", [])
            except Exception as exc:  # noqa: BLE001 - a raise on a plant is a result to report
                rows.append(LoadChangeRow(name, method, mode, math.nan, 0, math.inf, math.inf, math.nan, math.nan,
                                          math.nan, f"{type(exc).__name__}: {exc}"))
                continue
            c_err = 100 * float(np.max(np.abs(const.theta / theta - 1)))
            c_t = logs["constant"].t
            c_after = worst_after(c_t, const.history.theta, np.broadcast_to(theta, const.history.theta.shape),
                                  tc + target)
            after = [x for x in times if x >= tc]
            rows.append(LoadChangeRow(
                name, method, mode, c_err,
                int(const.settings.get("change", {}).get("count", 0)),
                settle_time(t, est, truth, tc, band), entry_time(t, est, truth, tc, band),
                worst_after(t, est, truth, tc + target), after[0] - tc if after else math.nan,
                100 * float(np.max(np.abs(est[-1] / (theta / factor) - 1))), constant_after_percent=c_after))
    return rows


@dataclass
class LoadChangeResult:
    seed: int
    factor: float
    band: float
    target: float
    rows: list
    seconds: float

    def summary(self) -> Table:
        rows = []
        methods = list(dict.fromkeys(r.method for r in self.rows))
        for m in methods:
            base = {r.plant: r for r in self.rows if r.method == m and r.detector == "off"}
            ok = {p for p, r in base.items() if r.constant_percent <= 100 * self.band}
            for mode in MODES:
                rs = [r for r in self.rows if r.method == m and r.detector == mode]
                if not rs:
                    continue
                good = [r for r in rs if r.plant in ok]
                stay = [r for r in good if r.settle <= self.target]
                # the plants whose constant record (detector off) itself stays within the band over the same span
                holds = {p for p in ok if base[p].constant_after_percent <= 100 * self.band}
                stay_held = [r for r in stay if r.plant in holds]
                enter = [r for r in good if r.entry <= self.target]
                st = [r.settle for r in good]
                aft = [r.after_percent for r in good if math.isfinite(r.after_percent)]
                delays = [r.delay for r in rs if math.isfinite(r.delay)]
                lost = sum(1 for r in rs if r.plant in ok and r.constant_percent > 100 * self.band)
                rows.append([m, mode, f"{len(stay)}/{len(good)}", f"{len(stay_held)}/{len(holds)}",
                             f"{len(enter)}/{len(good)}",
                             float(np.median(st)) if st else math.nan,
                             float(np.median(aft)) if aft else math.nan,
                             float(np.median(delays)) if delays else math.nan,
                             sum(1 for r in rs if r.false_alarms), lost, sum(1 for r in rs if r.raised)])
        b = f"{100 * self.band:g} %"
        n_all = len({r.plant for r in self.rows})
        return Table("load-change", f"Inertia x{self.factor:g} at mid-run: re-convergence within {b} "
                     f"(seed {self.seed})",
                     ["method", "detector", f"within {b} for good by {self.target:g} s",
                      f"of those where the constant record holds {b}",
                      f"inside {b} by {self.target:g} s", "median settle (s)",
                      f"median worst error after {self.target:g} s (%)", "median detection delay (s)",
                      "constant plants with a false alarm", "constant-plant successes lost", "raised"], rows,
                     note=f"Columns 3 and 5-7 (within/inside {b}, median settle, median worst error) and the "
                          f"successes lost are counted over the plants the method identifies within {b} on the "
                          "constant record without the detector (the denominator of columns 3 and 5); column 4 "
                          f"over those of them whose constant record itself stays within {b} from "
                          f"{self.target:g} s after mid-run to the end (what the method holds on the unchanged "
                          "plant over the span judged here: the attainable ones); the median "
                          "detection delay (over the changed records where a change was declared at or after the "
                          f"change), the constant plants with a false alarm and raised are over all {n_all} plants. "
                          "settle = seconds until every estimate stays within the band "
                          "(inf: still outside at the end). detector = oracle: the estimates set to the true new "
                          "values at the change (held like a re-seed while the estimation system converges), "
                          "the method run on: what the method itself keeps of perfect values.")

    def to_records(self) -> list[dict]:
        return [dataclasses.asdict(r) for r in self.rows]


def run_load_change(*, plants: int = 14, seed: int = 7, methods=None, factor: float = 2.0, band: float = 0.02,
                    target: float = 2.0, cores: int | None = None, progress=None) -> LoadChangeResult:
    """The servo benchmark and ``plants`` zoo plants of ``seed``, inertia times ``factor`` at mid-run."""
    methods = tuple(dict.fromkeys(methods or DEFAULT_METHODS))        # a method named twice runs once
    bad = [m for m in methods if m not in change_methods()]
    if bad:
        raise ServoidError(f"load-change method {bad[0]!r}: the study runs every method with the change detector "
                           f"([identifier.change]); use methods it runs on: {', '.join(change_methods())}")
    if not (math.isfinite(factor) and factor > 0 and factor != 1):
        raise ServoidError(f"--factor {factor}: give the inertia's multiplier, a positive number other than 1")
    jobs = [(name, raw, methods, factor, band, target) for name, raw in _cases(plants, seed)]
    t0 = time.perf_counter()
    rows = []
    with closing(parallel_map(_plant_rows, jobs, cores=cores)) as results:
        for part in results:
            rows.extend(part)
            if progress:
                progress()
    return LoadChangeResult(seed, factor, band, target, rows, time.perf_counter() - t0)


def write_load_change(result: LoadChangeResult, out) -> list:
    """The summary (Markdown), every row (CSV, JSON) into ``out``: every file or none
    (:class:`~servoid.atomic.atomic_paths`)."""
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = result.summary()
    recs = result.to_records()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f.name for f in dataclasses.fields(LoadChangeRow)])
    for r in recs:
        w.writerow(list(r.values()))
    with atomic_paths([out / f for f in LOAD_CHANGE_FILES]) as tmps:
        tmp = dict(zip(LOAD_CHANGE_FILES, tmps))
        atomic_write_text(tmp["load-change.md"], table.to_markdown() + "\n")
        atomic_write_text(tmp["load-change.csv"], buf.getvalue())
        atomic_write_json(tmp["load-change.json"], {"seed": result.seed, "factor": result.factor,
                                                    "band": result.band, "target": result.target,
                                                    "seconds": result.seconds, "rows": recs},
                          indent=1, newline=False, default=float)
    return [out / f for f in LOAD_CHANGE_FILES]
