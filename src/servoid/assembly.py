"""From a configuration to the working parts: the method's gains, its estimator, the derivative source.

Everything here reads the registries (:mod:`servoid.estimators.registry`,
:mod:`servoid.derivatives.registry`) and the derived defaults
(:mod:`servoid.estimators.defaults`); :mod:`servoid.identification` runs the parts over a record,
:mod:`servoid.assessment` reuses them for its noise gains.  :class:`OnlineIdentifier` is the
derivative source and the estimator together, one sample at a time.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .config import Config, check_config
from .errors import ConfigError, ServoidError
from .estimators import defaults
from .estimators._validate import check_gain_keys
from .estimators.base import OnlineEstimator
from .estimators.observer import VelocityObserver, observer_defaults
from .estimators.regression import FilterConfig
from .estimators.registry import METHODS as REGISTRY, change_methods, online_methods
from .estimators.rescale import ScaleProbe
from .record import Log, sample_time_tolerance
from .validators import is_real, positive, sample_floats, sample_values

__all__ = ["AUTO_SOURCE", "has_friction", "resolve_method", "source_config", "CENTRED_VELOCITY_WINDOW", "method_gains", "derived_defaults", "loop_scales", "corrected_cutoff_hz", "corrected_friction_cutoff_hz", "corrected_input_lowpass", "scale_free_weights", "build_estimator", "delay_samples",
           "derivatives_for", "inputs_for", "OnlineIdentifier", "source_use", "VELOCITY_ONLY"]


#: ``[identifier.differentiator] kind`` that lets the method choose its own derivative source.
AUTO_SOURCE = "auto"


#: The velocity source of the plant-regression methods' friction terms with ``kind = "auto"``: a centred
#: Jacobi differentiator (``alpha = beta = 2``, ``N = 2``) of this window, the regression run half a window
#: behind so that the friction is evaluated where the velocity refers to.  Chosen on zoo seed 1 (windows
#: 0.05-0.2 s, N = 0, 2, 4); on seed 2, rls 48.7 -> 74.4 % of the attainable plants (``docs/zoo.md``).
CENTRED_VELOCITY_WINDOW = 0.1
CENTRED_VELOCITY_N = 2


def has_friction(regressor) -> bool:
    """Whether a term is a nonlinear function of the velocity (friction): the terms a state-variable filter
    cannot produce from the position."""
    return any(t.signal == 1 and not (t.func == 0 and t.power == 1) for t in regressor.terms)


def resolve_method(config: Config, method: str, sample_time: float | None = None) -> tuple[Config, str]:
    """The configuration and method that actually run ``method`` on ``config``.

    With the derivative source ``kind = "auto"`` (the default):

    * ``proposed`` runs as ``proposed-corrected``: the published update and estimation system on centred
      Jacobi derivatives corrected by a shadow estimation system (:mod:`servoid.estimators.corrected`),
      with ``[identifier.proposed]``'s gains, the differentiator's ``window`` and any
      ``[identifier.proposed-corrected]`` settings on top.  Zoo test seed: 23 -> 77 % of the attainable
      plants (``docs/zoo.md``).
    * the on-line least-squares plant-regression methods (rls, kalman) on a model with friction terms
      evaluate them at a model-based observer's velocity (``velocity = "observer"`` in their gains,
      :mod:`servoid.estimators.observer`; zoo test seed: rls 74.4 -> see ``docs/zoo.md``).  With
      ``velocity = "source"`` (or ``filter = "none"``) they read a centred Jacobi velocity instead
      (:data:`CENTRED_VELOCITY_WINDOW`, delay half the window, whole samples of ``sample_time``), their
      regression delayed to match.  Without friction terms they keep the algebraic source (which their
      state-variable filter does not read).  The gradient methods keep the algebraic source (on zoo seed 1
      the centred velocity did not help the gradient one).

    Every other case is returned unchanged.
    """
    if config.identifier.differentiator.kind != AUTO_SOURCE:
        return config, method
    entry = REGISTRY.get(method)
    least_squares = entry is not None and entry.regression and entry.online and entry.relative_p0
    if least_squares and has_friction(config.plant.phi):
        own = config.identifier.gains.get(method, {})
        if own.get("velocity", "observer") == "observer" and own.get("filter", "svf") == "svf":
            # the friction terms on the model observer's velocity (servoid.estimators.observer); the derivative
            # source is not read
            gains = dict(config.identifier.gains)
            gains[method] = {"velocity": "observer", **own}
            return dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, gains=gains)), method
        h = sample_time or 1e-3
        half = max(int(round(CENTRED_VELOCITY_WINDOW / (2.0 * h))), 3)
        source = dataclasses.replace(config.identifier.differentiator, kind="jacobi", window=2 * half * h,
                                     alpha=2.0, beta=2.0, N=CENTRED_VELOCITY_N, delay=half * h)
        return dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, differentiator=source)), \
            method
    if method != "proposed":
        return config, method
    gains = dict(config.identifier.gains)
    own = gains.get("proposed", {})
    check_gain_keys("identifier.proposed", own, REGISTRY["proposed"].config)
    window = config.identifier.differentiator.window
    # no window given: the corrected source's own default (it rounds any window to whole samples itself)
    sec = {**({} if window is None else {"window": window}), **own, **gains.get("proposed-corrected", {})}
    gains["proposed-corrected"] = sec
    return dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, gains=gains)), \
        "proposed-corrected"


def source_config(config: Config, method: str, sample_time: float | None = None):
    """The ``[identifier.differentiator]`` that ``method`` actually reads on ``config`` (:func:`resolve_method`)."""
    return resolve_method(config, method, sample_time)[0].identifier.differentiator


def method_gains(config: Config, method: str, sample_time: float | None = None):
    """The gains' dataclass of ``method`` as it runs (:func:`resolve_method`): ``[identifier.<method>]`` plus
    the derived defaults."""
    config, method = resolve_method(config, method)
    cls = REGISTRY[method].config
    sec = dict(config.identifier.gains.get(method, {}))
    check_gain_keys(f"identifier.{method}", sec, cls)
    allowed = {f.name for f in dataclasses.fields(cls)}
    if REGISTRY[method].output_error_weights and not ({"mu1", "mu2", "mu3"} & set(sec)):
        sec.update(scale_free_weights(config))
    # derived where the configuration does not set a gain (observer_bandwidth: also where it sets 0, "derived")
    sec.update({k: v for k, v in derived_defaults(config, method, sample_time).items()
                if k in allowed and (k not in sec or (k == "observer_bandwidth" and sec[k] == 0))})
    return cls(**sec)


def derived_defaults(config: Config, method: str, sample_time: float | None = None) -> dict:
    """The gains a method gets when the configuration does not set them (``docs/zoo.md``).

    Derived from what the identifier knows before the run (``servoid.estimators.defaults``): a
    relative initial covariance ``P0 = 1e4 diag(theta0^2)`` for every least-squares-type method,
    for any number of parameters, times the unit scale :func:`prior_scale` (for kalman its ``R`` divided by it); the ``[sensor]`` section's step as ``quantum`` for ``proposed-corrected``
    (``proposed`` on the default source: its shadow's position is rounded to it) and ``batch-ls`` (its
    model's loop is closed through a sensor of that step); for ``rls`` and ``kalman`` the state-variable
    filter ``r1 = 2 w_f``, ``r2 = w_f^2`` with ``w_f`` three times the reference's highest frequency (when
    neither is given and the reference's sines are known), the friction observer's bandwidth, twice the
    loop's; for ``proposed-filtered`` its filter at five times the loop's natural frequency
    (:func:`~servoid.estimators.defaults.filtered_filter`) and ``P0 = 1e2 diag(theta0^2)``; and an estimation
    system's RK4 substeps from ``theta0``
    (:func:`~servoid.estimators.defaults.estimation_substeps`, when the sample time is known).  (The batch LS's
    model-corrected cut-off, a multiple of the loop's bandwidth, is :func:`corrected_cutoff_hz`.)
    """
    out = {}
    own = config.identifier.gains.get(method, {})
    entry = REGISTRY[method]
    if entry.online and entry.regression and entry.relative_p0 and not ({"r1", "r2"} & set(own)):
        # rls, kalman: the state-variable filter's double pole at 3 times the reference's highest frequency
        # (neither r1 nor r2 given, the reference's frequencies known)
        out.update(defaults.state_variable_filter(config.reference))
    if own.get("velocity") == "observer":
        # the friction velocity observer: twice the loop's bandwidth
        w = defaults.loop_bandwidth(config.plant.phi, config.theta0(), config.controller.kp, config.controller.kd)
        out.update(observer_defaults(w, float(own.get("r2", out.get("r2", FilterConfig.r2)))))
    if method in ("proposed-corrected", "batch-ls"):
        # the model is measured like the plant: the configured sensor's quantization step (0 when none is given)
        out["quantum"] = float(config.sensor.step)
    if method == "proposed-filtered" and not ({"r1", "r2"} & set(own)):
        # its filter at five times the loop's natural frequency (neither r1 nor r2 given, the loop known)
        out.update(defaults.filtered_filter(config.plant.phi, config.theta0(), config.controller.kp,
                                            config.controller.kd, sample_time))
    if REGISTRY[method].relative_p0:
        kappa = defaults.FILTERED_KAPPA_P0 if method == "proposed-filtered" else defaults.KAPPA_P0
        # the prior's weight against the data, free of the position unit: P0 times (Y_NORM / y_ref)^2, or for
        # kalman (whose P0 and Q are relative to theta0) its measurement variance R divided by it
        scale = prior_scale(config)
        if method == "kalman":
            out["P0"] = defaults.relative_covariance(config.theta0(), kappa)
            if "P0" not in own and "Q" not in own:
                # only beside the relative P0 and Q it balances (a user's P0 or Q keeps the class's R, as before)
                out["R"] = float(entry.config.R) / scale
        else:
            out["P0"] = defaults.relative_covariance(config.theta0(), kappa * scale)
    fields = {f.name: f for f in dataclasses.fields(entry.config)}
    if "substeps" in fields and sample_time is not None:
        # the estimation system's RK4 substeps from theta0's rate bound, at most the gains' default
        out["substeps"] = defaults.estimation_substeps(config.plant.phi, config.theta0(), sample_time,
                                                       fields["substeps"].default)
    return out


def prior_scale(config: Config) -> float:
    """The factor on a relative default ``P0`` that frees its weight from the position unit
    (:func:`servoid.estimators.defaults.prior_scale`)."""
    return defaults.prior_scale(config.plant.phi, config.theta0(), config.controller.kp, config.controller.kd,
                                config.reference)


def loop_scales(config: Config):
    """``(b0, a0)`` of the configured plant as ``theta0`` sees them (:func:`servoid.estimators.defaults.loop_scales`)."""
    return defaults.loop_scales(config.plant.phi, config.theta0())


def corrected_cutoff_hz(config: Config, gains, sample_time: float) -> float:
    """The model-corrected batch LS's low-pass cut-off (Hz): ``gains.cutoff_multiple`` times the loop's fastest
    pole as ``theta0`` and the PD gains see it (:func:`servoid.estimators.defaults.loop_bandwidth`), over
    ``2 pi``, at most ``0.4 / sample_time``; the ``lowpass_hz`` of ``gains`` (30 Hz by default) when the model
    has no input term to derive it from."""
    w = defaults.loop_bandwidth(config.plant.phi, config.theta0(), config.controller.kp, config.controller.kd)
    if w is None:
        return float(min(gains.lowpass_hz or 30.0, 0.4 / sample_time))
    return float(min(gains.cutoff_multiple * w / (2.0 * np.pi), 0.4 / sample_time))


def corrected_friction_cutoff_hz(config: Config, gains, sample_time: float) -> float:
    """The cut-off (Hz) of the friction terms' velocity correction in the model-corrected batch LS:
    ``gains.friction_multiple`` times the loop's fastest pole over ``2 pi`` (0: the model's velocity), at most
    ``0.4 / sample_time``; :func:`corrected_cutoff_hz` (the other terms' velocity) when the model has no input term."""
    w = defaults.loop_bandwidth(config.plant.phi, config.theta0(), config.controller.kp, config.controller.kd)
    if w is None:
        return corrected_cutoff_hz(config, gains, sample_time)
    return float(min(gains.friction_multiple * w / (2.0 * np.pi), 0.4 / sample_time))


def corrected_input_lowpass(config: Config, gains) -> bool:
    """Whether the model-corrected batch LS evaluates the input terms on the input as its derivative operator sees
    it, ``u_m + Z[L0[u - u_m]]`` (:func:`servoid.estimators.instrumental.model_corrected_iv`'s ``input_lowpass``):
    ``gains.input`` "lowpass" or "raw"; "auto" (default) is "lowpass" when the PD law differentiates the encoder
    (``[controller] velocity_source`` "difference" or "difference2": its command jumps by ``kd q / h`` at every
    count), "raw" on the exact velocity (``docs/batch-ls.md``)."""
    mode = getattr(gains, "input", "auto")
    if mode == "auto":
        return config.controller.velocity_source != "state"
    return mode == "lowpass"


def scale_free_weights(config: Config) -> dict:
    """The proposed method's default weights for this configuration
    (:func:`servoid.estimators.defaults.output_error_weights`, ``docs/tuning.md``)."""
    return defaults.output_error_weights(config.plant.phi, config.theta0(), config.controller.kp, config.controller.kd)


def build_estimator(config: Config, sample_time: float, method: str | None = None) -> OnlineEstimator:
    """The configured on-line estimator for a record sampled every ``sample_time`` s (the method as it runs:
    :func:`resolve_method`)."""
    config, method = resolve_method(config, method or config.identifier.method, sample_time)
    entry = REGISTRY.get(method)
    if entry is None or not entry.online:
        raise ConfigError("identifier.method", method, f"use one of {[n for n, m in REGISTRY.items() if m.online]}")
    # only a source the estimator reads is built and checked (source_use): not for an estimator that
    # differentiates the position itself, a state-variable-filtered regression without friction terms, or one whose
    # friction terms read the observer (its velocity refers to the sample itself)
    gains = method_gains(config, method, sample_time)
    use = source_use(entry, gains, config.plant.phi)
    delay = delay_samples(config, sample_time, velocity_only=use == "velocity", method=method) if use else 0
    est = entry.estimator(config.plant.phi, sample_time, gains, config.theta0(),
                          controller=config.controller, initial_state=config.identifier.initial_state,
                          delay_samples=delay)
    est.reads_derivatives = bool(use)
    #: the derivative source the estimator reads (the resolved one: identify and streaming build it from here),
    #: with the window it runs with at this sample time
    est.source_config = config.identifier.differentiator.resolved(sample_time)
    if config.identifier.change.enabled:
        if est.info is None:
            raise ConfigError("identifier.change.enabled", True,
                              f"method {method!r} has no information matrix to forget along; use change detection with "
                              f"{', '.join(change_methods())}, or set enabled = false")
        change = config.identifier.change
        probe = None
        if est.rescale_on_change:
            p0_scale = prior_scale(config)
            probe = ScaleProbe(config.plant.phi, sample_time, config.theta0(), kp=config.controller.kp,
                               kd=config.controller.kd, p0_scale=p0_scale)
            if probe.stage.needs_velocity:
                kw = dict(kp=config.controller.kp, kd=config.controller.kd, p0_scale=p0_scale,
                          observer=_probe_observer(config, probe, sample_time))
                if getattr(est, "needs_derivatives", True):
                    # the method's own source gives the probe its velocity
                    probe = ScaleProbe(config.plant.phi, sample_time, config.theta0(), **kw)
                else:
                    # friction terms need a velocity: the probe runs the configured derivative source itself (with
                    # exact derivatives there is none to run: the method keeps the roll-back of the other methods)
                    diff = config.identifier.differentiator.build(sample_time)
                    probe = None if diff is None else ScaleProbe(config.plant.phi, sample_time, config.theta0(),
                                                                 differentiator=diff, **kw)
        if change.settle is None:
            # the roll-back waits out the regression's memory: the filter's (the probe's when it re-seeds), plus
            # the derivative source's when that regression reads derivatives
            reads = (probe is not None and probe.stage.needs_velocity) or (
                getattr(est, "needs_derivatives", True) and est.reads_derivatives)
            source = config.identifier.differentiator.build(sample_time) if reads else None
            memory = 0.0 if source is None else source.memory * sample_time      # exact derivatives: none
            if probe is not None:
                settle = probe.settling_time + (memory if probe.stage.needs_velocity else 0.0)
            else:
                settle = est.settling_time
                if getattr(est, "needs_derivatives", True) and est.reads_derivatives:
                    settle += memory
            change = dataclasses.replace(change, settle=settle)
        est.watch_changes(change, sample_time)
        if probe is not None:
            est.reseed_with(probe)
    return est


def _probe_observer(config: Config, probe, sample_time: float):
    """The velocity observer of the change probe's detector fit (``[identifier.change] probe_velocity =
    "observer"``): rls's as it runs on ``config`` (its bandwidth and growing memory), the memory starting after the
    probe's filter warm-up; None for "source" (the default), or where rls reads the source's velocity."""
    if config.identifier.change.probe_velocity != "observer":
        return None
    rls = method_gains(config, "rls", sample_time)
    if rls.velocity != "observer" or not rls.observer_bandwidth > 0:
        return None
    return VelocityObserver(config.plant.phi, sample_time, rls.observer_bandwidth, rls.memory_exponent,
                            probe.stage.warmup * sample_time, section="identifier.rls")


#: The methods that read the derivative source's velocity alone, so that a source whose acceleration lags its
#: velocity (``kind = "dirty"``) serves them: the state-variable-filtered plant regressions with friction terms.
VELOCITY_ONLY = ("rls", "kalman", "gradient", "normalized-gradient")


def source_use(entry, gains, regressor) -> str:
    """What an estimator of the registry ``entry`` with ``gains`` reads of the derivative source: ``"both"``
    (velocity and acceleration: the estimation-model methods, a regression with ``filter = "none"``),
    ``"velocity"`` (a state-variable-filtered regression's friction terms, ``velocity = "source"``) or ``""``
    (nothing: an estimator that differentiates the position itself, a filtered regression without friction
    terms or with them on the observer's velocity)."""
    if not entry.needs_derivatives:
        return ""
    if getattr(gains, "filter", None) == "svf":
        if not has_friction(regressor) or getattr(gains, "velocity", "source") == "observer":
            return ""
        return "velocity"
    return "both"


def delay_samples(config: Config, sample_time: float, *, velocity_only: bool = False, method: str | None = None) -> int:
    """The derivative source's delay in whole samples (the estimation-model methods compare at ``t - d``).

    ``velocity_only``: the reader takes the velocity alone (:func:`source_use`), so a source whose acceleration
    lags its velocity (the dirty derivative: ``tau`` and ``2 tau``) is compared at its velocity's delay; a reader of
    both is refused such a source, with the methods and sources that serve it."""
    dcfg = config.identifier.differentiator
    diff = dcfg.build(sample_time)
    if diff is None:
        return 0
    key = "identifier.differentiator." + ("tau" if dcfg.kind == "dirty" else "delay")
    if getattr(diff, "acceleration_delay", diff.delay) != diff.delay and not velocity_only:
        who = f"{method!r}" if method else "this method"
        raise ConfigError("identifier.differentiator.kind", dcfg.kind,
                          f"this source's acceleration lags by {diff.acceleration_delay:g} s, its velocity by "
                          f"{diff.delay:g} s (tau = {dcfg.tau:g} s): one delay line cannot compare both, and {who} "
                          "reads both; use kind = 'auto', 'algebraic' or 'jacobi' here, or keep 'dirty' with a method "
                          f"that reads the velocity alone ({', '.join(VELOCITY_ONLY)} with filter = 'svf' on a model "
                          "with friction terms)")
    d = diff.delay / sample_time
    if abs(d - round(d)) > 1e-6 * max(1.0, d):
        given = dcfg.tau if dcfg.kind == "dirty" else dcfg.delay
        # delay = "minimal" was reported as "delay = 0.031101776349538642", a value the user never wrote
        what = (f"it is {diff.delay:.6g} s here ({d:.4g} samples of {sample_time:g} s, window {dcfg.window:g} s); "
                if isinstance(given, str) else "")
        fix = (f"tau = {max(round(d), 1) * sample_time:g}" if dcfg.kind == "dirty" else
               f"delay = {round(d) * sample_time:g} (s) or delay = 'zero'")
        raise ConfigError(key, given, f"{what}the delay must be a whole number of samples for a delay-consistent "
                                      f"comparison{f' by {method!r}' if method else ''}; use e.g. {fix}")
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


def inputs_for(log: Log, config: Config, est: OnlineEstimator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(velocity, acceleration, reference_velocity)`` of ``log`` as ``est`` reads them: the derivative source's
    (NaN for a method that differentiates the position itself or reads no derivatives: the source is then not run)
    and the reference velocity the controller uses."""
    if getattr(est, "needs_derivatives", True) and getattr(est, "reads_derivatives", True):
        src = getattr(est, "source_config", config.identifier.differentiator)
        vel, acc = derivatives_for(log, dataclasses.replace(config, identifier=dataclasses.replace(
            config.identifier, differentiator=src)))
    else:
        vel = acc = np.full(len(log), np.nan)
    return vel, acc, log.reference_velocity_or_zeros(config.controller.reference_velocity)


class _NoDerivatives:
    """The derivative source of an estimator that differentiates the position itself: NaN, no memory."""

    memory = 0
    delay = 0.0

    def __init__(self, sample_time: float):
        self.sample_time = float(sample_time)

    def reset(self) -> None:
        pass

    def update(self, position: float) -> tuple[float, float]:
        return float("nan"), float("nan")


#: The synthetic samples :meth:`OnlineIdentifier.warm_up` runs at most past the start-up, waiting for its estimator's
#: first updates (100 s at 1 kHz, half a second compiled).
WARM_UP_LIMIT = 100_000


class OnlineIdentifier:
    """Differentiator plus estimator, one sample at a time (O(1) memory).

    ``update(position, input, reference, reference_velocity)`` returns a copy of the current
    estimates (kept in a list, each sample's stays its own; :attr:`theta` is the live array); over a record it gives
    exactly what :func:`identify` gives with the same weights (a configuration that gives the proposed method none has
    :func:`identify` choose them on twins of the whole record, which a sample-by-sample run cannot do: this runs the
    rule's, as ``[identifier] weights = "rule"`` does), and with the same reference (a configuration without a
    ``[reference]`` has :func:`identify` place the defaults that the reference places by the logged reference's sines,
    :func:`~servoid.identification.recorded_reference`, which this has not seen: give it the ``[reference]``, or the
    configuration ``recorded_reference`` returns).  :meth:`warm_up` loads the compiled kernels before the first
    real sample (``docs/live.md``: the identifier inside one's own loop).  A counter that truncates
    (``[sensor] quantizer = "floor"``) is read at its cells' centres, as :func:`identify` reads it: the
    position and the reference moved up by half a step before the update
    (:attr:`~servoid.sensing.encoder.SensorConfig.centre_shift`).

    Every sample must be finite: a dropout (NaN), a spike or a frozen encoder is the fault guard's to handle,
    :func:`servoid.guarded_identifier` (the same identifier behind the configuration's ``[faults]``, as
    :func:`identify` and ``servoid live`` run it).  A configuration with a ``[faults]`` section warns here
    (:class:`UserWarning`) that this bare identifier does not apply it.
    """

    def __init__(self, config: Config, sample_time: float, method: str | None = None, *, guarded: bool = False):
        config = check_config(config, "OnlineIdentifier")
        sample_time = positive(sample_time, "OnlineIdentifier sample_time",
                               "give the stream's sample time in seconds (a finite number > 0)")
        if method is not None and method not in online_methods():
            off = (f"; {method} is off-line: servoid.identify(log, config, {method!r}) runs it on a whole record"
                   if method in REGISTRY else "")
            raise ServoidError(f"OnlineIdentifier method = {method!r}: use one of {list(online_methods())}{off}")
        if getattr(config, "faults", None) is not None and not guarded:
            # a user's [faults] (bounds, spike, max_gap) silently left out of a sample-by-sample run
            warnings.warn("the configuration's [faults] section is not applied by OnlineIdentifier, which takes "
                          "finite samples and no fault handling; use servoid.guarded_identifier(config, "
                          "sample_time, method) for what identify and servoid live run", UserWarning, stacklevel=2)
        opts = getattr(config, "log", None)
        logged = getattr(opts, "sample_time", None)
        # the reader's own tolerance on a file's step against [log] sample_time (servoid.io.readers.read_log)
        tol = sample_time_tolerance(getattr(opts, "time_tolerance", None))
        if logged is not None and abs(float(sample_time) / float(logged) - 1.0) > tol:
            # the record's own sample time, where the configuration states it: a stream at another rate identifies
            # another plant, silently (a user's review: 0.01 s given for a 1 kHz stream, estimates 7-86 % of the truth)
            raise ServoidError(f"OnlineIdentifier sample_time = {float(sample_time):g} s (servoid live: "
                               f"--sample-time), but the configuration's [log] sample_time is {float(logged):g} s; give the stream's "
                               "own sample time, or change [log] sample_time")
        self.shift = config.sensor.centre_shift
        #: whether the controller feeds the reference velocity forward (update's reference_velocity may be None if not)
        self.feeds_reference_velocity = bool(config.controller.reference_velocity)
        if self.shift:
            config = dataclasses.replace(config, sensor=config.sensor.centred())
        d = source_config(config, method or config.identifier.method, sample_time)
        if d.kind == "exact":
            raise ConfigError("identifier.differentiator.kind", d.kind, "streaming use needs an on-line differentiator "
                                                                        "(algebraic, jacobi or dirty)")
        self.estimator = build_estimator(config, sample_time, method)
        # an estimator that differentiates the position itself gets no derivative source (a placeholder of none)
        if not getattr(self.estimator, "needs_derivatives", True):
            self.differentiator = _NoDerivatives(sample_time)
        elif getattr(self.estimator, "reads_derivatives", True):
            self.differentiator = d.build(sample_time)
        else:
            # a regression that reads no derivatives (a state-variable filter without friction terms, or with them
            # on the observer's velocity): the configured source runs as before only for the fault guard, whose
            # hold after a gap or a frozen encoder is its memory; one this sample time refuses is not needed
            try:
                self.differentiator = d.build(sample_time)
            except ServoidError:
                self.differentiator = _NoDerivatives(sample_time)

    def reset(self) -> None:
        """Back to the start: the initial estimates, the derivative source's and the estimator's memory cleared."""
        self.differentiator.reset()
        self.estimator.reset()

    def warm_up(self) -> None:
        """Load the compiled kernels before the machine starts, then :meth:`reset`.

        The first :meth:`update` compiles (or loads from numba's cache) every kernel it calls: 9-38 s on a fresh
        install (once: numba caches them on disk), 15-40 ms from the cache, where the next calls take a few
        microseconds.  This runs the identifier over synthetic samples past its start-up (the derivative source's or
        the estimator's own memory, plus 50 samples, and on until its estimator has updated on 50 samples and a
        change detector's scale probe has fitted once, or its estimation system has left the synthetic plant: rls's
        first update waits out its state-variable filter, 1.4 s on the servo benchmark, and compiled then) and resets
        it: its state is then a new identifier's, and a run after it gives what a run without it gives, to
        the last bit.
        """
        start = int(max(getattr(self.differentiator, "memory", 0), getattr(self.estimator, "memory", 0))) + 50
        # a re-seeding change detector's scale probe ([identifier.change]) fits from the end of its own filters' wait
        probe = getattr(getattr(self.estimator, "change", None), "probe", None)
        updates, probed = 0, probe is None
        for k in range(start + WARM_UP_LIMIT):
            s = math.sin(0.01 * k)
            self.update(s, s, s, 0.0)
            updates += not math.isnan(self.estimator.error)
            probed = probed or not math.isnan(probe.eps)
            if k >= start and ((updates >= 50 and probed) or self.estimator.diverged):
                break
        self.reset()

    def update(self, position: float, input: float, reference: float, reference_velocity: float) -> np.ndarray:
        """Take one sample (the measured position, the input applied, the reference and its velocity, all finite)
        and return a copy of the estimates after it; ``reference_velocity`` None where the controller does not feed
        it forward (``controller.reference_velocity = false``).  Each value is a real number: a float, an int, a
        numpy scalar of any real type (a float32 logger's) or a 0-d array, read as a float."""
        if reference_velocity is None:
            reference_velocity = self.no_reference_velocity()
        if not (isinstance(position, float) and isinstance(input, float) and isinstance(reference, float)
                and isinstance(reference_velocity, float)):
            position, input, reference, reference_velocity = sample_floats(
                "OnlineIdentifier.update", position=position, input=input, reference=reference,
                reference_velocity=reference_velocity)
        try:
            ok = math.isfinite(input + reference + reference_velocity + 0.0 * position)
        except TypeError:
            ok = False
        if not ok:
            # a NaN input or reference ran into the estimator's state: an internal error a sample later, a shadow
            # said to diverge (with a tuning fix), or estimates moved without a word (kalman); the position's own
            # message is below
            sample_values("OnlineIdentifier.update", position=None if is_real(position) else position, input=input,
                          reference=reference, reference_velocity=reference_velocity)
        if not math.isfinite(position):
            # the guard's to handle; the differentiator's own refusal named neither it nor the method
            raise ServoidError(f"position = {position!r}: OnlineIdentifier takes finite samples; for dropouts "
                               "(NaN), spikes and frozen encoders use servoid.guarded_identifier(config, sample_time, "
                               "method), which bridges or skips them as identify and servoid live do ([faults], "
                               "docs/hardening.md)")
        if self.shift:
            position, reference = position + self.shift, reference + self.shift
        v, a = self.differentiator.update(position)
        # a copy: the estimator's array is overwritten by the next sample (a user's history of returned arrays was
        # the last estimate repeated)
        return self.estimator.update(position, v, a, input, reference, reference_velocity).copy()

    def no_reference_velocity(self) -> float:
        """The reference velocity of a sample given without one: 0 where the controller does not feed it forward (as
        :meth:`servoid.record.Log.reference_velocity_or_zeros` gives a log without the column), else a ServoidError
        (the proposed family's estimation system runs the controller's law on it: a TypeError from its kernel)."""
        if self.feeds_reference_velocity:
            raise ServoidError("reference_velocity = None, but the controller feeds the reference velocity forward "
                               "(controller.reference_velocity = true): give each sample's reference velocity, or set "
                               "controller.reference_velocity = false if the machine's controller does not use it")
        return 0.0

    @property
    def theta(self) -> np.ndarray:
        """The current estimates, in the regressor's order: the estimator's live array (the next update overwrites
        it; copy it to keep it, as :meth:`update`'s return value is)."""
        return self.estimator.theta
