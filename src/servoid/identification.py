"""The identification pipeline: a log and a configuration in, an :class:`Identification` out.

``identify(log, config)`` picks the derivative source (the algebraic differentiator
(53)-(56), or exact derivatives from a simulated log), builds the configured on-line
estimator and runs it over the record.  :class:`OnlineIdentifier` is the same thing
one sample at a time, for use beside a running machine; both give identical results.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import __version__
from .assessment import assess
from .diagnostics import excitation
from .errors import ConfigError, ServoidError
from .estimators import (
    BatchLSConfig,
    batch_least_squares,
    least_squares,
    inverse_dynamics_least_squares,
    EstimatorHistory,
    OnlineEstimator,
)
from .estimators.defaults import relative_covariance
from .estimators.registry import METHODS as REGISTRY
from .io.config import METHODS, Config
from .io.log import Log

__all__ = ["identify", "identify_streaming", "build_estimator", "derivatives_for", "method_gains", "Identification",
           "OnlineIdentifier", "METHODS"]

def method_gains(config: Config, method: str, sample_time: float | None = None):
    """The gains' dataclass of ``method``: ``[identifier.<method>]`` plus the derived defaults."""
    cls = REGISTRY[method].config
    sec = dict(config.identifier.gains.get(method, {}))
    allowed = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(sec) - allowed)
    if bad:
        raise ConfigError(f"identifier.{method}.{bad[0]}", sec[bad[0]], f"unknown gain; allowed: {sorted(allowed)}")
    if REGISTRY[method].output_error_weights and not ({"mu1", "mu2", "mu3"} & set(sec)):
        sec.update(scale_free_weights(config))
    sec.update({k: v for k, v in derived_defaults(config, method, sample_time).items() if k in allowed and k not in sec})
    return cls(**sec)


def derived_defaults(config: Config, method: str, sample_time: float | None = None) -> dict:
    """The gains a method gets when the configuration does not set them (``docs/zoo.md``).

    Derived from what the identifier knows before the run (``servoid.estimators.defaults``): a
    relative initial covariance ``P0 = 1e4 diag(theta0^2)`` for every least-squares-type method,
    for any number of parameters.  (A batch-LS cut-off from the loop's bandwidth was measured and
    not adopted: ``8 w_max / 2 pi`` lowered the zoo's median error but not its successes, ``32 w_max /
    2 pi`` doubled the benchmark's error; ``docs/zoo.md``.)
    """
    if REGISTRY[method].relative_p0:
        return {"P0": relative_covariance(config.theta0())}
    return {}


def loop_scales(config: Config):
    """``(b0, a0)``: the input gain and the velocity damping as the initial estimates see them
    (from the regressor's linear ``input`` and ``velocity`` terms), or None without an input term."""
    th0 = np.array(config.theta0(), dtype=float)
    terms = config.plant.phi.terms
    ib = next((i for i, t in enumerate(terms) if t.signal == 2 and t.func == 0 and t.power == 1), None)
    ia = next((i for i, t in enumerate(terms) if t.signal == 1 and t.func == 0 and t.power == 1), None)
    if ib is None:
        return None
    return th0[ib] * terms[ib].coef, (-th0[ia] * terms[ia].coef if ia is not None else 0.0)


def scale_free_weights(config: Config) -> dict:
    """Default output-error weights from ``theta0`` and the PD gains (``docs/tuning.md``).

    ``mu3 = 1``, ``mu1 = 9 b0 kp``, ``mu2 = 5 (a0 + b0 kd)``: dimensionless multipliers of the
    loop's own stiffness and damping as the initial estimates see them, so the same rule serves
    plants of any scale.  Without a linear input term the paper's (3.4, 1.3, 0.02) are used.
    """
    scales = loop_scales(config)
    if scales is None:
        return {"mu1": 3.4, "mu2": 1.3, "mu3": 0.02}
    b0, a0 = scales
    kp, kd = config.controller.kp, config.controller.kd
    mu1, mu2 = 9.0 * b0 * kp, 5.0 * (a0 + b0 * kd)
    if not (mu1 > 0 and mu2 >= 0):
        return {"mu1": 3.4, "mu2": 1.3, "mu3": 0.02}
    return {"mu1": float(mu1), "mu2": float(mu2), "mu3": 1.0}


