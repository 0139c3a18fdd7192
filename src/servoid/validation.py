"""Validation by re-simulation: the identified model in the known loop, driven by the log.

The identified parameters are simulated in closed loop with the configured controller
(gains, saturation, velocity source, sensor quantization) driven by the log's recorded
reference (and its ``additive_input`` column when present), from the log's first
position at rest.  Position, velocity, acceleration and force (``gain * u`` with a
``[physical]`` section, else the input) are compared with the log as relative errors
``100 ||y - y_sim|| / ||y||``; the log's velocity and acceleration are central
differences of its zero-phase low-passed position (the batch-LS preprocessing, cut-off
``[identifier.batch-ls] lowpass_hz``), the simulation's are its exact states.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import numpy as np

from .control.reference import SampledReference
from .derivatives.offline import central_difference, zero_phase_lowpass
from .errors import ServoidError
from .estimators.batch import BatchLSConfig
from .io.config import Config
from .io.readers import as_log
from .record import Log
from .models.kernels import acceleration as _acc
from .simulation.closed_loop import SimulationConfig, simulate_closed_loop

__all__ = ["Validation", "validate"]


@dataclass
class Validation:
    """Relative errors (%) of the re-simulation and the signals behind them."""

    errors_percent: dict
    t: np.ndarray
    measured: dict
    simulated: dict
    parameters: dict

    def table(self) -> str:
        lines = ["validation by re-simulation (relative error 100 ||y - y_sim|| / ||y||)"]
        lines += [f"  {k:<14}{v:>10.4g} %" for k, v in self.errors_percent.items()]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"errors_percent": dict(self.errors_percent), "parameters": dict(self.parameters)}

    def plot(self, path=None):
        from .plotting.validation import plot_validation

        return plot_validation(self, path)


def _rel(y, ys) -> float:
    ref = np.linalg.norm(y)
    return float(100.0 * np.linalg.norm(y - ys) / ref) if ref > 0 else float("nan")


def validate(log: Log | str | os.PathLike, config: Config, parameters) -> Validation:
    """Re-simulate ``parameters`` ({name: value} or a sequence) in the configured loop driven by ``log``.

    Parameters
    ----------
    log, config
        The record or a log file's path, and the configuration, as for :func:`servoid.identify` (a path is read
        as ``servoid validate LOG -c CONFIG`` reads it; another type is a TypeError).
    parameters : dict or sequence
        {name: value} for every parameter of the plant, or the values in the plant's order.

    Returns
    -------
    Validation
    """
    log = as_log(log, config, "validate")
    names = config.plant.parameters
    if isinstance(parameters, dict):
        missing = [n for n in names if n not in parameters]
        if missing:
            raise ServoidError(f"parameters: {missing} missing; the config's plant has {list(names)}")
        unknown = [n for n in parameters if n not in names]
        if unknown:
            # a name the plant does not have would be silently left out of the re-simulation: a model of another
            # plant, or a renamed parameter
            raise ServoidError(f"parameters: {unknown} {'is' if len(unknown) == 1 else 'are'} not a parameter of the "
                               f"config's plant, which has {list(names)}; give the JSON that servoid identify "
                               "--json wrote for this config, or rename the parameter in it or in [plant] parameters")
        theta = np.empty(len(names))
        for i, n in enumerate(names):
            try:
                theta[i] = float(parameters[n])
            except (TypeError, ValueError):
                raise ServoidError(f"parameters: {n} = {parameters[n]!r} is not a number") from None
    else:
        theta = np.asarray(parameters, dtype=float)
        if theta.shape != (len(names),):
            raise ServoidError(f"parameters: give {len(names)} values {list(names)}, got {theta.shape}")
    if log.dropouts:
        raise ServoidError(f"the log has {log.dropouts} dropped position samples; validation compares every sample: "
                           "fill them, or validate on a complete record")
    if not np.all(np.isfinite(theta)):
        raise ServoidError(f"parameters: {dict(zip(names, theta))} are not all finite")
    h = log.sample_time
    n = len(log)
    sim = SimulationConfig(duration=(n - 1) * h, sample_time=h, substeps=config.simulation.substeps)
    ref = SampledReference(log.t, log.reference, log.reference_velocity)
    x0 = (float(log.position[0]), 0.0)
    out = simulate_closed_loop(config.plant, config.controller, ref, config.sensor, sim, theta=theta,
                               initial_state=x0, t0=float(log.t[0]), additive_input=log.additive_input)
    m = min(n, len(out))
    lp = dataclasses.asdict(BatchLSConfig(**{k: v for k, v in config.identifier.gains.get("batch-ls", {}).items()
                                             if k in {f.name for f in dataclasses.fields(BatchLSConfig)}}))
    xf = log.position[:m]
    if lp["lowpass_hz"] is not None and lp["lowpass_hz"] < 0.5 / h:
        xf = zero_phase_lowpass(xf, lp["lowpass_hz"], 1.0 / h, lp["order"])
    v = central_difference(xf, h)
    a = central_difference(v, h)
    work = np.empty(config.plant.size)
    codes, params = config.plant.phi.codes, config.plant.phi.params
    a_sim = np.array([_acc(theta, codes, params, out.true_position[k], out.true_velocity[k], out.input[k], work)
                      for k in range(m)])
    gain = config.physical.gain if config.physical else 1.0
    force_name = "force" if config.physical else "input"
    measured = {"position": log.position[:m], "velocity": v, "acceleration": a, force_name: gain * log.input[:m]}
    simulated = {"position": out.true_position[:m], "velocity": out.true_velocity[:m], "acceleration": a_sim,
                 force_name: gain * out.input[:m]}
    errors = {k: _rel(measured[k], simulated[k]) for k in measured}
    return Validation(errors, log.t[:m], measured, simulated, dict(zip(names, map(float, theta))))
