"""The identification pipeline: a log and a configuration in, an :class:`Identification` out.

``identify(log, config)`` picks the derivative source (the algebraic differentiator
(53)-(56), or exact derivatives from a simulated log), builds the configured on-line
estimator (:mod:`servoid.assembly`) and runs it over the record, then assesses the result
(:mod:`servoid.assessment`).  :class:`OnlineIdentifier` is the same thing one sample at a time,
for use beside a running machine; both give identical results.  :func:`identify_streaming`
runs it sample by sample with the fault guard and checkpoints (:mod:`servoid.streaming`).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os

import numpy as np

from .assembly import (
    OnlineIdentifier,
    build_estimator,
    corrected_cutoff_hz,
    corrected_friction_cutoff_hz,
    corrected_input_lowpass,
    delay_samples,
    derivatives_for,
    derived_defaults,
    inputs_for,
    loop_scales,
    method_gains,
    prior_scale,
    scale_free_weights,
)
from .assessment import (assess, batch_memo_key, checks_memo, correlation_time, memo_get, memo_put,
                         uncertainty_mode)
from .config import Config, check_config
from .control.reference import SampledReference
from .consistency import log_checks
from .diagnostics import excitation
from .errors import ConfigError, ServoidError, did_you_mean, toml_text
from .estimators import (
    BatchLSConfig,
    batch_least_squares,
    least_squares,
    inverse_dynamics_least_squares,
    EstimatorHistory,
)
from .estimators.defaults import loop_bandwidth
from .estimators.instrumental import input_delay_residuals, model_corrected_iv, refine_through_sensor
from .estimators.regression import FilterConfig
from .estimators.registry import METHODS as REGISTRY
from .io.config import METHODS
from .io.readers import as_log
from .sensing.encoder import grid_mismatch
from .simulation.twins import model_trajectory
from .record import Log
from .progress import stage
from .result import Identification
from .streaming import stream
from .checkpoint import checkpoint_weights, checkpoint_weights_samples
from .weight_choice import applies, choose_weights, with_weights

__all__ = ["identify", "identify_streaming", "recorded_reference", "build_estimator", "derivatives_for", "method_gains", "derived_defaults",
           "delay_samples", "loop_scales", "scale_free_weights", "Identification", "OnlineIdentifier", "METHODS"]


#: The model-corrected batch LS warns when its last step exceeds this fraction of the tolerance.
FIRST_PASS_SETTLE = 0.1
#: Its second pass (the model's loop through the sensor) is kept only when its last step is within this fraction of
#: the tolerance (and it fits the record no worse).  Its fixed-point steps level off rather than converge, higher at
#: low sample rates; at 0.1, as the first pass's, keeping it was close to chance (zoo seed 31: kept on 17 of 24 plants
#: at 1 kHz, 9 at 200 Hz).  0.3, 1 and no limit gave the same on zoo seeds 1, 5 and 6 (1 kHz; seed 1 at 200 Hz too).
SECOND_PASS_SETTLE = 1.0

def identify(log: Log | str | os.PathLike | None, config: Config, method: str | None = None, *,
             diagnostics: bool = False) -> Identification:
    """Identify the configured plant from ``log`` with ``method`` (default: the config's).

    Parameters
    ----------
    log : Log or str or os.PathLike or None
        The closed-loop record, or the path of a log file, read with the configuration's ``[log]`` section
        exactly as ``servoid identify LOG -c CONFIG`` reads it (:func:`servoid.read_log`); None: the file of the
        configuration's ``[log] path``.
    config : Config
        The configuration (:func:`servoid.load_config`).
    method : str, optional
        A registered method; default ``[identifier] method``.
    diagnostics : bool
        Keep the on-line estimators' per-sample diagnostics in the history.

    Returns
    -------
    Identification

    Raises
    ------
    TypeError
        For a ``log`` that is neither a :class:`Log` nor a path.
    """
    config = check_config(config, "identify")
    log = as_log(log, config, "identify")
    method = _method_of(config, method)
    derived = recorded_reference(config, log)
    if derived is not config:
        return _with_reference_settings(identify(log, derived, method, diagnostics=diagnostics), derived)
    if config.sensor.centre_shift:
        # a counter that truncates: the record read at its cells' centres, its sensor a rounding one on that grid
        res = identify(centred_log(log, config), centred_config(config), method, diagnostics=diagnostics)
        res.settings["sensor"] = {"quantizer": config.sensor.quantizer, "centre_shift": config.sensor.centre_shift}
        return res
    truth = config.truth_at(float(log.t[-1]))
    truth = None if truth is None else np.array(truth)
    if method == "batch-ls":
        if log.dropouts:
            inserted = (log.filled or {}).get("samples", 0)
            raise ServoidError(f"the log has {log.dropouts} dropped position samples"
                               + (f" ({inserted} of them rows missing from the time column)" if inserted else "")
                               + f", {log.dropout_times()}"
                               + "; the off-line LS needs a complete record (repair them, or use an on-line method, "
                               "which bridges or skips them)")
        # one batch LS per record and configuration: the on-line methods' comparison (d) shares it (assessment)
        # (not a twin's quiet one: its record is never seen again)
        key = batch_memo_key(log, config)
        if key[-1] == "none":
            return _identify_batch(log, config, truth)
        res = memo_get(key)
        if res is None:
            res = _identify_batch(log, config, truth)
            memo_put(key, res)
        return copy.deepcopy(res)
    chosen = _with_chosen_weights(log, config, method, lambda c: identify(log, c, method, diagnostics=diagnostics))
    if chosen is not None:
        return chosen
    if config.faults is not None or log.dropouts:
        return identify_streaming(log, config, method)
    est = build_estimator(config, log.sample_time, method)
    stage(f"{method}: {len(log)} samples")
    vel, acc, rv = inputs_for(log, config, est)
    with _diverged_with_hint(config):
        hist = est.run(log.position, vel, acc, log.input, log.reference, rv, diagnostics=diagnostics)
    vel = acc = rv = None   # the derivative estimates, not held through the assessment (2 x 8 B a sample)
    if not hist.active.any():
        raise ServoidError(_never_started(est, log, method, config))
    # a copy: the result's settings are the user's to change, the configuration's table is not
    gains = copy.deepcopy(config.identifier.gains.get(method, {}))
    settings = {
        "config": config.source,
        "differentiator": dataclasses.asdict(est.source_config),
        "gains": _gains_used(config, method, log.sample_time, est),
        "sample_time": log.sample_time,
        "samples": len(log),
        "user_gains": gains,
        "runs_as": est.method,
    }
    warnings = _start_warnings(config, method, hist.diverged)
    warnings += [w for w in (est.refusal_warning(len(log)),) if w]
    settings["refused_updates"] = int(est.info.refused) if est.info is not None else 0
    warnings += _record_checks(log, config, settings["gains"], settings)
    if est.change is not None:
        settings["change"] = est.change.summary(float(log.t[0]))
        if est.change.count:
            warnings.append(est.change.message(float(log.t[0])))
    ex = excitation(hist.extras["phi"], hist.active, log.sample_time, config.plant.parameters, theta=hist.theta[-1])
    settings["excitation_lambda_min"] = ex.worst
    if not ex.passed:
        warnings.append(ex.message())
    theta = hist.theta[-1].copy()
    physical = (config.physical.to_physical(theta, config.plant.parameters, config.plant.phi)
                if config.physical else None)
    a = assess(hist, log, config, method, rate=est.info.rate if est.info is not None else 0.0, identify=identify)
    settings["assessment"] = a.details
    return Identification(method, est.label, config.plant.parameters, theta, est.theta0.copy(),
                          truth, log.t, hist, settings, std=a.std, warnings=warnings + a.warnings, physical=physical,
                          physical_std=_physical_std(config, theta, a.std, a.covariance))


def centred_log(log: Log, config: Config) -> Log:
    """``log`` with its position and reference moved up by ``[sensor]``'s
    :attr:`~servoid.sensing.encoder.SensorConfig.centre_shift` (half a step for a counter that truncates): each
    reading at the centre of the cell the position was in, and the PD law ``kp (r - y)`` the plant ran unchanged.
    ``log`` itself where the shift is 0.  The ``true_*`` columns of a simulated log stay as they are."""
    shift = config.sensor.centre_shift
    if not shift:
        return log
    out = copy.copy(log)
    out.position = np.asarray(log.position, dtype=float) + shift
    out.reference = np.asarray(log.reference, dtype=float) + shift
    return out


def centred_config(config: Config) -> Config:
    """``config`` with its sensor read as :func:`centred_log` reads the record
    (:meth:`~servoid.sensing.encoder.SensorConfig.centred`)."""
    return dataclasses.replace(config, sensor=config.sensor.centred())


def _with_chosen_weights(log: Log, config: Config, method: str, run) -> Identification | None:
    """``run(config)`` with the weights :func:`servoid.weight_choice.choose_weights` chooses on twins of the
    record written into ``config``, the choice in ``settings["weight_choice"]``; None where it does not choose
    (weights given, another method, ``[identifier] weights = "rule"``)."""
    chosen, choice = choose_weights(log, config, method, identify)
    if choice is None:
        return None
    res = run(chosen)
    res.settings["weight_choice"] = choice.details()
    # the gains the user gave (the chosen weights are in "gains", with everything else the run used)
    res.settings["user_gains"] = copy.deepcopy(config.identifier.gains.get(method, {}))
    return res


def _gains_used(config: Config, method: str, sample_time: float, est) -> dict:
    """The method's gains as the run used them: the configuration's, with what the estimator derived where the
    configuration leaves a gain to it (None: ``proposed-filtered``'s weights, the Kalman filter's ``Q``)."""
    gains = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in
             dataclasses.asdict(method_gains(config, method, sample_time)).items()}
    for k, v in est.derived_gains().items():
        if gains.get(k) is None:
            gains[k] = v
    return gains


def _never_started(est, log: Log, method: str, config: Config | None = None) -> str:
    """Why an on-line identifier made no update on ``log``, and the fix."""
    diverged = getattr(est, "diverged", "")
    if diverged:
        # the estimation system left the plant before its first update (a theta0 of 1e12 for a damping of 0.35 was
        # told the record was shorter than the differentiator's warm-up)
        theta0 = "" if config is None or config.identifier.theta0 is None else \
            f" (identifier.theta0 = {toml_text(list(config.identifier.theta0))})"
        hint = _divergence_hint(config) if config is not None else ""
        return (f"the identifier never started: before its first update, {diverged}{hint}; the initial "
                f"estimates{theta0} put the estimation system's loop far from the plant's: start them closer "
                "(within a factor of about 10 of the values), or leave identifier.theta0 out for the default")
    info = getattr(est, "info", None)
    refused = int(getattr(info, "refused", 0) or 0)
    if refused:
        # every update was refused: the prior and the data differ by many orders of magnitude
        head = (f"the identifier never started: all {refused} of its updates were refused (the information matrix "
                "P^-1 would have lost positive definiteness, condition number beyond about 1e13): the prior and the "
                "data differ by many orders of magnitude. ")
        fix = (f"give identifier.{method}.P0 = 1e4 theta0^2 times the square of the position unit in m or rad "
               "(1e-12 for um)")
        if config is not None and "P0" in config.identifier.gains.get(method, {}):
            return head + (f"identifier.{method}.P0 is the configuration's: scale it to the record's units ({fix[5:]}"
                           "), or leave it out for the default, which follows the units through the reference")
        if config is not None and prior_scale(config) != 1.0:
            return head + ("The default prior follows the units through the reference's sines, and they do not "
                           "describe what this record's loop is driven at: check [reference] against the record, "
                           "or " + fix)
        return head + ("The default prior is weighed against the data in the target's units (position per s^2) and "
                       "follows them only through the reference's sines: without a [reference] of sines (or a "
                       "logged reference made of them) it assumes "
                       "an acceleration of 4 position units per s^2, far from a record in um, nm or encoder counts. "
                       "Give the reference's sines in [reference], read the log in base units (rad or m, s; [log] "
                       "position_scale and time_scale convert it) with the configuration in the same units, or " + fix)
    stage = getattr(est, "stage", None)
    wait = getattr(stage, "warmup", 0) if isinstance(getattr(stage, "config", None), FilterConfig) else 0
    if wait and wait >= len(log):
        c = stage.config
        return (f"the identifier never started: the record ({_span(log)}) "
                f"is shorter than the start-up of {method}'s state-variable filter ({wait * log.sample_time:.3g} s "
                f"for r1 = {c.r1:.4g}, r2 = {c.r2:.4g}); use a longer "
                f"record, or a faster filter: give both identifier.{method}.r1 and r2 (r1 = 2 w, r2 = w^2 for "
                f"a double pole at w rad/s; the start-up shrinks as 1 / w)" + _CLOCK_HINT)
    return (f"the identifier never started: the record ({_span(log)}) is shorter than the differentiator's "
            f"warm-up; use a longer record or a shorter identifier.differentiator.window" + _CLOCK_HINT)


#: The end of a "never started" message: a record far shorter than the machine ran is a clock read in another unit
#: (a ms clock read with time_scale = 1e-6 made a 20 s record of 0.02 s, "shorter than the differentiator's
#: warm-up" with a shorter window as the fix).
_CLOCK_HINT = ("; if the machine ran longer than that, the log's clock is read in another unit: check [log] "
               "time_scale (0.001 for a clock in ms, 1e-06 in us)")


def _span(log) -> str:
    """A record's length in a message: its samples, seconds and sample time."""
    return f"{len(log)} samples, {len(log) * log.sample_time:.3g} s at a sample time of {log.sample_time:.3g} s"


def _physical_std(config: Config, theta, std, covariance) -> dict | None:
    """The physical parameters' std (``[physical]``) from the model parameters' by the delta method
    (:meth:`~servoid.models.physical.PhysicalMap.to_physical_std`), with the assessment's covariance where the twins
    give one (the input gain and a coefficient err together: a ratio of the two is known better than either, three
    times on a review's pendulum); None without ``[physical]`` or without a std."""
    if not config.physical or std is None:
        return None
    return config.physical.to_physical_std(theta, std, config.plant.parameters, config.plant.phi, cov=covariance)


def _model_std(pm, physical: np.ndarray, covariance: np.ndarray, regressor) -> np.ndarray:
    """The model parameters' std from the force-form batch LS's physical estimates and their covariance, by the delta
    method through :meth:`~servoid.models.physical.PhysicalMap.to_model` (its Jacobian by central differences, steps
    of 1e-6 of each value: the map is a ratio, smooth where ``M`` is not 0)."""
    base = pm.to_model(physical, regressor)
    J = np.empty((base.size, physical.size))
    for j in range(physical.size):
        step = 1e-6 * max(abs(float(physical[j])), 1e-300)
        up, down = physical.copy(), physical.copy()
        up[j] += step
        down[j] -= step
        J[:, j] = (pm.to_model(up, regressor) - pm.to_model(down, regressor)) / (2.0 * step)
    if not np.all(np.isfinite(covariance)):
        return np.full(base.size, np.inf)
    var = np.einsum("ij,jk,ik->i", J, covariance, J)
    return np.sqrt(np.maximum(var, 0.0))


def _batch_failure(log: Log, config: Config, exc: ServoidError) -> ServoidError:
    """The error of a batch LS that could not be computed, led by what the record's checks found where they explain
    it: a constant (dead) input leaves the input column a multiple of the constant one, and the regression's "columns
    are linearly dependent" named neither the input nor the fix (a user's log with the command channel unmapped)."""
    try:
        found, details = checks_memo(log, config, log_checks)
    except Exception:  # noqa: BLE001 - the checks only add to the batch LS's own error
        return exc
    if (details.get("controller") or {}).get("explanation") != "constant input":
        return exc
    dead = next((w for w in found if "is constant" in w), None)
    return ServoidError(f"{dead}; the batch LS cannot separate the input's parameter from the others ({exc})") \
        if dead else exc


def _identify_batch(log: Log, config: Config, truth) -> Identification:
    """The off-line batch LS baseline over the whole record (its history is constant)."""
    stage(f"batch LS: {len(log)} samples")
    cfg = method_gains(config, "batch-ls", log.sample_time)
    physical = physical_std = None
    note = None
    try:
        if cfg.form == "force":
            pm = config.physical
            if pm is None:
                raise ConfigError("identifier.batch-ls.form", "force",
                                  "the force form (IDIM-LS) needs a [physical] section with the drive gain")
            if pm.gain is None:
                raise ConfigError("identifier.batch-ls.form", "force",
                                  "the force form (IDIM-LS) regresses gain * u and needs [physical] gain; with the "
                                  "inertia given (inertia_value), use form = \"acceleration\", whose physical values "
                                  "are mapped from the model parameters")
            names = pm.physical_names(config.plant.parameters, config.plant.phi)
            res = inverse_dynamics_least_squares(log.position, log.input, log.sample_time, config.plant.phi,
                                                 gain=pm.gain, input_term=pm.input_index(config.plant.phi), names=names,
                                                 **cfg.kwargs())
            physical = {n: float(v) for n, v in zip(names, res.theta)}
            physical_std = {n: float(v) for n, v in zip(names, res.std)}
            theta = pm.to_model(np.asarray(res.theta, dtype=float), config.plant.phi)
            # the model parameters' std from the physical ones' covariance (delta method; it had none, and the JSON no
            # std key, though every other method gives one)
            std = _model_std(pm, np.asarray(res.theta, dtype=float), np.asarray(res.covariance, dtype=float),
                             config.plant.phi)
            # the same rows as the acceleration form's regression (same filter, differences, hold and decimation): the
            # record's checks below read it, as they read every other method's
            rows_res = batch_least_squares(log.position, log.input, log.sample_time, config.plant.phi, **cfg.kwargs())
        elif cfg.derivatives == "source":
            res = _batch_on_source(log, config, cfg)
            theta = np.asarray(res.theta, dtype=float)
            std = np.asarray(res.std, dtype=float).copy()
        elif cfg.derivatives == "corrected":
            res, note = _batch_corrected(log, config, cfg)
            theta = np.asarray(res.theta, dtype=float)
            std = np.asarray(res.std, dtype=float).copy()
        else:
            res = batch_least_squares(log.position, log.input, log.sample_time, config.plant.phi, **cfg.kwargs())
            theta = np.asarray(res.theta, dtype=float)
            std = np.asarray(res.std, dtype=float).copy()
    except ServoidError as exc:
        raise _batch_failure(log, config, exc) from None
    if config.physical and cfg.form != "force":
        # every acceleration-form source (derivatives = "source" reported none, and no physical std either)
        physical = config.physical.to_physical(theta, config.plant.parameters, config.plant.phi)
    n = len(log)
    nan = np.full(n, np.nan)
    hist = EstimatorHistory(np.tile(theta, (n, 1)), nan, np.ones(n, dtype=bool), nan, nan, nan)
    settings = {"config": config.source, "gains": dataclasses.asdict(cfg), "sample_time": log.sample_time,
                "samples": len(log), "condition_number": float(res.condition_number),
                "relative_error_percent": float(res.relative_error_percent), "rows": int(res.samples)}
    warnings = []
    if cfg.form == "acceleration" and cfg.derivatives == "corrected":
        settings["corrected"] = note
        if note.get("warning"):
            warnings.append(note["warning"])
        if (note.get("input_delay") or {}).get("warning"):
            warnings.append(note["input_delay"]["warning"])
        fallback = _cutoff_fallback(config, settings["gains"])
        if fallback:
            warnings.append(fallback)
    warnings += _record_checks(log, config, settings["gains"], settings)
    # the fitted rows (filtered, decimated) as the history's regression; std corrected for their correlation (the
    # force form: the acceleration form's rows, x'' = theta . phi at the force form's estimate, which the checks read)
    fitted = rows_res if cfg.form == "force" else res
    hist.extras.update(phi=np.full((n, theta.size), np.nan), target=nan.copy())
    hist.extras["phi"][fitted.rows], hist.extras["target"][fitted.rows] = fitted.regressor_matrix, fitted.target
    # the model-corrected IV's instruments: its std is the IV sandwich (servoid.assessment); the force form's
    # normal equations X^T (gain u - X P) = 0 are -M X^T (x'' - theta . phi) = 0 on the same rows, the
    # acceleration regression with the force regressor X as instruments, and its sandwich is the force fit's own
    instruments = res.regressor_matrix if cfg.form == "force" else res.instruments
    if instruments is not None:
        hist.extras["instrument"] = np.full((n, theta.size), np.nan)
        hist.extras["instrument"][res.rows] = instruments
    kept = cfg.derivatives == "corrected" and bool((settings.get("corrected", {}).get("through_sensor") or {})
                                                    .get("kept"))
    settled = not (cfg.derivatives == "corrected" and settings.get("corrected", {}).get("warning"))
    forms = _forms_warning(config, theta, rows_res.theta) if cfg.form == "force" else None
    if forms:
        # the force form's estimate is not the record's fit: the lack-of-fit test would name terms for its error
        warnings.append(forms)
        settled = False
    # the fits' per-sample matrices are in the history now: dropped before the assessment re-identifies the twins and
    # runs the lack-of-fit test (they were held through it, (2p + 3) x 8 B a sample once more)
    res = rows_res = fitted = instruments = None
    first_rms = (settings.get("corrected", {}).get("through_sensor") or {}).get("first_residual_rms")
    a = assess(hist, log, config, "batch-ls", identify=identify, through_sensor=kept, batch_settled=settled,
               first_residual=first_rms)
    settings["assessment"] = a.details
    if cfg.form == "force":
        # IDIM-LS keeps its own std (its regression's, the residual taken as white: the EMPS benchmark's published
        # table); where the record's spread is clearly larger, it says so
        understated = _understated_std(config, theta, std, a.std)
        if a.std is not None:
            a.details["assessed_std"] = [float(v) for v in a.std]
        if understated:
            warnings.append(understated)
    else:
        std = a.std
        if physical is not None:
            physical_std = _physical_std(config, theta, std, a.covariance)
    warnings += a.warnings
    return Identification("batch-ls", REGISTRY["batch-ls"].label, config.plant.parameters, theta.copy(),
                          np.array(config.theta0(), dtype=float), truth, log.t, hist, settings, std=std,
                          warnings=warnings, physical=physical, physical_std=physical_std)


def _forms_warning(config: Config, theta, acceleration) -> str | None:
    """The force form's estimates against the acceleration form's least squares on the same rows: IDIM-LS has the
    acceleration differentiated from the position as a regressor, whose noise attenuates the inertia (errors in
    variables) and scales every other parameter up; a warning where they differ by more than the tolerance."""
    theta, acceleration = np.asarray(theta, dtype=float), np.asarray(acceleration, dtype=float)
    tol = float(getattr(config.identifier, "tolerance", 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        diff = 100.0 * (theta - acceleration) / np.abs(acceleration)
    names = config.plant.parameters
    bad = [i for i in range(len(names)) if not abs(diff[i]) <= tol]
    if not bad:
        return None
    return ("the force-form batch LS and the acceleration form's least squares on the same rows disagree: "
            + ", ".join(f"{names[i]} {diff[i]:+.3g} %" for i in bad)
            + f" (tolerance {tol:g} %): IDIM-LS has the acceleration differentiated from the position as a regressor, "
              "whose noise attenuates the inertia and scales every other parameter up (errors in variables), so the "
              "estimates may be off by that much; use form = \"acceleration\" (the model-corrected batch LS, the "
              "default) or a lower identifier.batch-ls.lowpass_hz")


#: The force-form batch LS's own std is named as too small where the assessed one is this many times larger.
UNDERSTATED_STD = 2.0


def _understated_std(config: Config, theta, own, assessed) -> str | None:
    """The force-form batch LS (IDIM-LS) reports its regression's std, ``sigma^2 (X^T X)^-1`` with the residual taken
    as white; the assessment's (the same fit's batch-means sandwich, its rows being the acceleration regression with
    the force regressor as instruments, and its simulated twins' deviations) is what the record shows.  A warning
    naming the parameters whose assessed std is more than :data:`UNDERSTATED_STD` times the reported one, with the
    wider interval; None where none is."""
    if assessed is None or own is None:
        return None
    own, assessed = np.asarray(own, dtype=float), np.asarray(assessed, dtype=float)
    names = config.plant.parameters
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = assessed / own
    bad = [i for i in range(len(names)) if not ratio[i] <= UNDERSTATED_STD]
    if not bad:
        return None

    def half(i):
        finite = theta[i] and math.isfinite(assessed[i])
        return f"{196.0 * assessed[i] / abs(theta[i]):.2g} %" if finite else "infinite"

    return ("the std of " + ", ".join(f"{names[i]} ({ratio[i]:.3g} times)" for i in bad)
            + " is too small: the force-form batch LS reports its regression's std (IDIM-LS's, the residual taken as "
              "white), while the record's residual correlation and its simulated twins (the same fit on replays of the "
              "identified model in the record's loop, which show the filter's and the derivatives' bias) give a 95 % "
              "interval of " + ", ".join(f"{names[i]} +/- {half(i)}" for i in bad)
            + "; the estimates may be off by that much (settings.assessment.assessed_std; the acceleration form, "
              "form = \"acceleration\", reports such a std itself)")


def _cutoff_fallback(config: Config, gains: dict) -> str | None:
    """The model-corrected batch LS's cut-off comes from the PD loop as ``theta0`` sees it; where ``theta0`` gives an
    input gain but no stable loop (its sign opposite to ``kp``), it falls back to ``lowpass_hz``: say so."""
    scales = loop_scales(config)
    if scales is None or loop_bandwidth(config.plant.phi, config.theta0(), config.controller.kp,
                                        config.controller.kd) is not None:
        return None
    return (f"identifier.theta0 gives no stable PD loop (input gain {scales[0]:.4g} with kp = {config.controller.kp:.4g}): "
            f"the model-corrected batch LS's low-pass cut-off fell back to lowpass_hz = {gains.get('lowpass_hz') or 30.0:g} "
            "Hz instead of cutoff_multiple times the loop's bandwidth; give theta0 the signs of the plant's parameters")


def _divergence_hint(config: Config) -> str:
    """Why an estimation system diverged, where ``theta0`` says it: an input gain whose sign, with the controller's
    ``kp``, makes the estimation system's PD loop positive feedback (``b0 kp < 0``)."""
    scales = loop_scales(config)
    if scales is None:
        return ""
    b0, kp = scales[0], config.controller.kp
    if b0 * kp < 0:
        return (f"; identifier.theta0 gives the input gain {b0:.4g}, of the opposite sign to the controller's kp = "
                f"{kp:.4g}: the estimation system's PD loop is positive feedback from the start; give theta0 the sign "
                "of the plant's input gain")
    return ""


def _start_warnings(config: Config, method: str, diverged: str | None) -> list[str]:
    """The divergence's warning with :func:`_divergence_hint`; where the estimation system did not diverge, the hint
    alone, the input gain of ``theta0`` against ``kp`` being the start's fault whatever the end (a user's arm with the
    gain's sign flipped ended 16-33 % off, warned only that the residual was far above the noise floor)."""
    if diverged:
        return [diverged + _divergence_hint(config)]
    hint = _divergence_hint(config) if not REGISTRY[method].regression else ""
    return [hint[2:] + "; the estimates may not have recovered from it"] if hint else []


@contextlib.contextmanager
def _diverged_with_hint(config: Config):
    """An estimation system that diverged so far that the run stops (proposed-corrected's shadow left the finite
    numbers) is raised with :func:`_divergence_hint`, as a divergence the run survives is warned with it: a user's
    theta0 with the input gain's sign flipped was told only "use a smaller shadow_tau or start closer (theta0)"."""
    try:
        yield
    except ServoidError as exc:
        hint = _divergence_hint(config)
        if not hint or "diverged" not in str(exc) or type(exc) is not ServoidError:
            raise
        raise ServoidError(f"{exc}{hint}") from None


def _grid_warning(log: Log, config: Config, gains: dict) -> str | None:
    """The sensor check: the record's positions against the grid of the method's ``quantum`` where it rounds its
    model to one, else of the configured ``[sensor]`` step (the twins, the noise floor and the controller check
    read it whatever the method)."""
    quantum = float(gains.get("quantum") or 0.0) or float(config.sensor.step)
    position = np.asarray(log.position, dtype=float)
    ppr = config.sensor.encoder_ppr if quantum == float(config.sensor.step) else 0
    memory = getattr(log, "in_memory", False)         # not read through [log]: its position_scale was not applied
    return (grid_mismatch(position[np.isfinite(position)], quantum, config.sensor.noise_std,
                          position_scale=1.0 if memory else config.log.position_scale, encoder_ppr=ppr,
                          in_memory=memory) if quantum > 0 else None)


#: A record whose position spans fewer sensor steps than this is named (its quantization is more than about 3 % of the
#: motion's rms): a review's 0.02 rad motion on 1000 and 4096 counts (4 and 18 steps) left every method hundreds of %
#: off, said only by the excitation and interval warnings; the zoo's smallest motion spans 43 steps (seeds 1, 2, 5).
MIN_SPAN_STEPS = 30


def _span_warning(log: Log, config: Config) -> str | None:
    """The motion against the sensor's step: a warning where the position spans fewer than :data:`MIN_SPAN_STEPS`."""
    q = float(config.sensor.step or 0.0)
    x = np.asarray(log.position, dtype=float)
    x = x[np.isfinite(x)]
    if not q > 0 or x.size < 2:
        return None
    steps = float(np.ptp(x)) / q
    if steps >= MIN_SPAN_STEPS:
        return None
    return (f"the position spans only {steps:.3g} steps of the sensor ({float(np.ptp(x)):.4g} with a step of {q:.4g}): "
            "its quantization is a large part of the motion, the derivatives and regressions see mostly the rounding, "
            "and the estimates can be far off whatever their std; move the axis over more counts (a larger reference "
            f"amplitude, at least {MIN_SPAN_STEPS} steps) or use a finer sensor")


#: A position step this many times the record's usual largest one (its 99.9th percentile, or one sensor count),
#: out in one sample and back in the next, is an encoder glitch (:func:`_spike_warning`).
SPIKE_RATIO = 10.0


def _spike_warning(log: Log, config: Config) -> str | None:
    """Single-sample glitches of the position that ``[faults] spike`` does not catch: a step out, beyond
    :data:`SPIKE_RATIO` times the record's usual largest step, and one back of the other sign that returns to within
    half of it (three 0.5 rad glitches biased beta by 4.4 %, with warnings of a controller mismatch, a missing term
    and drift, none of them naming the glitches); a warning with a ``spike`` threshold that catches them."""
    x = np.asarray(log.position, dtype=float)
    d = np.diff(x)
    a = np.abs(d)
    finite = a[np.isfinite(a)]
    if finite.size < 10:
        return None
    count = finite[finite > 0]
    usual = max(float(np.quantile(finite, 0.999)), float(count.min()) if count.size else 0.0)
    if not usual > 0:
        return None
    out, back = d[:-1], d[1:]
    with np.errstate(invalid="ignore"):
        glitch = ((np.abs(out) > SPIKE_RATIO * usual) & (np.abs(back) > SPIKE_RATIO * usual)
                  & (np.sign(out) != np.sign(back)) & (np.abs(out + back) <= 0.5 * np.minimum(np.abs(out), np.abs(back))))
    rows = np.flatnonzero(glitch) + 1
    if not rows.size:
        return None
    jumps = np.abs(d[rows - 1])
    spike = float(getattr(getattr(config, "faults", None), "spike", 0.0) or 0.0)
    if spike and spike < float(jumps.min()):
        return None                     # the guard treats each as a dropout
    others = np.ones(a.size, dtype=bool)
    others[rows - 1] = others[rows] = False
    largest = float(np.nanmax(a[others])) if others.any() else usual
    # three times the largest other step, below the smallest glitch (else between them, geometrically)
    threshold = 3.0 * largest if 3.0 * largest < float(jumps.min()) else math.sqrt(largest * float(jumps.min()))
    threshold = float(f"{threshold:.2g}")
    times = [f"{float(log.t[k]):.6g}" for k in rows[:5]]
    when = (", ".join(times[:-1]) + " and " + times[-1] if len(times) > 1 else times[0]) + \
        (", ..." if rows.size > 5 else "")
    return (f"the position jumps out and back in one sample {rows.size} times (t = {when} s; by up to "
            f"{float(jumps.max()):.3g}, where the record's largest other step is {largest:.3g}): encoder glitches, "
            f"which every method reads as motion; set [faults] spike = {threshold:g} to treat them as dropouts "
            "(docs/hardening.md)" if rows.size > 1 else
            f"the position jumps out and back in one sample at t = {when} s (by {float(jumps.max()):.3g}, where the "
            f"record's largest other step is {largest:.3g}): an encoder glitch, which every method reads as motion; "
            f"set [faults] spike = {threshold:g} to treat it as a dropout (docs/hardening.md)")


#: A log whose sample time is this many times the configuration's stated controller period or more is named.
DECIMATED_RATIO = 1.5


def _rate_warning(log: Log, config: Config) -> str | None:
    """The log's sample time against ``[simulation] sample_time`` where the configuration states it (the controller's
    and the identifier's period): a log recorded slower than the loop runs (decimated, 1 kHz loop logged at 500 Hz)
    holds commands that changed between its samples, while every method, the batch LS's model loop and the twins hold
    each logged command over a log sample; a warning where the log's step is :data:`DECIMATED_RATIO` times it or
    more."""
    sim = (getattr(config, "raw", None) or {}).get("simulation") or {}
    if "sample_time" not in sim or getattr(log, "simulated", False):
        return None
    h, hc = float(log.sample_time), float(config.simulation.sample_time)
    if not (hc > 0 and h >= DECIMATED_RATIO * hc):
        return None
    k = h / hc
    what = f"{round(k)} times" if abs(k - round(k)) < 1e-3 * k else f"{k:.3g} times"
    return (f"the log's sample time {h:.6g} s ({1.0 / h:.4g} Hz) is {what} the configuration's [simulation] "
            f"sample_time {hc:.6g} s, the controller's period: a log decimated against the loop's rate holds commands "
            "that changed between its samples, while every method (and the simulated twins that give the std) holds "
            "each logged command over a log sample, so the estimates carry a bias their std does not include (a "
            "review's stage and Duffing flexure, 1 kHz loops logged at 500 Hz: damping 0.44-0.50 % off at 8-18 std and 1.1 % at "
            "2.6-8.4 std); log every controller sample, or set "
            "[simulation] sample_time to the log's if the loop runs at that rate")


def _record_checks(log: Log, config: Config, gains: dict, settings: dict) -> list:
    """The record against the configuration, whatever the method: the sensor's grid, the reference velocity and
    the controller (:func:`servoid.consistency.log_checks`); their numbers go to ``settings["record_checks"]``."""
    warnings = [w for w in (_grid_warning(log, config, gains),) if w]
    if uncertainty_mode(config, "proposed") == "none":
        # "none": no assessment and no warnings beyond the sensor's (the simulated twins' quiet runs)
        return warnings
    found, settings["record_checks"] = checks_memo(log, config, log_checks)
    span, rate, spikes = _span_warning(log, config), _rate_warning(log, config), _spike_warning(log, config)
    return warnings + [w for w in (span, rate, spikes) if w] + found


def _batch_corrected(log: Log, config: Config, cfg: BatchLSConfig):
    """Model-corrected instrumental variables (:mod:`servoid.estimators.instrumental`), started from the plain
    batch LS (or ``theta0`` when the model's loop diverges with it).  Returns the result and a note for the
    settings: the start, the iterations, the cut-off, and a warning when the iteration did not settle or the
    plain batch LS had to stand in."""
    h = log.sample_time
    plain = batch_least_squares(log.position, log.input, h, config.plant.phi, **cfg.kwargs())
    cutoff = corrected_cutoff_hz(config, cfg, h)
    friction = corrected_friction_cutoff_hz(config, cfg, h)
    if config.controller.reference_velocity and log.reference_velocity is None:
        return plain, {"start": None, "cutoff_hz": cutoff, "fallback": "lowpass",
                       "warning": "the model-corrected batch LS replays the record's loop, whose controller uses the "
                                  "reference velocity (controller.reference_velocity = true), but the log has no "
                                  "reference_velocity column; the plain low-pass batch LS is reported, whose filter "
                                  "and noise bias it: add the column, or set [identifier.batch-ls] derivatives = "
                                  "'lowpass' to silence this"}
    skip = max(cfg.skip_start, cfg.skip_end, int(np.ceil(1.0 / (cutoff * h))))
    trajectory = lambda th: model_trajectory(log, config, th)  # noqa: E731
    # the input terms on the input as the operator sees it, where the loop's command jumps at the encoder's counts
    lowpass_input = corrected_input_lowpass(config, cfg)
    tried = []
    for name, start in (("the plain batch LS", np.asarray(plain.theta, dtype=float)),
                        ("theta0", np.array(config.theta0(), dtype=float))):
        if not np.all(np.isfinite(start)):
            continue
        try:
            res, info = model_corrected_iv(log.position, log.input, h, config.plant.phi, trajectory, start,
                                           cutoff_hz=cutoff, friction_cutoff_hz=friction, order=cfg.order,
                                           iterations=cfg.iterations, skip=skip, input_lowpass=lowpass_input)
        except ServoidError as exc:
            tried.append(f"from {name}: {exc}")
            continue
        if not np.isfinite(info.step_percent) and np.array_equal(np.asarray(res.theta, dtype=float), start):
            # no solve was kept: the model's loop diverged (or its instruments failed) with the first solve's
            # estimate, and the result is the start itself (theta0 is no estimate, and its std would be false)
            tried.append(f"from {name}: the model's loop diverged with the first solve's estimate, so the "
                         "iteration never left its start")
            continue
        tolerance = float(getattr(config.identifier, "tolerance", 1.0))
        settle = FIRST_PASS_SETTLE * tolerance
        through, start_theta, second = None, list(info.start), None
        if cfg.quantum > 0:
            # the second pass: the model's loop closed through the sensor (kept when its steps are within the
            # tolerance and it fits no worse)
            second, info2, through = refine_through_sensor(
                log.position, log.input, h, config.plant.phi,
                lambda th: model_trajectory(log, config, th, quantum=cfg.quantum), res,
                settle_percent=SECOND_PASS_SETTLE * tolerance,
                cutoff_hz=cutoff, friction_cutoff_hz=friction, order=cfg.order, iterations=cfg.iterations, skip=skip,
                input_lowpass=lowpass_input)
            if second is not None:
                res, info = second, info2
        delay = _input_delay_check(log, config, res, cutoff, friction, cfg.order, skip, lowpass_input)
        note = {"start": name, "start_theta": start_theta, "iterations": info.iterations,
                "last_step_percent": info.step_percent if np.isfinite(info.step_percent) else None, "cutoff_hz": cutoff,
                "friction_cutoff_hz": info.friction_cutoff_hz, "skip": skip, "through_sensor": through,
                "input": "lowpass" if lowpass_input else "raw", "input_delay": delay}
        averaged = (through or {}).get("averaged") if second is not None else None
        if not info.step_percent <= settle and averaged:
            note["warning"] = (f"the model-corrected batch LS's pass through the sensor had not settled after "
                               f"{info.iterations} iterations; the mean of its last {averaged['iterates']} iterates is "
                               f"reported, and they jitter by {info.step_percent:.3g} % about it: its estimates are "
                               "uncertain by about that much (its std counts it); a longer or richer record narrows it")
        elif not info.step_percent <= settle:
            note["warning"] = (f"the model-corrected batch LS had not settled after {info.iterations} iterations "
                               f"(last step {info.step_percent:.3g} %): its estimates are uncertain by about that much; "
                               "check the model's terms and loop against the record, or use a longer or richer record "
                               "(its steps level off rather than converge: more iterations move the estimates by about "
                               "as much again)")
        elif through and not through.get("kept") and str(through.get("reason", "")).startswith("had not settled"):
            note["warning"] = (f"the model-corrected batch LS's pass through the sensor {through['reason']}, so its "
                               "first pass is reported, whose model's loop reads the exact position instead of the "
                               "sensor's: where the PD law acts on the quantized position (most of all where it "
                               "differentiates it) that pass may be biased beyond its std; use a longer or richer "
                               "record")
        return res, note
    why = "; ".join(tried) or "no finite start"
    return plain, {"start": None, "cutoff_hz": cutoff, "fallback": "lowpass",
                   "warning": f"the model-corrected batch LS could not run ({why}); the plain low-pass batch LS is "
                              "reported, whose filter and noise bias it"}


#: Delays of the input column tried by the input-delay check (samples between the logged command and the plant's
#: input); another delay is named where its relative residual is INPUT_DELAY_RATIO times smaller than the configured
#: one's (a model error the delay explains), or the rows' squared residuals are smaller by INPUT_DELAY_Z standard
#: errors (the rows' correlation counted: a noisy record).  The review's joint with a one-sample delay: 0.457 % at 0,
#: 0.246 % at 1 (1.86 times); its records without a delay, and the zoo's, fit best at 0.
INPUT_DELAYS = (0, 1, 2, 3)
INPUT_DELAY_RATIO = 1.5
INPUT_DELAY_Z = 5.0
#: Below INPUT_DELAY_Z, from this many standard errors on, the delay is named as possible where it moves an estimate by
#: more than INPUT_DELAY_MOVES of its std (the regression's): a review's pendulum with a one-sample delay at 1 kHz fit
#: 0.638 % at 1 against 0.735 % at 0 (3.4 standard errors), and its estimates were 3-14 std off with no warning.
INPUT_DELAY_WEAK_Z = 3.0
INPUT_DELAY_MOVES = 2.0
#: No delay is named where even the best delay leaves more than this share (%) of the acceleration unexplained: the
#: regression then fits nothing, and which delay fits least badly says nothing of the drive (a review's 4-count motion:
#: 1440-8820 % at every delay; a model started with its gain at 0: 52.6 against 55 %).
INPUT_DELAY_FIT_PERCENT = 10.0


def _input_delay_check(log: Log, config: Config, res, cutoff, friction, order, skip, lowpass_input) -> dict | None:
    """The model-corrected regression at the estimate with the input column delayed by each of
    :data:`INPUT_DELAYS` samples (:func:`~servoid.estimators.instrumental.input_delay_residuals`, one model loop and
    one solve each); ``warning`` where one fits clearly better (:data:`INPUT_DELAY_RATIO`, :data:`INPUT_DELAY_Z`) than the configured
    ``[log] input_delay``.  None for the twins' quiet runs, or where the model's loop diverges."""
    if uncertainty_mode(config, "batch-ls") == "none":
        return None
    theta = np.asarray(res.theta, dtype=float)
    m = model_trajectory(log, config, theta)
    if m is None:
        return None
    d = int(getattr(log, "input_delay", 0) or 0)
    delays = sorted(set(INPUT_DELAYS) | {d})
    try:
        fit = input_delay_residuals(log.position, log.input, log.sample_time, config.plant.phi, m, theta,
                                    [D - d for D in delays], cutoff_hz=cutoff, friction_cutoff_hz=friction,
                                    order=order, skip=skip, input_lowpass=lowpass_input)
    except ServoidError:
        return None
    by = {D: float(fit[D - d].relative_error_percent) for D in delays}
    best = min(by, key=by.get)
    out = {"configured": d, "best": best, "relative_residual_percent": {str(k): v for k, v in by.items()}}
    # a best delay at the end of the range is a drive's only where the fit turns there: a residual that falls on
    # beyond it has no minimum among the delays tried (a 250 Hz joint on a differenced 4804-count encoder, no delay:
    # 5.79, 5.29, 4.84, 4.50 % at 0-3, 4.29 at 4, its minimum at 5; "set [log] input_delay = 3" took a from 0.56 to 61 %)
    falling = None
    if best == max(delays) and best != d:
        try:
            nxt = input_delay_residuals(log.position, log.input, log.sample_time, config.plant.phi, m, theta,
                                        [best + 1 - d], cutoff_hz=cutoff, friction_cutoff_hz=friction, order=order,
                                        skip=skip, input_lowpass=lowpass_input)[best + 1 - d]
            after = float(nxt.relative_error_percent)
        except ServoidError:
            after = math.nan
        out["beyond"] = {str(best + 1): after}
        falling = after if after < by[best] else None
    if best != d and not by[best] <= INPUT_DELAY_FIT_PERCENT:
        out["not_judged"] = (f"the best delay leaves {by[best]:.3g} % of the acceleration (more than "
                             f"{INPUT_DELAY_FIT_PERCENT:g} %): the regression fits no delay")
    elif best != d:
        # the rows' squared residuals, configured minus best: their mean over its standard error, the rows'
        # correlation counted (a residual correlated over tau samples has N / tau independent rows)
        e = np.asarray(fit[d - d].residual, dtype=float) ** 2 - np.asarray(fit[best - d].residual, dtype=float) ** 2
        tau = correlation_time(e)
        z = float(np.mean(e) / (np.std(e) * math.sqrt(tau / e.size))) if np.std(e) > 0 else math.inf
        out["z"] = z
        if falling is not None and (z > INPUT_DELAY_Z or INPUT_DELAY_RATIO * by[best] < by[d]):
            out["warning"] = (f"the model-corrected regression fits the record best with the logged input delayed by "
                              f"{best} samples, the longest delay this check tries, and better still by {best + 1} ("
                              + ", ".join(f"{k}: {v:.3g} %" for k, v in by.items())
                              + f", {best + 1}: {falling:.3g} %; {z:.3g} standard errors between {d} and {best}): its "
                              "residual has no minimum among the delays tried, so no delay is named; "
                              f"either the drive applies each command more than {best} samples after logging it (its "
                              "documentation or a logged step of the command shows how many: set [log] input_delay to "
                              "that), or the residual is not a delay's (the input's noise through a PD law on a "
                              "differenced encoder, a missing term): do not set [log] input_delay = "
                              f"{best} from this alone (docs/configuration.md)")
        elif falling is not None:
            out["not_judged"] = (f"the residual falls on beyond the delays tried ({best + 1}: {falling:.3g} %): no "
                                 "minimum to name")
        elif z > INPUT_DELAY_Z or INPUT_DELAY_RATIO * by[best] < by[d]:
            out["warning"] = (f"the record's acceleration follows the logged input {best} sample(s) later: the model-"
                              f"corrected regression leaves {by[best]:.3g} % with the input delayed by {best} against "
                              f"{by[d]:.3g} % with [log] input_delay = {d} ("
                              + ", ".join(f"{k}: {v:.3g} %" for k, v in by.items())
                              + f"; {z:.3g} standard errors apart); the drive applies each command {best} sample(s) "
                              f"after logging it: set [log] input_delay = {best} (the estimates are biased until "
                              "then; docs/configuration.md)")
        elif z > INPUT_DELAY_WEAK_Z:
            moved = _moved_by_delay(fit[d - d], fit[best - d], config.plant.parameters)
            out["moved"] = {n: {"percent": pc, "std": m} for n, pc, m in moved}
            big = [(n, pc, m) for n, pc, m in moved if abs(m) > INPUT_DELAY_MOVES]
            if big:
                out["warning"] = (
                    f"the logged input may reach the plant {best} sample(s) later: the model-corrected regression "
                    f"leaves {by[best]:.3g} % with the input delayed by {best} against {by[d]:.3g} % with [log] "
                    f"input_delay = {d} ({z:.3g} standard errors apart, not enough to tell), and with the delay "
                    + ", ".join(f"{n} moves by {pc:+.3g} % ({m:+.3g} std of the regression)" for n, pc, m in big)
                    + f": the std does not count that; if the drive applies each command {best} sample(s) after "
                    f"logging it (a command computed from the sample it is logged with, applied at the next), set "
                    f"[log] input_delay = {best} (docs/configuration.md)")
    return out


def _moved_by_delay(configured, delayed_fit, names) -> list:
    """``[(parameter, shift %, shift / std)]``: how far each estimate of the delayed input's regression lies from the
    configured one's, relative to it and in the configured regression's std."""
    th0, th1 = np.asarray(configured.theta, dtype=float), np.asarray(delayed_fit.theta, dtype=float)
    sd = np.asarray(configured.std, dtype=float)
    out = []
    for n, a, b, s in zip(names, th0, th1, sd):
        pc = float(100.0 * (b - a) / abs(a)) if a != 0 else math.inf
        out.append((str(n), pc, float((b - a) / s) if s > 0 else math.inf))
    return out


def _batch_on_source(log: Log, config: Config, cfg: BatchLSConfig):
    """Off-line LS of the derivative source's acceleration on ``phi(x, v, u)`` at the instant it refers to."""
    vel, acc = derivatives_for(log, config)
    d = 0 if config.identifier.differentiator.kind == "exact" else delay_samples(config, log.sample_time,
                                                                                   method="batch-ls")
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


def recorded_reference(config: Config, log: Log, samples: int | None = None) -> Config:
    """``config`` with the log's reference as its ``[reference]`` where it has none: the defaults that the reference
    places (rls's and kalman's state-variable filter, the prior's unit scale; ``servoid.estimators.defaults``) then
    come from the sines the drive was driven with, as for a configuration that names them.  A log's reference is the
    drive's command, known before the identifier sees the plant's response; its sines are its spectral lines
    (:func:`servoid.control.reference.spectral_lines`; none in a step, a ramp or a recorded trajectory, which keep
    the fixed defaults).  ``samples``: the first ones only (a resumed run: those of the record it started on, so that
    its defaults are the start's).  Only the defaults read it: the identification reads the log's own columns.
    """
    if config.reference is not None or log.reference is None:
        return config
    m = len(log) if samples is None else max(0, min(int(samples), len(log)))
    return dataclasses.replace(config, reference=SampledReference(log.t[:m], log.reference[:m]))


def _with_reference_settings(res: Identification, config: Config) -> Identification:
    """``res`` with ``settings["reference"]``: the logged reference's sines that placed the defaults
    (:func:`recorded_reference`), or that it has none (the fixed defaults)."""
    lines = config.reference.lines()
    res.settings["reference"] = {"from": "log", "sines": None if lines is None else
                                 {"amplitudes": [float(a) for a in lines[0]],
                                  "frequencies": [float(w) for w in lines[1]]}}
    return res


def _method_of(config: Config, method: str | None) -> str:
    """``method``, or ``[identifier] method`` where it is None; refused when it is not registered (an empty string
    ran the configured method without a word)."""
    method = config.identifier.method if method is None else method
    if method not in REGISTRY:
        raise ServoidError(f"method {method!r} is unknown{did_you_mean(method, REGISTRY)}; use one of {list(REGISTRY)}")
    return method


def identify_streaming(log: Log, config: Config, method: str | None = None, *, checkpoint=None,
                       checkpoint_every: int = 0, resume=None) -> Identification:
    """:func:`identify`, one sample at a time, with periodic checkpoints and resumption.

    Bit-identical to :func:`identify`; ``checkpoint`` is written every ``checkpoint_every``
    samples (and at the end), atomically; ``resume`` continues from a checkpoint of the same
    configuration and method.
    """
    method = _method_of(config, method)
    if method == "batch-ls":
        raise ServoidError("checkpoints are for on-line methods; batch-ls sees the whole record at once")
    # a resumed run's defaults from the reference of the record it started on (that of its weights)
    derived = recorded_reference(config, log, None if resume is None else checkpoint_weights_samples(resume))
    if derived is not config:
        return _with_reference_settings(identify_streaming(log, derived, method, checkpoint=checkpoint,
                                                           checkpoint_every=checkpoint_every, resume=resume), derived)
    kept = checkpoint_weights(resume) if resume is not None and applies(config, method) else {}
    if kept:
        # a resumed run keeps the weights its start chose on its own record (this record may be longer)
        res = identify_streaming(log, with_weights(config, method, kept), method, checkpoint=checkpoint,
                                 checkpoint_every=checkpoint_every, resume=resume)
        res.settings["weight_choice"] = {"from_checkpoint": str(resume), "weights": kept}
        chosen_on = checkpoint_weights_samples(resume)
        res.settings["weight_choice"]["chosen_on_samples"] = chosen_on
        if chosen_on is None or chosen_on < len(log):
            # the weights were chosen on a shorter record (a log that has grown since): "the estimates are those of
            # an uninterrupted run" held only for a run with these weights (a review's stage: chosen on 2000 samples,
            # half the bandwidth; on the whole 12001, the rule's)
            on = f"the first {chosen_on} samples" if chosen_on is not None else "a record the checkpoint does not name"
            res.warnings = [w.replace(
                "the estimates are those of an uninterrupted run,",
                f"the estimates are those of an uninterrupted run with the output-error weights chosen on {on} (the "
                f"record the run started on; an uninterrupted run of these {len(log)} samples chooses its own, "
                f"settings.weight_choice, and may give other estimates),") for w in res.warnings]
        return res
    chosen = _with_chosen_weights(log, config, method, lambda c: identify_streaming(
        log, c, method, checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume))
    if chosen is not None:
        return chosen
    with _diverged_with_hint(config):
        run = stream(log, config, method, checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume)
    online, est, hist, start = run.online, run.estimator, run.history, run.start
    n, active, phi = len(log), hist.active, hist.extras["phi"]
    if start == 0 and not active.any():
        msg = _never_started(est, log, method, config)
        if "state-variable filter" not in msg and "refused" not in msg and not getattr(est, "diverged", ""):
            msg = (f"the identifier never started: the record ({_span(log)}) is shorter than the differentiator's "
                   "warm-up, or every sample was skipped as faulty; use a longer record or check [faults]" + _CLOCK_HINT)
        raise ServoidError(msg)
    truth = config.truth_at(float(log.t[-1]))
    truth = None if truth is None else np.array(truth)
    final = est.theta.copy()
    physical = (config.physical.to_physical(final, config.plant.parameters, config.plant.phi)
                if config.physical else None)
    settings = {"config": config.source, "differentiator": dataclasses.asdict(est.source_config),
                "gains": _gains_used(config, method, log.sample_time, est),
                "sample_time": log.sample_time, "samples": n, "resumed_at": start, "streaming": True,
                "runs_as": est.method, "faults": dict(online.counts), "fault_events": list(online.events)}
    if log.filled:
        settings["log_filled"] = log.filled
    warnings = _start_warnings(config, method, est.diverged)
    warnings += [w for w in (log.filled_message(),) if w]
    warnings += [w for w in (est.refusal_warning(n),) if w]
    settings["refused_updates"] = int(est.info.refused) if est.info is not None else 0
    warnings += _record_checks(log, config, settings["gains"], settings)
    if est.change is not None:
        settings["change"] = est.change.summary(float(log.t[0]))
        if est.change.count:
            warnings.append(est.change.message(float(log.t[0])))
    if active.any():
        ex = excitation(phi, active, log.sample_time, config.plant.parameters, theta=est.theta)
        settings["excitation_lambda_min"] = ex.worst
        if not ex.passed:
            warnings.append(ex.message())
    if online.stopped:
        warnings.append(online.stopped)
    if run.sample_time != log.sample_time:
        settings["resumed_sample_time"] = run.sample_time
    if start > 0:
        # the checkpoint holds the identifier's state, not the record's history before it (that would grow with
        # the log): the estimates are an uninterrupted run's, the record-based diagnostics see the resumed part only
        # after the comma that the kept weights' rewording (above) replaces: inside it, the rewording was lost
        at = (f" at the checkpoint's sample time {run.sample_time!r} s (its record's mean step; this record's is "
              f"{log.sample_time!r} s)," if run.sample_time != log.sample_time else "")
        warnings.append(f"resumed at sample {start} of {n}: the estimates are those of an uninterrupted run,{at} but the "
                        f"assessment (the drift, the excitation and the residual tests, and the std unless it comes "
                        f"from the simulated twins) sees samples {start}-{n - 1} only; run without --resume for "
                        "the assessment of the whole record")
    counts = {k: v for k, v in online.counts.items() if v}
    if counts:
        warnings.append("data faults handled: " + ", ".join(f"{k} {v}" for k, v in counts.items())
                        + (f"; {len(online.events)} event(s): " + "; ".join(online.events[:3]) if online.events else ""))
    a = assess(hist, log, config, method, theta=final, rate=est.info.rate if est.info is not None else 0.0,
               identify=identify)
    settings["assessment"] = a.details
    return Identification(method, est.label, config.plant.parameters, final, est.theta0.copy(), truth, log.t, hist,
                          settings, std=a.std, warnings=warnings + a.warnings, physical=physical,
                          physical_std=_physical_std(config, final, a.std, a.covariance))