def build_estimator(config: Config, sample_time: float, method: str | None = None) -> OnlineEstimator:
    """The configured on-line estimator for a record sampled every ``sample_time`` s."""
    method = method or config.identifier.method
    entry = REGISTRY.get(method)
    if entry is None or not entry.online:
        raise ConfigError("identifier.method", method, f"use one of {[n for n, m in REGISTRY.items() if m.online]}")
    return entry.estimator(config.plant.phi, sample_time, method_gains(config, method, sample_time), config.theta0(),
                   controller=config.controller, initial_state=config.identifier.initial_state,
                   delay_samples=delay_samples(config, sample_time))


def delay_samples(config: Config, sample_time: float) -> int:
    """The derivative source's delay in whole samples (the estimation-model methods compare at ``t - d``)."""
    dcfg = config.identifier.differentiator
    diff = dcfg.build(sample_time)
    if diff is None:
        return 0
    key = "identifier.differentiator." + ("tau" if dcfg.kind == "dirty" else "delay")
    if getattr(diff, "acceleration_delay", diff.delay) != diff.delay:
        raise ConfigError(key, diff.delay, f"this source's acceleration lags by {diff.acceleration_delay:g} s, its "
                                           f"velocity by {diff.delay:g} s: one delay line cannot compare both; use "
                                           "the algebraic or a Jacobi differentiator for identification")
    d = diff.delay / sample_time
    if abs(d - round(d)) > 1e-6 * max(1.0, d):
        raise ConfigError(key, diff.delay,
                          f"the delay must be a whole number of samples for a delay-consistent comparison; use e.g. "
                          f"delay = {round(d) * sample_time:g} (s) or delay = 'zero'")
    return int(round(d))


