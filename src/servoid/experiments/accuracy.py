"""The accuracy study: encoder resolution x method x differentiator, Monte Carlo over noise seeds.

Servo benchmark (``examples/servo-benchmark.toml``), estimates starting 50 % off, 20 s
(8 s with ``quick``).  Each trial adds Gaussian position noise (``noise_std``) from its own
seed on top of the encoder, so the seeds differ; every (method, differentiator) pair sees
the same trial logs.  Reported per cell and parameter: the mean final error, the mean RMS
error over the run (60) relative to the true value, the median time to stay within 2 % over
the seeds that reached it, and how many seeds did.
"""

from __future__ import annotations

import copy
from contextlib import closing

import numpy as np

from ..api import example_path, identify, load_config, simulate
from ..estimators.registry import METHODS as REGISTRY, display_label
from ..io.config import parse_config
from ..parallel import parallel_map
from .metrics import rms_error, time_to_band
from ..tables import Table

__all__ = ["ENCODERS", "DIFFERENTIATORS", "METHODS", "run_accuracy_study", "accuracy_tables"]

#: Encoder resolutions (pulses per revolution; 0 = ideal).
ENCODERS = (0, 10000, 2000, 500)
#: Derivative sources compared (label, [identifier.differentiator] table).
DIFFERENTIATORS = (
    ("resetting algebraic, 0.7 s (paper)", {"kind": "algebraic", "window": 0.7}),
    ("Jacobi 0.4 s, a=b=1.5, N=3, no delay", {"kind": "jacobi", "window": 0.4, "alpha": 1.5, "beta": 1.5, "N": 3,
                                              "delay": "zero"}),
    ("Jacobi 0.04 s, a=b=2, N=0, 20 ms delay", {"kind": "jacobi", "window": 0.04, "alpha": 2.0, "beta": 2.0, "N": 0,
                                                "delay": "minimal"}),
)
#: Methods compared (label, method, extra gains; ``None`` differentiator = the method needs none).
METHODS = (
    ("Proposed", "proposed", {}, True),
    ("Proposed, derivative-free (variant)", "proposed-filtered", {}, False),
    ("RLS, state-variable filter", "rls", {"filter": "svf"}, False),
    ("RLS on the differentiator", "rls", {"filter": "none"}, True),
)


def _trial(args):
    ppr, seed, duration, noise, methods = args
    base = copy.deepcopy(load_config(example_path("servo-benchmark")).raw)
    base["simulation"]["duration"] = duration
    base["sensor"] = {"encoder_ppr": int(ppr), "noise_std": noise, "seed": int(seed)}
    cfg = parse_config(copy.deepcopy(base))
    log = simulate(cfg, rng=np.random.default_rng([seed, ppr]))
    truth = np.array(cfg.plant.theta)
    out = []
    for label, method, gains, needs_diff in methods:
        for dlabel, dcfg in (DIFFERENTIATORS if needs_diff else (("-", None),)):
            raw = copy.deepcopy(base)
            if dcfg is not None:
                raw["identifier"]["differentiator"] = dict(dcfg)
            raw["identifier"].setdefault(method, {}).update(gains)
            # the study reads the estimates and their history only
            raw["identifier"]["uncertainty"] = "none"
            c = parse_config(raw)
            res = identify(log, c, method)
            final = 100.0 * (res.theta - truth) / truth
            rms = 100.0 * rms_error(res.history.theta, truth) / np.abs(truth)
            band = time_to_band(res.t, res.history.theta, truth)
            out.append((ppr, display_label(method, label), dlabel, final, rms, band))
    return out


def accuracy_trials(quick: bool = False, seeds: int | None = None) -> int:
    """Number of trials (encoder x seed) of :func:`run_accuracy_study`, for progress reports."""
    return len(ENCODERS) * (seeds or (2 if quick else 5))


def run_accuracy_study(*, quick: bool = False, cores: int | None = None, seeds: int | None = None,
                       methods=None, progress=None) -> list:
    methods = [m for m in (methods or METHODS) if m[1] in REGISTRY and REGISTRY[m[1]].online]
    seeds = seeds or (2 if quick else 5)
    duration = 8.0 if quick else 20.0
    jobs = [(ppr, s, duration, 1e-5, methods) for ppr in ENCODERS for s in range(seeds)]
    parts = []
    with closing(parallel_map(_trial, jobs, cores=cores)) as results:
        for part in results:
            parts.append(part)
            if progress is not None:
                progress.advance()
    return [row for part in parts for row in part]


def accuracy_tables(rows, parameters=("a", "b", "c", "beta")) -> list[Table]:
    cells = {}
    for ppr, label, dlabel, final, rms, band in rows:
        cells.setdefault((ppr, label, dlabel), []).append((final, rms, band))
    out = []
    body = []
    for (ppr, label, dlabel), trials in cells.items():
        final = np.array([t[0] for t in trials])
        rms = np.array([t[1] for t in trials])
        band = np.array([t[2] for t in trials])
        worst = float(np.max(np.abs(final)))
        reached = np.isfinite(band)
        med_band = [float(np.median(band[:, i][reached[:, i]])) if reached[:, i].any()
                    else float("nan") for i in range(len(parameters))]
        body.append([ppr or "ideal", label, dlabel, len(trials), *np.mean(np.abs(final), axis=0), worst,
                     *np.mean(rms, axis=0), *med_band,
                     "/".join(str(int(k)) for k in reached.sum(axis=0)) + f" of {len(trials)}"])
    out.append(Table("accuracy", "Accuracy study: servo benchmark, 50 % off, |final error| (%) mean over seeds, "
                     "RMS error over the run (% of the true value), median time to the 2 % band (s) over the seeds that "
                     "reached it, and how many did",
                     ["encoder ppr", "method", "differentiator", "seeds", *[f"|err| {p}" for p in parameters],
                      "worst |err|", *[f"RMS {p}" for p in parameters], *[f"t2% {p}" for p in parameters],
                      f"seeds in 2 % band ({'/'.join(parameters)})"], body,
                     note="Position noise 1e-5 rad (its own seed per trial) on top of the encoder; gains of "
                          "examples/servo-benchmark.toml for every cell. t2%: median over the seeds that reached the "
                          "2 % band (counted in the last column); '-' = no seed within 2 % at the end."))
    return out
