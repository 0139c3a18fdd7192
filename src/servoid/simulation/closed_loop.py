"""Sampled-data closed-loop simulation of a plant under the PD law.

Once per sample ``t_k = k h``: the sensor measures the position, the controller
computes ``u_k`` from the measurement (and the velocity its ``velocity_source``
names), optional on-line estimators consume the sample, and the plant is
integrated over ``[t_k, t_k + h]`` with ``u_k`` held (RK4, ``substeps`` per sample).
The run is deterministic: the only randomness is the sensor noise, drawn from a
generator seeded by ``[sensor] seed`` (or passed in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.pd import PDConfig, PDController
from ..control.reference import Reference
from ..errors import ConfigError
from ..io.log import Log
from ..models.kernels import acceleration, rk4_hold
from ..models.plant import Plant
from ..sensing.encoder import Sensor, SensorConfig

__all__ = ["SimulationConfig", "simulate_closed_loop"]


@dataclass(frozen=True)
class SimulationConfig:
    """Duration (s), sample time (s) and RK4 substeps per sample."""

    duration: float = 20.0
    sample_time: float = 1e-3
    substeps: int = 4

    def __post_init__(self):
        for key in ("duration", "sample_time"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"simulation.{key}", v, "give a finite time in seconds > 0")
            object.__setattr__(self, key, float(v))
        if self.duration < 3 * self.sample_time:
            raise ConfigError("simulation.duration", self.duration, "must cover at least 3 samples")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError("simulation.substeps", self.substeps, "give a whole number >= 1")

    @property
    def samples(self) -> int:
        return int(round(self.duration / self.sample_time)) + 1


def simulate_closed_loop(plant: Plant, controller: PDConfig, reference: Reference, sensor: SensorConfig,
                         simulation: SimulationConfig, *, rng: np.random.Generator | None = None,
                         theta=None, initial_state=None, t0: float = 0.0, additive_input=None) -> Log:
    """Simulate the loop and return its :class:`~servoid.io.log.Log`.

    Parameters
    ----------
    theta : array, optional
        True parameters (default: ``plant.theta``).
    rng : numpy.random.Generator, optional
        Noise generator (default: seeded from ``sensor.seed``).
    initial_state : (x0, v0), optional
        Default ``plant.initial_state``.
    t0 : float
        Time of the first sample (the reference is evaluated at ``t0 + k h``).
    additive_input : array, optional
        A command added to the controller output before saturation, one value per sample.
    """
    theta = plant.theta_array() if theta is None else np.asarray(theta, dtype=float)
    codes, params = plant.phi.codes, plant.phi.params
    h, n = simulation.sample_time, simulation.samples
    t = t0 + np.arange(n) * h
    extra = np.zeros(n) if additive_input is None else np.asarray(additive_input, dtype=float)
    if extra.shape != (n,):
        raise ConfigError("additive_input", extra.shape, f"give one value per sample ({n})")
    r, rv = np.asarray(reference.value(t), float), np.asarray(reference.velocity(t), float)
    meas = Sensor(sensor, rng)
    ctrl = PDController(controller, h)
    y, u = np.empty(n), np.empty(n)
    xs, vs, acc = np.empty(n), np.empty(n), np.empty(n)
    work = np.empty(plant.size)
    x, v = plant.initial_state if initial_state is None else map(float, initial_state)
    for k in range(n):
        xs[k], vs[k] = x, v
        y[k] = meas.measure(x)
        u[k] = ctrl.output(y[k], v, r[k], rv[k], extra[k])
        acc[k] = acceleration(theta, codes, params, x, v, u[k], work)
        x, v = rk4_hold(theta, codes, params, x, v, u[k], h, simulation.substeps, work)
        if not (math.isfinite(x) and math.isfinite(v)):
            raise ConfigError(
                "controller", {"kp": controller.kp, "kd": controller.kd},
                f"the closed loop diverged at t = {t[k]:.4g} s (position {x}); use gains that stabilise this plant "
                "or a smaller sample time",
            )
    return Log(t=t, position=y, reference=r, reference_velocity=rv, input=u,
               true_position=xs, true_velocity=vs, true_acceleration=acc)
