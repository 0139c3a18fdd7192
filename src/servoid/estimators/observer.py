"""A model-based velocity observer for the friction terms of the plant-regression methods (RLS, Kalman).

The state-variable filter of :mod:`.regression` produces ``H[x]`` and ``s H[x]`` from the position exactly, but a
term nonlinear in the velocity (friction, ``tanh(k v)``) must be evaluated at the velocity itself, then
filtered.  A differentiator's velocity carries the encoder's staircase; through a sharp friction function that
noise biases the estimates (``E f(v + n) != f(v)``: errors in the variables).  The observer

    x_hat' = v_hat + l1 (y - x_hat),    v_hat' = theta_hat . phi(x_hat, v_hat, u) + l2 (y - x_hat),
    l1 = 2 w_o,  l2 = w_o^2,

runs the identified model on the measured input, corrected by the measured position: where the model is right
its velocity is the plant's, with the position's noise low-passed by the double pole ``-w_o``, and no delay.
Its model is the method's own current estimate, so its velocity improves as the estimates do, and the
regression's earliest data (velocities from estimates off by up to 50 %) are its worst.  So they fade: with the
observer on, the regression's information is discounted after every sample by ``exp(-alpha h / t)``, a
forgetting at the rate ``alpha / t`` (``t`` the time the observer has run, at least the state-variable filter's
warm-up), which weighs a sample taken at ``tau`` by ``(tau / t)^alpha`` at time ``t``: a memory that grows with
the record (``memory_exponent = alpha``; 0 = off).  A single restart of the regression a fixed time into the
record, tried first, depended on whether the estimates had settled by then (zoo seed 1: 72.5 % of the attainable
plants against 77.5 % with ``alpha = 3``).

Defaults: ``w_o`` twice the loop's bandwidth as ``theta0`` and the PD gains place it
(``servoid.assembly.derived_defaults``), ``alpha = 4``.  Chosen on zoo seeds 1 and 5 (``w_o`` 0.5, 1, 2, 4 times
the bandwidth; ``alpha`` 2, 3, 4, 8, then 2-8 again once the state-variable filter was placed by the reference,
which moved it from 3 to 4; ``docs/zoo.md``).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..models.terms import Regressor
from .observer_kernels import (OB_ALPHA, OB_H, OB_L1, OB_L2, OB_ON, OB_SIZE, OB_TMIN, OS_SIZE, OS_V,
                               discount_factor, observer_step)

__all__ = ["VelocityObserver", "check_velocity_settings", "VELOCITY_SOURCES", "OBSERVER_MULTIPLE",
           "observer_defaults", "friction_observer", "observer_arrays", "disabled_arrays"]

#: Where a plant-regression method's friction terms read the velocity: the derivative source or the observer.
VELOCITY_SOURCES = ("source", "observer")
#: The observer's double pole, in multiples of the loop's bandwidth.
OBSERVER_MULTIPLE = 2.0
#: 1 % settling time of the double pole ``-w_o``, times ``w_o``: ``(1 + t) e^-t = 0.01``.
_SETTLE_WO = 6.638


def observer_defaults(bandwidth: float | None, r2: float) -> dict:
    """``observer_bandwidth`` (rad/s) from the loop's bandwidth ``w`` (rad/s; None when the model has no input term
    to derive it from: the state-variable filter's ``sqrt(r2)`` stands in)."""
    w = float(bandwidth) if bandwidth else math.sqrt(r2)
    return {"observer_bandwidth": OBSERVER_MULTIPLE * w}


def check_velocity_settings(cfg, section: str) -> None:
    """Validate ``velocity``, ``observer_bandwidth`` and ``memory_exponent`` of a plant-regression method's gains."""
    if cfg.velocity not in VELOCITY_SOURCES:
        raise ConfigError(f"{section}.velocity", cfg.velocity,
                          "use 'source' (the derivative source's velocity) or 'observer' (a model-based observer)")
    for k, what in (("observer_bandwidth", "rad/s; 0 or unset: derived from the loop"),
                    ("memory_exponent", "past data weighted (tau / t)^exponent; 0 = no discount")):
        v = getattr(cfg, k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"{section}.{k}", v, f"give a number >= 0 ({what})")
        object.__setattr__(cfg, k, float(v))
    if cfg.velocity == "observer" and cfg.filter != "svf":
        raise ConfigError(f"{section}.velocity", cfg.velocity,
                          "the observer feeds the state-variable filter's friction terms: use filter = 'svf', "
                          "or velocity = 'source' with filter = 'none'")


