"""Validation by re-simulation: the identified model in the known loop, driven by the log.

The identified parameters are simulated in closed loop with the configured controller
(gains, saturation, velocity source, sensor quantization) driven by the log's recorded
reference (and its ``additive_input`` column when present), from the log's first
position at rest.  Position, velocity, acceleration and force (``gain * u`` with a
``[physical]`` section, else the input) are compared with the log as relative errors
``100 ||y - y_sim|| / ||y||``; the log's velocity and acceleration are central
differences of its zero-phase low-passed position (the batch-LS preprocessing, cut-off
``[identifier.batch-ls] lowpass_hz``), the simulation's are its exact states (the EMPS benchmark's
published metric, ``docs/emps.md``).

Those numbers alone do not say whether a model is good: a 4096-count encoder differentiated by the
drive makes the logged command jump at every count, and the input's error is tens of percent for the
true parameters.  So the verdict compares like with like: the re-simulation is read as a record (its
sensor's position, its command), both sides go through the same differences and low-pass, and the
same is done for a simulated record of the identified model
(:func:`servoid.simulation.twins.simulate_twins`), which shows what an exact model leaves.  A warning
names each of position, velocity and input (or force) whose low-passed error exceeds
``FLOOR_RATIO`` times the exact model's plus twice ``[identifier] tolerance``.

Such a warning says that the log is not explained, not why.  Two of the reasons are told apart: a log from
another loop than the configured one (other gains, the input's sign, another velocity source) is named by the
record's checks that every identification runs (:func:`servoid.consistency.log_checks`, "the logged input fits
kp = 6, kd = 0.3; the configuration has kp = 4, kd = 0.4"), whose warnings come first; and, where those pass but
a signal is not explained, the lack-of-fit test (:func:`servoid.lack_of_fit.lack_of_fit`) names a term the model
seems to miss ("'tanh(32.3*velocity)' ... explains 99 % of the residual").  It is a question about the model, not
the parameters: where those under validation are not the record's (off by more than a hundredth of the tolerance
from the test's own fit), it is asked at that fit (at parameters 25 % off it named a cogging term for a correct
model).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from .control.reference import SampledReference
from .derivatives.offline import central_difference, zero_phase_lowpass
from .equality import value_eq
from .errors import ConfigError, ServoidError
from .estimators.batch import BatchLSConfig
from .config import check_config
from .consistency import log_checks
from .io.config import Config
from .io.readers import as_log
from .lack_of_fit import lack_of_fit
from .record import Log
from .result import Identification
from .models.kernels import acceleration as _acc
from .simulation.closed_loop import SimulationConfig, lost_track, simulate_closed_loop, uncontrolled
from .simulation.twins import simulate_twins

__all__ = ["Validation", "validate", "parameter_array"]


@dataclass
class Validation:
    """Relative errors (%) of the re-simulation and the signals behind them."""

    errors_percent: dict
    t: np.ndarray
    measured: dict
    simulated: dict
    parameters: dict
    #: The same errors with both sides low-passed (the batch-LS cut-off): what the verdict reads.
    filtered_percent: dict = dataclasses.field(default_factory=dict)
    #: ``filtered_percent`` of a simulated record of the identified model: what an exact model shows.
    twin_percent: dict = dataclasses.field(default_factory=dict)
    warnings: list = dataclasses.field(default_factory=list)
    #: The signals whose low-passed error is beyond what an exact model shows (each has its warning).
    unexplained: list = dataclasses.field(default_factory=list)

    @property
    def explained(self) -> bool:
        """Whether the log is explained: every verdict signal within what an exact model shows, and no warning (the
        record's checks of the configured loop, a missing term)."""
        return not self.warnings and not self.unexplained

    def verdict(self) -> str:
        """The verdict in one line: what the table ends with before its warnings, the JSON's ``verdict`` and the
        figure's title."""
        read = ", ".join(k for k in self.errors_percent if k != "acceleration")
        if self.unexplained:
            verb = "is" if len(self.unexplained) == 1 else "are"
            return (f"not explained: the log's {', '.join(self.unexplained)} {verb} beyond what an exact model shows "
                    "(twice it, plus twice the tolerance); the warnings say what to check")
        if self.warnings:
            return (f"{read}: the low-passed errors are within what an exact model shows, but the record disagrees "
                    "with the configuration (the warnings)")
        return f"{read}: the low-passed errors are within what an exact model shows (twice it, plus twice the tolerance)"

    #: value by value (the signals' arrays element by element)
    __eq__ = value_eq

    def __repr__(self) -> str:
        # a notebook's echo: the errors and the verdict, not the signals' arrays
        err = ", ".join(f"{k} {v:.4g} %" for k, v in self.errors_percent.items())
        n = len(self.warnings)
        return (f"<Validation: {err}; {n} warning{'' if n == 1 else 's'}; .table() shows it all>")

    def table(self) -> str:
        """The errors, low-passed and of an exact model, per signal, and the verdict or the warnings, as text."""
        lines = ["validation by re-simulation: relative error 100 ||y - y_sim|| / ||y|| (the log's derivatives low-passed, "
                 "the simulation's exact states), the same with both read as records and low-passed, and that for a "
                 "simulated record of the identified model (what an exact model shows)",
                 f"  {'signal':<14}{'error':>10}  {'low-passed':>11}  {'exact model':>12}"]
        lines += [f"  {k:<14}{v:>8.4g} %  {self.filtered_percent.get(k, math.nan):>9.4g} %  "
                  f"{self.twin_percent.get(k, math.nan):>10.4g} %" for k, v in self.errors_percent.items()]
        lines += [] if self.explained else [f"verdict: {self.verdict()}"]
        lines += [f"warning: {w}" for w in self.warnings] or [self.verdict()]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The verdict (``explained``, ``verdict``, ``unexplained``), the errors (raw, low-passed, of an exact model),
        the warnings and the parameters as plain Python values."""
        return {"explained": self.explained, "verdict": self.verdict(), "unexplained": list(self.unexplained),
                "errors_percent": dict(self.errors_percent), "filtered_percent": dict(self.filtered_percent),
                "twin_percent": dict(self.twin_percent), "warnings": list(self.warnings),
                "parameters": dict(self.parameters)}

    def plot(self, path=None):
        """The logged and the re-simulated signals, as a :class:`matplotlib.figure.Figure`, also saved at ``path``
        when given, as PNG, PDF or SVG by its suffix (another is refused)."""
        from .plotting.validation import plot_validation

        return plot_validation(self, path)


def _rel(y, ys) -> float:
    ref = np.linalg.norm(y)
    return float(100.0 * np.linalg.norm(y - ys) / ref) if ref > 0 else float("nan")


def parameter_array(parameters, names, who: str = "validate") -> np.ndarray:
    """The values of ``names`` from ``parameters``, checked: what :func:`validate` and
    :func:`servoid.export.to_control` take.

    Parameters
    ----------
    parameters : dict or sequence or Identification
        {name: value} with exactly the plant's names (``servoid identify --json``'s ``parameters``, where a diverged
        estimate is null), the values in the plant's order, a result of :func:`servoid.identify`, or that file
        (or ``Identification.to_dict()``) read back whole: its ``parameters``.
    names : sequence of str
        The plant's parameter names (``[plant] parameters``).
    who : str
        The function named in a TypeError.

    Returns
    -------
    (len(names),) array of finite floats

    Raises
    ------
    ServoidError
        A name missing or unknown, a value that is not a number or not finite, a sequence of another length.
    """
    if isinstance(parameters, Identification):
        parameters = parameters.parameter_values
    if isinstance(parameters, dict) and isinstance(parameters.get("parameters"), dict) and "parameters" not in names:
        # a result's JSON (identify --json, Identification.to_dict): its estimates, as servoid validate --params reads
        # it (it was told its "method", "label", ... were not parameters and to give the JSON it gave)
        parameters = parameters["parameters"]
    if isinstance(parameters, dict):
        missing = [n for n in names if n not in parameters]
        unknown = [n for n in parameters if n not in names]
        if missing:
            # a result of another plant (a pendulum's file beside an axis's config) was told only what is missing
            other = (f", and it has {unknown}, which the plant has not: a result of another plant? give the JSON that "
                     "servoid identify --json wrote for this config" if unknown else "")
            raise ServoidError(f"parameters: {missing} missing; the config's plant has {list(names)}{other}")
        if unknown:
            # a name the plant does not have would be silently left out of the re-simulation: a model of another
            # plant, or a renamed parameter
            raise ServoidError(f"parameters: {unknown} {'is' if len(unknown) == 1 else 'are'} not a parameter of the "
                               f"config's plant, which has {list(names)}; give the JSON that servoid identify "
                               "--json wrote for this config, or rename the parameter in it or in [plant] parameters")
        theta = np.empty(len(names))
        for i, n in enumerate(names):
            v = parameters[n]
            if v is None:
                # identify --json writes a diverged estimate (NaN, inf) as null: told as the divergence it is below
                # ("fv = None is not a number" hid it)
                theta[i] = math.nan
                continue
            # a JSON true/false or a quoted number is not an identified value: float() read true as 1.0 and "2.0"
            # as 2.0 silently (a hand-edited or another tool's file)
            if isinstance(v, (bool, np.bool_, str, bytes)):
                raise ServoidError(f"parameters: {n} = {v!r} is not a number; give its value as a JSON number "
                                   f"(servoid identify --json writes them so)")
            try:
                theta[i] = float(v)
            except (TypeError, ValueError):
                raise ServoidError(f"parameters: {n} = {v!r} is not a number") from None
    else:
        try:
            theta = np.asarray(parameters, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"{who}: parameters must be {{name: value}}, {len(names)} values {list(names)} or a "
                            f"result of servoid.identify, got {type(parameters).__name__}") from None
        if theta.shape != (len(names),):
            raise ServoidError(f"parameters: give {len(names)} values {list(names)}, got {theta.shape}")
    if not np.all(np.isfinite(theta)):
        given = parameters if isinstance(parameters, dict) else {}
        bad = [f"{n} = {'null' if given.get(n, 0.0) is None else f'{v:g}'}" for n, v in zip(names, theta)
               if not np.isfinite(v)]
        raise ServoidError(f"parameters: {', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not finite (a null, NaN "
                           "or inf in servoid identify --json is an identification that diverged); give finite values "
                           "for every parameter")
    return theta


def validate(log: Log | str | os.PathLike | None, config: Config, parameters) -> Validation:
    """Re-simulate ``parameters`` ({name: value} or a sequence) in the configured loop driven by ``log``.

    Parameters
    ----------
    log, config
        The record or a log file's path, and the configuration, as for :func:`servoid.identify` (a path is read
        as ``servoid validate LOG -c CONFIG`` reads it; another type is a TypeError).
    parameters : dict or sequence or Identification
        {name: value} for every parameter of the plant, the values in the plant's order, a result of
        :func:`servoid.identify` (its :attr:`~servoid.result.Identification.parameter_values`), or what
        ``servoid identify --json`` wrote (or ``Identification.to_dict()`` gives), read back with ``json.load``:
        its ``parameters``, as ``servoid validate --params`` reads the file.

    Returns
    -------
    Validation
    """
    config = check_config(config, "validate")
    log = as_log(log, config, "validate")
    names = config.plant.parameters
    theta = parameter_array(parameters, names)
    if log.dropouts:
        raise ServoidError(f"the log has {log.dropouts} dropped position samples, {log.dropout_times()}; validation "
                           "compares every sample: fill them, or validate on a complete record")
    why = uncontrolled(config.plant, theta, "parameters")
    if why is not None:
        # b = 0 in the JSON: the re-simulation never moved, and the verdict divided by its zero errors (a traceback)
        raise ServoidError(f"parameters: {dict(zip(names, map(float, theta)))}: {why[2]}")
    h = log.sample_time
    n = len(log)
    sim = SimulationConfig(duration=(n - 1) * h, sample_time=h, substeps=config.simulation.substeps)
    ref = SampledReference(log.t, log.reference, log.reference_velocity)
    x0 = (float(log.position[0]), 0.0)
    try:
        out = simulate_closed_loop(config.plant, config.controller, ref, config.sensor, sim, theta=theta,
                                   initial_state=x0, t0=float(log.t[0]), additive_input=log.additive_input)
    except ConfigError as exc:
        if exc.key != "controller":
            raise
        # the simulator blames the controller ("use gains that stabilise this plant"); here the gains are the log's
        # and the plant is the parameters under test: a model that diverges in the loop that ran the record
        raise ServoidError(f"parameters: {dict(zip(names, map(float, theta)))}: the re-simulation diverged in the "
                           f"configured loop ({exc.fix.split('; use gains')[0]}); these parameters do not describe a plant the logged "
                           "loop keeps stable: check their signs and that the JSON is this config's") from None
    lost = lost_track(out.t, out.true_position, out.reference, x0[0], config.sensor.step)
    if lost:
        # a bounded divergence (b < 0 in the JSON: the position reached 1e110): the table printed errors of 4e110 %
        raise ServoidError(f"parameters: {dict(zip(names, map(float, theta)))}: the re-simulation in the configured "
                           f"loop does not follow the reference ({lost}); these parameters do not describe a plant "
                           "the logged loop keeps stable: check their signs and that the JSON is this config's")
    m = min(n, len(out))
    lp = dataclasses.asdict(BatchLSConfig(**{k: v for k, v in config.identifier.gains.get("batch-ls", {}).items()
                                             if k in {f.name for f in dataclasses.fields(BatchLSConfig)}}))
    work = np.empty(config.plant.size)
    codes, params = config.plant.phi.codes, config.plant.phi.params
    a_sim = np.array([_acc(theta, codes, params, out.true_position[k], out.true_velocity[k], out.input[k], work)
                      for k in range(m)])
    # the force where the gain is known ([physical] inertia_value leaves it an estimate: the input is compared)
    known = config.physical is not None and config.physical.gain is not None
    gain = config.physical.gain if known else 1.0
    force_name = "force" if known else "input"
    measured = _measured(log.position[:m], gain * log.input[:m], h, lp, force_name)
    simulated = {"position": out.true_position[:m], "velocity": out.true_velocity[:m], "acceleration": a_sim,
                 force_name: gain * out.input[:m]}
    errors = {k: _rel(measured[k], simulated[k]) for k in measured}
    # the verdict's comparison: the re-simulation read as a record (its sensor's position, its command), and both
    # sides through the same differences and low-pass
    smooth = _smooth(_measured(out.position[:m], gain * out.input[:m], h, lp, force_name), h, lp)
    filtered = {k: _rel(v, smooth[k]) for k, v in _smooth(measured, h, lp).items()}
    twin = _twin_errors(log, config, theta, smooth, m, h, lp, gain, force_name)
    tol = float(config.identifier.tolerance)
    flagged = [k for k in filtered if k in VERDICT_SIGNALS + (force_name,) and math.isfinite(twin[k])
               and filtered[k] > FLOOR_RATIO * twin[k] + 2.0 * tol]
    warnings = [f"the log's {k} is {filtered[k]:.3g} % off the re-simulation (both low-passed), "
                f"{filtered[k] / twin[k] if twin[k] > 0 else math.inf:.3g} "
                f"times what a simulated record of the identified model shows ({twin[k]:.3g} %): the model, the "
                "parameters or the configured loop (gains, sign, velocity source) do not explain the log"
                for k in flagged]
    # why the log is not explained: the record against the configured loop (a log of other gains was told only
    # "the model, the parameters or the configured loop do not explain the log"), and, in that loop, a term the
    # model lacks (the table said so without naming it)
    loop, _ = log_checks(log, config)
    if warnings and not loop:
        lof = lack_of_fit(log, config, theta)
        if lof is not None and lof.theta_gap > tol / 100.0 and lof.fit and np.all(np.isfinite(lof.fit)):
            # parameters that are not the record's (b 25 % off, another plant's): the test's model velocity and its
            # replay are then another plant's, and a candidate explains the difference (a cogging term was named for a
            # correct model); the question is the model's, so it is asked at the record's own fit of it
            lof = lack_of_fit(log, config, np.asarray(lof.fit))
        if lof is not None and lof.missing:
            warnings.append(lof.message())
    warnings = loop + warnings
    return Validation(errors, log.t[:m], measured, simulated, dict(zip(names, map(float, theta))), filtered, twin,
                      warnings, flagged)


#: A signal is reported when its low-passed error exceeds this multiple of the exact model's, plus twice the
#: tolerance (``[identifier] tolerance``, percent: parameters off by the tolerance move the signals by about as much).
FLOOR_RATIO = 2.0
#: The signals the verdict reads, with the input (or force).  Not the acceleration: a small difference of large
#: forces, it moves by several times a parameter's error (a user's belt axis: 8 % for estimates within 1 %).
VERDICT_SIGNALS = ("position", "velocity")


def _measured(position, force, h, lp, force_name) -> dict:
    """What validation reads off a record: the position, its velocity and acceleration as central differences of
    the zero-phase low-passed position (the batch-LS preprocessing), and the force (or input)."""
    xf = position
    if lp["lowpass_hz"] is not None and lp["lowpass_hz"] < 0.5 / h:
        xf = zero_phase_lowpass(xf, lp["lowpass_hz"], 1.0 / h, lp["order"])
    v = central_difference(xf, h)
    return {"position": position, "velocity": v, "acceleration": central_difference(v, h), force_name: force}


def _smooth(signals: dict, h, lp) -> dict:
    """Each signal through the batch-LS preprocessing's zero-phase low-pass (as is where it has none): on both
    sides of a comparison, so that the encoder's counts (and the command's jumps at each count, through the
    controller's derivative) do not decide it."""
    if lp["lowpass_hz"] is None or not lp["lowpass_hz"] < 0.5 / h:
        return dict(signals)
    return {k: zero_phase_lowpass(np.asarray(v, dtype=float), lp["lowpass_hz"], 1.0 / h, lp["order"])
            for k, v in signals.items()}


def _twin_errors(log, config, theta, smooth, m, h, lp, gain, force_name) -> dict:
    """What an exact model shows: one twin of the record (the identified model in the configured loop through the
    sensor, :func:`servoid.simulation.twins.simulate_twins`: another noise draw and start within the quantum),
    read and low-passed as the log is, against the same low-passed re-simulation.  NaN for every signal where the
    twin cannot be simulated."""
    try:
        (twin,) = simulate_twins(log, config, theta, 1)
    except ServoidError:
        return {k: math.nan for k in smooth}
    k = min(m, len(twin))
    mt = _smooth(_measured(twin.position[:k], gain * twin.input[:k], h, lp, force_name), h, lp)
    return {name: _rel(mt[name], smooth[name][:k]) for name in smooth}
