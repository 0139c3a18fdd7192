"""The paper's studies: Table 1 (persistency of excitation), Section 6 (Tables 2-3,
Figs 2-4) and the answers to its four claims, computed from our runs.

Every configuration comes from ``examples/``: the literal paper set-ups
(``paper-table1``, ``paper-section6``) and the project's documented working ones
(``benchmark-table1``, ``servo-benchmark``).  ``quick`` shortens every run.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ..api import example_path, load_config
from ..estimators.registry import display_label
from ..tables import fmt
from .runner import Job, JobResult, run_jobs

__all__ = ["PaperStudy", "run_paper_study", "SECTION6_METHODS", "EXTRA_METHODS", "CLAIMS"]

#: Section 6 compares these four, in the paper's order.
SECTION6_METHODS = ("batch-ls", "rls", "rmc", "proposed")
#: Also run on the same data: the cheap on-line alternatives.
EXTRA_METHODS = ("gradient", "normalized-gradient")

CLAIMS = (
    ("faster", "converges faster than the on-line methods (RLS, RMC)"),
    ("offline", "accuracy similar to the off-line LS"),
    ("quantization", "robust to the quantization of a 2000-pulse encoder"),
    ("sines", "two to three sinusoids in the reference suffice"),
)


def _raw(name: str, duration: float | None, **updates) -> dict:
    raw = copy.deepcopy(load_config(example_path(name)).raw)
    if duration is not None:
        raw.setdefault("simulation", {})["duration"] = duration
    for sec, vals in updates.items():
        raw.setdefault(sec, {}).update(vals)
    return raw


@dataclass
class PaperStudy:
    """All results of :func:`run_paper_study`."""

    quick: bool
    duration: float
    table1: dict = field(default_factory=dict)        # variant -> [JobResult per reference]
    section6: dict = field(default_factory=dict)      # variant -> JobResult
    ideal: dict = field(default_factory=dict)         # variant -> JobResult (no quantization)
    claims: dict = field(default_factory=dict)        # variant -> {claim: (verdict, evidence)}


VARIANTS_T1 = {"paper": "paper-table1", "benchmark": "benchmark-table1"}
VARIANTS_S6 = {"paper": "paper-section6", "benchmark": "servo-benchmark"}


#: Number of simulate-and-identify runs of :func:`run_paper_study` (for progress reports).
PAPER_RUNS = 5 * len(VARIANTS_T1) + 2 * len(VARIANTS_S6)


def run_paper_study(*, quick: bool = False, cores: int | None = None, progress=None) -> PaperStudy:
    duration = 8.0 if quick else 20.0
    jobs = []
    for variant, ex in VARIANTS_T1.items():
        for i in range(5):
            jobs.append(Job(f"table1/{variant}/xd{i}", _raw(ex, duration, reference={"kind": "preset", "name": f"xd{i}"}),
                            ("proposed",)))
    for variant, ex in VARIANTS_S6.items():
        jobs.append(Job(f"section6/{variant}", _raw(ex, duration), SECTION6_METHODS + EXTRA_METHODS, diagnostics=True))
        jobs.append(Job(f"ideal/{variant}", _raw(ex, duration, sensor={"encoder_ppr": 0}), ("proposed",)))
    results = {r.name: r for r in run_jobs(jobs, cores=cores, progress=progress)}
    study = PaperStudy(quick, duration)
    for variant in VARIANTS_T1:
        study.table1[variant] = [results[f"table1/{variant}/xd{i}"] for i in range(5)]
    for variant in VARIANTS_S6:
        study.section6[variant] = results[f"section6/{variant}"]
        study.ideal[variant] = results[f"ideal/{variant}"]
        study.claims[variant] = judge_claims(study.section6[variant], study.ideal[variant], study.table1[variant])
    return study


#: Thresholds of :func:`judge_claims` (percent and percentage points of the largest final error).
CONVERGED_PERCENT = 3.0
OFFLINE_POINTS = 1.0
QUANTIZATION_POINTS = 1.0
SINES_POINTS = 1.0


def _maxabs(v) -> float:
    return float(np.max(np.abs(v)))


def judge_claims(s6: JobResult, ideal: JobResult, t1: list[JobResult]) -> dict:
    """Yes / partly / no for each claim, with the numbers behind it (definitions in the text)."""
    m = s6.methods
    prop = m["proposed"]
    out = {}
    # faster: lower RMS error (60) and earlier entry into the 2 % band than RLS and RMC, per parameter
    online = [m[k] for k in ("rls", "rmc") if k in m]
    p = len(s6.parameters)
    rms_wins = [bool(all(prop.rms[i] < o.rms[i] for o in online)) for i in range(p)]

    def band(r, i):
        return np.inf if np.isnan(r.time_to_band[i]) else r.time_to_band[i]

    band_wins = [bool(np.isfinite(band(prop, i)) and all(band(prop, i) < band(o, i) for o in online)) for i in range(p)]
    score = sum(rms_wins) + sum(band_wins)
    verdict = "yes" if score == 2 * p else ("partly" if score else "no")
    def at(r, i):
        # outside the band at the end: "never", as Table 3's '-' (the report read "2 % band at inf s")
        return f"{band(r, i):.3g} s" if np.isfinite(band(r, i)) else "never"

    # "RLS (interpretation)", "RMC (reconstruction)": the evidence read bare "rls", "rmc", as if the paper's
    shown = {o.method: display_label(o.method) for o in online}
    ev = "; ".join(f"{name}: RMS {prop.rms[i]:.3g} vs " + ", ".join(f"{shown[o.method]} {o.rms[i]:.3g}" for o in online)
                   + f", in the 2 % band from {at(prop, i)} vs "
                   + ", ".join(f"{shown[o.method]} {at(o, i)}" for o in online)
                   for i, name in enumerate(s6.parameters))
    out["faster"] = (verdict, f"lowest RMS error (60) for {sum(rms_wins)}/{p} parameters and first into the 2 % band "
                              f"for {sum(band_wins)}/{p} ({ev}); 'yes' means both for every parameter")
    # offline: largest final error within 1 percentage point of the batch LS's
    ls, pe = _maxabs(m["batch-ls"].error_percent), _maxabs(prop.error_percent)
    out["offline"] = ("yes" if pe <= ls + OFFLINE_POINTS else "no",
                      f"largest final error {fmt(pe)} % (proposed) vs {fmt(ls)} % (off-line LS); 'yes' means within "
                      f"{OFFLINE_POINTS:g} point")
    # quantization: what the encoder costs, i.e. the encoder run against the same run with an ideal sensor
    pq, pi = pe, _maxabs(ideal.methods["proposed"].error_percent)
    cost = pq - pi
    if cost <= QUANTIZATION_POINTS:
        verdict = "yes" if pi < CONVERGED_PERCENT else "partly"
    else:
        verdict = "no"
    out["quantization"] = (verdict,
                           f"largest final error {fmt(pq)} % with the 2000-pulse encoder vs {fmt(pi)} % with an ideal "
                           f"sensor: quantization costs {cost:+.2f} points; 'yes' means at most "
                           f"{QUANTIZATION_POINTS:g} point with an ideal-sensor run within {CONVERGED_PERCENT:g} %, "
                           "'partly' means the encoder costs nothing but the ideal-sensor run is itself off")
    # sines: x_d2 (two sines) or x_d3 (three) brings every parameter within 3 %, and x_d4 (four) does not
    # improve on the better of them by more than 1 point
    errs = [_maxabs(r.methods["proposed"].error_percent) for r in t1]
    best = min(errs[2], errs[3])
    enough = best < CONVERGED_PERCENT
    four_no_better = errs[4] >= best - SINES_POINTS
    verdict = "yes" if enough and four_no_better else ("partly" if enough else "no")
    out["sines"] = (verdict,
                    "largest final error per reference: " + ", ".join(f"x_d{i} {fmt(e)} %" for i, e in enumerate(errs))
                    + f"; 'yes' means x_d2 or x_d3 is within {CONVERGED_PERCENT:g} % and x_d4 (four sines) is not "
                      f"better than both by more than {SINES_POINTS:g} point; 'partly' means x_d4 is")
    return out