class VelocityObserver:
    """The observer of the module docstring over a record sampled every ``sample_time`` s.

    ``observer_step`` (:mod:`.observer_kernels`) is its per-sample kernel; the compiled record loop
    (:func:`~servoid.estimators.record_kernels.regression_run`) calls the same kernel on the same arrays.
    """

    def __init__(self, regressor: Regressor, sample_time: float, bandwidth: float, memory_exponent: float = 0.0,
                 t_min: float = 0.0, *, section: str = "identifier.rls"):
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ConfigError(f"{section}.observer_bandwidth", bandwidth, "give a positive bandwidth (rad/s)")
        self.codes, self.params = regressor.codes, regressor.params
        self.h = float(sample_time)
        self.bandwidth = float(bandwidth)
        self.memory_exponent = float(memory_exponent)
        self.oset = np.zeros(OB_SIZE)
        self.oset[OB_ON], self.oset[OB_H] = 1.0, self.h
        self.oset[OB_L1], self.oset[OB_L2] = 2.0 * self.bandwidth, self.bandwidth * self.bandwidth
        self.oset[OB_ALPHA], self.oset[OB_TMIN] = self.memory_exponent, max(float(t_min), self.h)
        self.ostate = np.zeros(OS_SIZE)
        self.phi = np.zeros(regressor.size)

    @property
    def settling_time(self) -> float:
        """Seconds for the double pole ``-w_o`` to settle to 1 %."""
        return _SETTLE_WO / self.bandwidth

    @property
    def velocity(self) -> float:
        """The observer's current velocity."""
        return float(self.ostate[OS_V])

    def reset(self) -> None:
        self.ostate[:] = 0.0

    def __call__(self, position: float, input: float, theta: np.ndarray) -> float:
        """This sample's velocity, from the previous sample's state and the current estimates ``theta``."""
        return observer_step(self.ostate, float(position), float(input), theta, self.codes, self.params, self.oset,
                             self.phi)

    def discount(self) -> float:
        """The factor by which the regression's information is discounted after this sample (1: none)."""
        return float(discount_factor(self.ostate, self.oset))


def friction_observer(stage, regressor: Regressor, sample_time: float, config, section: str) -> VelocityObserver | None:
    """The observer a plant-regression method's gains ask for (``config.velocity``), or None: on the derivative
    source, or when the stage reads no velocity (no friction terms: nothing to observe)."""
    if config.velocity != "observer" or not getattr(stage, "needs_velocity", False):
        return None
    if not config.observer_bandwidth > 0:
        raise ConfigError(f"{section}.observer_bandwidth", config.observer_bandwidth,
                          "give the observer's bandwidth (rad/s), or leave it unset (or 0) to derive it from the loop")
    # the growing memory's rate alpha / t is capped at alpha over the filter's warm-up; it runs from the first
    # sample, so the prior (P0) is discounted over the warm-up too (by exp(-alpha) over 1.38 s: as measured)
    return VelocityObserver(regressor, sample_time, config.observer_bandwidth, config.memory_exponent,
                            stage.warmup * sample_time, section=section)


def observer_arrays(observer: VelocityObserver | None, p: int) -> tuple:
    """``(ostate, oset, phi)`` of ``observer`` for the compiled record loop (a disabled one for None)."""
    return disabled_arrays(p) if observer is None else (observer.ostate, observer.oset, observer.phi)


def disabled_arrays(p: int) -> tuple:
    """``(ostate, oset, phi)`` of an observer that does not run (for the compiled record loop: the gradients, and
    RLS or Kalman on the derivative source's velocity)."""
    return np.zeros(OS_SIZE), np.zeros(OB_SIZE), np.zeros(p)
