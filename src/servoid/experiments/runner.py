"""Run simulate-and-identify jobs, in parallel on all cores.

A job is a plain, picklable description (a config table, the methods, options); its
result keeps what the reports need (final estimates, metrics, decimated trajectories
and diagnostics), so the parent never holds whole logs.
"""

from __future__ import annotations

import copy
from contextlib import closing
from dataclasses import dataclass, field

import numpy as np

from ..api import simulate
from ..diagnostics import excitation, lyapunov_margin, omega1
from ..identification import identify
from ..io.config import parse_config
from ..parallel import parallel_map
from .metrics import final_error_percent, rms_error, time_to_band

__all__ = ["Job", "MethodResult", "JobResult", "run_jobs", "run_job"]


@dataclass(frozen=True)
class Job:
    """Simulate ``raw`` (a config table) once, then identify it with each of ``methods``."""

    name: str
    raw: dict
    methods: tuple
    diagnostics: bool = False
    every: int = 10


@dataclass
class MethodResult:
    method: str
    label: str
    theta: np.ndarray
    error_percent: np.ndarray
    rms: np.ndarray
    time_to_band: np.ndarray
    t: np.ndarray
    trajectory: np.ndarray
    warnings: list
    pe_passed: bool | None = None
    pe_worst: float = float("nan")
    pe_message: str = ""
    series: dict = field(default_factory=dict)


@dataclass
class JobResult:
    name: str
    parameters: tuple
    truth: np.ndarray
    methods: dict


def run_job(job: Job) -> JobResult:
    cfg = parse_config(copy.deepcopy(job.raw), source=job.name)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    out = {}
    for method in job.methods:
        diag = job.diagnostics and method == "proposed"
        res = identify(log, cfg, method, diagnostics=diag)
        h = res.history
        mr = MethodResult(method, res.label, res.theta, final_error_percent(res.theta, truth),
                          rms_error(h.theta, truth), time_to_band(res.t, h.theta, truth),
                          res.t[:: job.every].copy(), h.theta[:: job.every].copy(), list(res.warnings))
        if method != "batch-ls":
            g = res.settings["gains"]
            lam, T = (g["lam"], g["T"]) if method in ("proposed", "rls") else (1.0, 1.0)
            ex = excitation(h.extras["phi"], h.active, log.sample_time, cfg.plant.parameters, lam=lam, T=T,
                            theta=res.theta)
            mr.pe_passed, mr.pe_worst, mr.pe_message = ex.passed, ex.worst, ex.message()
        if diag:
            gains = res.settings["gains"]
            mu = (gains["mu1"], gains["mu2"], gains["mu3"])
            margin = lyapunov_margin(cfg.plant.phi, truth, kp=cfg.controller.kp, kd=cfg.controller.kd, mu=mu,
                                     signal_range=float(np.max(np.abs(log.true_position))))
            lhs, S = omega1(h, truth, margin, mu[2])
            sl = slice(None, None, job.every)
            mr.series = {"info_min": h.info_min[sl], "info_cond": h.info_cond[sl], "R_min": h.R_min[sl],
                         "theta_tilde_phi2": lhs[sl], "S": S[sl], "s1": margin.s1, "beta1": margin.beta1,
                         "beta2": margin.beta2, "beta3": margin.beta3}
        out[method] = mr
    return JobResult(job.name, cfg.plant.parameters, truth, out)


def run_jobs(jobs, *, cores: int | None = None, progress=None) -> list[JobResult]:
    """Run ``jobs`` on ``cores`` processes (default: all) and return results in order.

    ``progress`` (a :class:`servoid.progress.Progress` or None) advances by one per finished job.
    """
    out = []
    with closing(parallel_map(run_job, jobs, cores=cores)) as results:
        for r in results:
            out.append(r)
            if progress is not None:
                progress.advance()
    return out