def derivatives_for(log: Log, config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of the plant as the identifier sees them."""
    d = config.identifier.differentiator
    if d.kind == "exact":
        if log.true_velocity is None or log.true_acceleration is None:
            raise ConfigError(
                "identifier.differentiator.kind", "exact",
                "exact derivatives need the log's true_velocity and true_acceleration columns (simulated logs); "
                "use kind = 'algebraic' for a measured log",
            )
        return log.true_velocity, log.true_acceleration
    return d.build(log.sample_time).run(log.position)


def _column(value, width: int, spec: str) -> str:
    """``value`` right-aligned in ``width`` characters, always after at least one space.

    A value too long for ``spec`` (e.g. a diverged estimate in ``.3f``) falls back to fewer
    significant digits, so it never runs into the neighbouring column.
    """
    text = format(value, spec)
    for fallback in (".6g", ".4g", ".2g"):
        if len(text) < width:
            break
        text = format(value, fallback)
    return " " + text.rjust(width - 1)


@dataclass
class Identification:
    """Result of :func:`identify`.

    Attributes
    ----------
    method, label : str
    parameters : tuple of parameter names
    theta : final estimates
    theta0 : initial estimates
    truth : true values when the config has them, else None
    t : time axis of the record
    history : per-sample estimates and diagnostics (constant for the off-line batch LS)
    std : standard deviations of the estimates, when the method gives them
    warnings : what the user must know about this result (divergence, poor excitation)
    """

    method: str
    label: str
    parameters: tuple
    theta: np.ndarray
    theta0: np.ndarray
    truth: np.ndarray | None
    t: np.ndarray
    history: EstimatorHistory
    settings: dict
    std: np.ndarray | None = None
    warnings: list = dataclasses.field(default_factory=list)
    physical: dict | None = None
    physical_std: dict | None = None

    @property
    def errors_percent(self) -> np.ndarray | None:
        if self.truth is None:
            return None
        return 100.0 * (self.theta - self.truth) / np.where(self.truth == 0, np.nan, self.truth)

    def table(self) -> str:
        """Final estimates (and true values and errors when known) as text."""
        head = f"{'parameter':<12}{'estimate':>14}"
        if self.std is not None:
            head += f"{'std':>12}{'95 % +/- %':>12}"
        if self.truth is not None:
            head += f"{'true':>14}{'error %':>11}"
        lines = [f"method: {self.label}", head]
        err = self.errors_percent
        for i, name in enumerate(self.parameters):
            row = f"{name:<12}" + _column(self.theta[i], 14, ".6g")
            if self.std is not None:
                rel = 196.0 * self.std[i] / abs(self.theta[i]) if self.theta[i] else math.inf
                row += _column(self.std[i], 12, ".4g") + _column(rel, 12, ".3g")
            if self.truth is not None:
                row += _column(self.truth[i], 14, ".6g") + _column(err[i], 11, ".3f")
            lines.append(row)
        if "condition_number" in self.settings:
            lines.append(f"condition number {self.settings['condition_number']:.6g}, relative residual "
                         f"{self.settings['relative_error_percent']:.5g} %, {self.settings['rows']} rows")
        if self.physical:
            lines.append("physical parameters:")
            for name, v in self.physical.items():
                sd = f"  (std {self.physical_std[name]:.4g})" if self.physical_std else ""
                lines.append(f"  {name:<10}{v:>14.6g}{sd}")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        out = {
            "method": self.method,
            "label": self.label,
            "parameters": {n: float(v) for n, v in zip(self.parameters, self.theta)},
            "theta0": {n: float(v) for n, v in zip(self.parameters, self.theta0)},
            "servoid_version": __version__,
            "settings": self.settings,
        }
        if self.std is not None:
            out["std"] = {n: float(v) for n, v in zip(self.parameters, self.std)}
        out["warnings"] = list(self.warnings)
        if self.physical:
            out["physical"] = dict(self.physical)
            if self.physical_std:
                out["physical_std"] = dict(self.physical_std)
        if self.truth is not None:
            out["true"] = {n: float(v) for n, v in zip(self.parameters, self.truth)}
            out["error_percent"] = {n: float(v) for n, v in zip(self.parameters, self.errors_percent)}
        return out

    def plot(self, path=None):
        """Estimate trajectories (true values dashed); delegates to :mod:`servoid.plotting`."""
        from .plotting import plot_identification

        return plot_identification(self, path)


def identify(log: Log, config: Config, method: str | None = None, *, diagnostics: bool = False) -> Identification:
    """Identify the configured plant from ``log`` with ``method`` (default: the config's)."""
    method = method or config.identifier.method
    if method not in REGISTRY:
        raise ServoidError(f"method {method!r} is unknown; use one of {list(REGISTRY)}")
    truth = np.array(config.plant.theta) if config.plant.theta is not None else None
    if method == "batch-ls":
        if log.dropouts:
            raise ServoidError(f"the log has {log.dropouts} dropped position samples; the off-line LS needs a "
                               "complete record (fill them, or use an on-line method, which skips them)")
        return _identify_batch(log, config, truth)
    if config.faults is not None or log.dropouts:
        return identify_streaming(log, config, method)
    est = build_estimator(config, log.sample_time, method)
    if getattr(est, "needs_derivatives", True):
        vel, acc = derivatives_for(log, config)
    else:
        vel = acc = np.full(len(log), np.nan)
    rv = log.reference_velocity_or_zeros(config.controller.reference_velocity)
    hist = est.run(log.position, vel, acc, log.input, log.reference, rv, diagnostics=diagnostics)
    if not hist.active.any():
        raise ServoidError(
            f"the identifier never started: the record ({len(log)} samples) is shorter than the differentiator's "
            f"warm-up; use a longer record or a shorter identifier.differentiator.window"
        )
    gains = config.identifier.gains.get(method, {})
    settings = {
        "config": config.source,
        "differentiator": dataclasses.asdict(config.identifier.differentiator),
        "gains": {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in
                  dataclasses.asdict(method_gains(config, method, log.sample_time)).items()},
        "sample_time": log.sample_time,
        "samples": len(log),
        "user_gains": gains,
    }
    warnings = [hist.diverged] if hist.diverged else []
    ex = excitation(hist.extras["phi"], hist.active, log.sample_time, config.plant.parameters)
    settings["excitation_lambda_min"] = ex.worst
    if not ex.passed:
        warnings.append(ex.message())
    theta = hist.theta[-1].copy()
    physical = (config.physical.to_physical(theta, config.plant.parameters, config.plant.phi)
                if config.physical else None)
    a = assess(hist, log, config, method, rate=est.info.rate if est.info is not None else 0.0)
    settings["assessment"] = a.details
    return Identification(method, est.label, config.plant.parameters, theta, est.theta0.copy(),
                          truth, log.t, hist, settings, std=a.std, warnings=warnings + a.warnings, physical=physical)


def _identify_batch(log: Log, config: Config, truth) -> Identification:
    """The off-line batch LS baseline over the whole record (its history is constant)."""
    cfg = method_gains(config, "batch-ls", log.sample_time)
    physical = physical_std = None
    if cfg.form == "force":
        pm = config.physical
        if pm is None:
            raise ConfigError("identifier.batch-ls.form", "force", "the force form (IDIM-LS) needs a [physical] section "
                                                                  "with the drive gain")
        names = pm.physical_names(config.plant.parameters, config.plant.phi)
        res = inverse_dynamics_least_squares(log.position, log.input, log.sample_time, config.plant.phi,
                                             gain=pm.gain, input_term=pm.input_index(config.plant.phi), names=names,
                                             **cfg.kwargs())
        physical = {n: float(v) for n, v in zip(names, res.theta)}
        physical_std = {n: float(v) for n, v in zip(names, res.std)}
        theta = pm.to_model(np.asarray(res.theta, dtype=float), config.plant.phi)
        std = None
    elif cfg.derivatives == "source":
        res = _batch_on_source(log, config, cfg)
        theta = np.asarray(res.theta, dtype=float)
        std = np.asarray(res.std, dtype=float).copy()
    else:
        res = batch_least_squares(log.position, log.input, log.sample_time, config.plant.phi, **cfg.kwargs())
        theta = np.asarray(res.theta, dtype=float)
        std = np.asarray(res.std, dtype=float).copy()
        if config.physical:
            physical = config.physical.to_physical(theta, config.plant.parameters, config.plant.phi)
    n = len(log)
    nan = np.full(n, np.nan)
    hist = EstimatorHistory(np.tile(theta, (n, 1)), nan, np.ones(n, dtype=bool), nan, nan, nan)
    settings = {"config": config.source, "gains": dataclasses.asdict(cfg), "sample_time": log.sample_time,
                "samples": len(log), "condition_number": float(res.condition_number),
                "relative_error_percent": float(res.relative_error_percent), "rows": int(res.samples)}
    warnings = []
    if cfg.form != "force":
        # the fitted rows (filtered, decimated) as the history's regression; std corrected for their correlation
        hist.extras.update(phi=np.full((n, theta.size), np.nan), target=nan.copy())
        hist.extras["phi"][res.rows], hist.extras["target"][res.rows] = res.regressor_matrix, res.target
        a = assess(hist, log, config, "batch-ls")
        std, warnings, settings["assessment"] = a.std, a.warnings, a.details
    return Identification("batch-ls", REGISTRY["batch-ls"].label, config.plant.parameters, theta.copy(),
                          np.array(config.theta0(), dtype=float), truth, log.t, hist, settings, std=std,
                          warnings=warnings, physical=physical, physical_std=physical_std)


def _batch_on_source(log: Log, config: Config, cfg: BatchLSConfig):
    """Off-line LS of the derivative source's acceleration on ``phi(x, v, u)`` at the instant it refers to."""
    vel, acc = derivatives_for(log, config)
    d = 0 if config.identifier.differentiator.kind == "exact" else delay_samples(config, log.sample_time)
    n = len(log)
    x, u = log.position[:n - d], log.input[:n - d]
    v, a = vel[d:], acc[d:]
    if config.identifier.differentiator.kind == "exact" and log.true_position is not None:
        x = log.true_position
    rows = np.flatnonzero(np.isfinite(v) & np.isfinite(a))
    rows = rows[(rows >= cfg.skip_start) & (rows < len(v) - cfg.skip_end)]
    if rows.size <= config.plant.size:
        raise ServoidError(f"batch-ls with derivatives = 'source': only {rows.size} samples have derivatives; use a "
                           "longer record or a shorter identifier.differentiator.window")
    X = config.plant.phi(x[rows], v[rows], u[rows])
    return least_squares(X, a[rows], names=config.plant.phi.texts, sigma_dof=cfg.sigma_dof)


class OnlineIdentifier:
    """Differentiator plus estimator, one sample at a time (O(1) memory).

    ``update(position, input, reference, reference_velocity)`` returns the current
    estimates; over a record it gives exactly what :func:`identify` gives.
    """

    def __init__(self, config: Config, sample_time: float, method: str | None = None):
        d = config.identifier.differentiator
        if d.kind == "exact":
            raise ConfigError("identifier.differentiator.kind", d.kind, "streaming use needs an on-line differentiator "
                                                                        "(algebraic, jacobi or dirty)")
        self.differentiator = d.build(sample_time)
        self.estimator = build_estimator(config, sample_time, method)

    def reset(self) -> None:
        self.differentiator.reset()
        self.estimator.reset()

    def update(self, position: float, input: float, reference: float, reference_velocity: float) -> np.ndarray:
        v, a = self.differentiator.update(position)
        return self.estimator.update(position, v, a, input, reference, reference_velocity)

    @property
    def theta(self) -> np.ndarray:
        return self.estimator.theta


def identify_streaming(log: Log, config: Config, method: str | None = None, *, checkpoint=None,
                       checkpoint_every: int = 0, resume=None) -> Identification:
    """:func:`identify`, one sample at a time, with periodic checkpoints and resumption.

    Bit-identical to :func:`identify`; ``checkpoint`` is written every ``checkpoint_every``
    samples (and at the end), atomically; ``resume`` continues from a checkpoint of the same
    configuration and method.
    """
    from .checkpoint import load_checkpoint, save_checkpoint
    from .faults import FaultConfig, FaultGuard

    method = method or config.identifier.method
    if method == "batch-ls":
        raise ServoidError("checkpoints are for on-line methods; batch-ls sees the whole record at once")
    online = FaultGuard(OnlineIdentifier(config, log.sample_time, method), config.faults or FaultConfig(),
                        parameters=config.plant.parameters, sample_time=log.sample_time,
                        saturation=config.controller.saturation, t0=float(log.t[0]))
    n = len(log)
    start = 0
    if resume is not None:
        start = load_checkpoint(resume, online, config=config, method=method)
        if not 0 <= start <= n:
            raise ServoidError(f"checkpoint {resume!r} stops at sample {start}, beyond this log's {n} samples")
    est = online.online.estimator
    p = est.p
    theta = np.full((n, p), np.nan)
    phi = np.full((n, p), np.nan)
    target = np.full(n, np.nan)
    active = np.zeros(n, dtype=bool)
    rv = log.reference_velocity_or_zeros(config.controller.reference_velocity)
    x, u, r = log.position, log.input, log.reference
    for k in range(start, n):
        theta[k] = online.update(x[k], u[k], r[k], rv[k])
        if not math.isnan(est.error):
            active[k] = True
            phi[k] = est.update_regressor
            target[k] = est.target
        if checkpoint and checkpoint_every and (k + 1) % checkpoint_every == 0:
            save_checkpoint(checkpoint, online, sample=k + 1, config=config, method=method)
    if checkpoint:
        save_checkpoint(checkpoint, online, sample=n, config=config, method=method)
    nan = np.full(n, np.nan)
    hist = EstimatorHistory(theta, nan.copy(), active, nan, nan, nan, est.diverged, {"phi": phi, "target": target})
    if start == 0 and not active.any():
        raise ServoidError(
            f"the identifier never started: the record ({n} samples) is shorter than the differentiator's "
            "warm-up, or every sample was skipped as faulty; use a longer record or check [faults]")
    truth = np.array(config.plant.theta) if config.plant.theta is not None else None
    final = est.theta.copy()
    physical = (config.physical.to_physical(final, config.plant.parameters, config.plant.phi)
                if config.physical else None)
    settings = {"config": config.source, "differentiator": dataclasses.asdict(config.identifier.differentiator),
                "sample_time": log.sample_time, "samples": n, "resumed_at": start, "streaming": True,
                "faults": dict(online.counts), "fault_events": list(online.events)}
    warnings = [est.diverged] if est.diverged else []
    if active.any():
        ex = excitation(phi, active, log.sample_time, config.plant.parameters)
        settings["excitation_lambda_min"] = ex.worst
        if not ex.passed:
            warnings.append(ex.message())
    if online.stopped:
        warnings.append(online.stopped)
    counts = {k: v for k, v in online.counts.items() if v}
    if counts:
        warnings.append("data faults handled: " + ", ".join(f"{k} {v}" for k, v in counts.items())
                        + (f"; {len(online.events)} event(s): " + "; ".join(online.events[:3]) if online.events else ""))
    a = assess(hist, log, config, method, theta=final, rate=est.info.rate if est.info is not None else 0.0)
    settings["assessment"] = a.details
    return Identification(method, est.label, config.plant.parameters, final, est.theta0.copy(), truth, log.t, hist,
                          settings, std=a.std, warnings=warnings + a.warnings, physical=physical)
